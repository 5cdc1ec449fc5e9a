"""HAPT: Hardware-Assisted Projected Tetrahedra (thesis 3.4, Fig. 3.13-3.14; appendices C, D).

Pipeline (one pass after sorting): the sorted tetrahedra are streamed as one point primitive
each; the vertex stage (``hapt.vert``) transforms the four vertices; the geometry stage
classifies the projection with the four cross products and the Ternary Truth Table
(:mod:`core.render.classification`), computes the thick vertex and its
(scalar_front, scalar_back, thickness) and emits 1-4 triangles (``hapt_dvr.geom``), or marching
tetrahedra iso-surface triangles (``hapt_iso.geom``); the fragment stage integrates the segment
by partial pre-integration or PT averaging (``hapt.frag``), blended back to front
(ONE, ONE_MINUS_SRC_ALPHA) into an RGBA32F target.

Modes: ``'dvr'``, ``'iso'`` (marching tetrahedra, flat normals, head light) and ``'dvr+iso'``
(one program per iso count: the DVR fragments split the ray integral at every iso-value the
segment crosses and composite the cell's shaded iso colour between the pieces, which orders DVR
and surface exactly inside the cell; the crossings are visited front to back from the sign of
sb - sf in an unrolled loop, without local arrays or sorting; the iso-surface's coverage is that
of the crossing segments).

Data paths for the four vertices (``fetch``): ``'attributes'`` (four vec4 attributes per point,
64 bytes per cell) or ``'ssbo'`` (the vertices resident in a storage buffer, a per-cell ivec4 of
indices, 16 bytes per cell; the GL 4.3 analogue of buffer textures). When the mesh fits the
GPU buffer budget (``budget_bytes``, default 256 MB, covering everything allocated here: cell
records, resident vertices for 'ssbo', psi and TF textures, the render target reserved for
``max_image_pixels``) the per-cell records are **resident** (uploaded once, again only when the
scalars change) and a frame uploads only the visibility order as a 4-byte index buffer drawn
with ``glDrawElements(GL_POINTS)``. Otherwise the sorted records **stream** through ONE
fixed-size buffer (orphaned and refilled per chunk), so GPU memory does not grow with the mesh.
On llvmpipe the two fetch paths measure the same (docs/benchmarks.md, "HAPT"); 'attributes' is
the default.

Sorting (thesis Fig. 3.13, decoupled): centroid depths in float32 ordered by a two-pass 16-bit
radix sort (:func:`depth_order`), or MPVONC (``sort='exact'``); the order is reused while the
view does not change (``timings['sort_cached']``).

Early discard is a CPU pre-filter per transfer function (numpy over the cells' scalar intervals,
skipped when the TF has no zero-attenuation entry): a discarded cell costs neither upload nor a
shader invocation, which a vertex-stage test could not avoid.

The vertex stage hands the geometry stage view-space vertices only (16 floats per cell; the
geometry stage projects them). Orthographic programs skip every per-vertex and per-fragment
perspective term (``PERSPECTIVE`` undefined).

Orthographic and perspective: classification after the perspective divide; the thick vertex's
front/back points are found on the eye ray (perspective-correct weights) and, in perspective,
the fragment stage recomputes the back scalar and the thickness exactly along its own eye ray
(``PERSPECTIVE``, from perspective-correct attributes only).

Any camera (close up, the eye inside the volume, vertices behind the eye): the volume is drawn
from the camera's near plane on (:meth:`Camera.near_plane`; the far plane cuts nothing). Cells
wholly before the plane are left out and the cells it cuts are split on the CPU into the
tetrahedra of their visible part (:mod:`core.render.near_clip`), drawn in their cell's place in
the order; a view that cuts no cell (the usual orthographic or outside view) costs one pass over
the vertices and draws exactly as before. Iso-surfaces alone (``'iso'``) are cut by the GL
clipper at the near plane. Why the CPU and not the geometry stage: the split would need
``max_vertices`` 24 in every cell's program (the thesis: unused output slots cost speed), and
PTINT, which has no geometry stage, shares the same split.
"""
from __future__ import annotations

import time

import numpy as np

from ..gpu.requirements import GLRequirementError, check_context, requires
from ..gpu import RenderTarget, get_context, load_program
from ..volume.model import TetVolume
from .classification import COLLINEAR_PX, glsl_table
from .common import (bind_tables, draw_back_to_front, psi_texture, set_viewport_uniform,
                     stage_timings, tf_texture, sized_target, transfer_table)
from .errors import RenderError
from .iso import MAX_ISO, parse_iso
from .near_clip import SplitCache, expanded_order

MODES = ("dvr", "iso", "dvr+iso")
INTEGRATIONS = ("psi", "average")
SORTS = ("centroid", "exact")
FETCHES = ("attributes", "ssbo")
#: ambient, diffuse, specular, shininess of the head light on iso-surfaces
DEFAULT_LIGHTING = (0.25, 0.75, 0.3, 32.0)


class HaptError(RenderError):
    """Bad HAPT arguments (mode, iso-values, budget...)."""


def _sort(volume: TetVolume, camera, sort: str) -> np.ndarray:
    from ..volume import visibility

    if sort == "centroid":
        order = visibility.centroid_order(volume, camera)
    elif sort == "exact":
        order = visibility.mpvonc_order(volume, camera)
        if isinstance(order, tuple):
            order = order[0]
    else:
        raise HaptError(f"sort must be one of {SORTS}, got {sort!r}")
    return np.asarray(order, dtype=np.int64)


def depth_order(key: np.ndarray) -> np.ndarray:
    """Indices sorting the float32 ``key`` ascending, stable: an LSD radix sort on the key's
    bits (the IEEE trick: flip the sign bit of non-negative values, all bits of negative ones,
    and the uint32 patterns order like the floats), two stable 16-bit passes, each a numpy
    radix sort. Same result as ``np.argsort(key, kind='stable')`` (keys must not be NaN),
    2-4x faster on 187K keys."""
    key = np.ascontiguousarray(key, dtype=np.float32) + np.float32(0.0)  # -0.0 -> +0.0
    if len(key) == 0:
        return np.zeros(0, dtype=np.int32)
    raw = key.view(np.uint32)
    bits = np.where(raw >> 31 != 0, ~raw, raw | np.uint32(0x80000000))
    lo = (bits & 0xFFFF).astype(np.uint16)
    hi = (bits >> 16).astype(np.uint16)
    first = np.argsort(lo, kind="stable")
    second = np.argsort(hi[first], kind="stable")
    return first[second].astype(np.int32)


def centroid_order_fast(centroids: np.ndarray, camera) -> np.ndarray:
    """Back-to-front centroid order (thesis 3.4, Fig. 3.13: the decoupled sort): the depth of
    ``visibility.centroid_order`` (``Camera.depth``: along the view direction, or the eye
    distance in perspective), computed in float32 from the float32 centroids and sorted by
    :func:`depth_order` (farthest first, ties in index order)."""
    c = np.asarray(centroids, dtype=np.float32)
    if camera.is_perspective:
        d = c - camera.eye.astype(np.float32)
        key = -np.einsum("ij,ij->i", d, d)  # - squared eye distance
    else:
        key = c @ (-camera.view_direction).astype(np.float32)  # - depth, up to a constant
    return depth_order(key)


#: GL needed per vertex-fetch path (core.gpu.requirements): 'attributes' runs on macOS's 4.1 core
GL_REQUIRES = {"attributes": requires(410, "geometry_shaders", "float_targets"),
               "ssbo": requires(430, "geometry_shaders", "float_targets", "storage_buffers")}


class HaptRenderer:
    """GPU resources of HAPT for one volume: programs, the streaming buffer, TF/psi textures.

    ``render(camera, tf, ...)`` -> ``(image, timings)``; image float32 (H, W, 4) premultiplied,
    row 0 bottom. Reuse one renderer across frames and views (the sort is redone per call; a
    time step changes scalars only: :meth:`set_scalars`).
    """

    def __init__(self, volume: TetVolume, *, fetch: str = "attributes", budget_bytes: int = 256 << 20,
                 psi_resolution: int = 512, chunk_cells: int | None = None,
                 max_image_pixels: int = 1024 * 1024, resident: bool | None = None, ctx=None):
        # GPU objects made before a failure (e.g. the budget check) are released, not leaked
        self._vaos, self._programs = {}, {}
        self._stream = self._index = self._vertex_ssbo = self._tf_tex = self._psi_tex = None
        self._target = self._cells_buffer = None
        self._piece_room = 0  # piece records the resident buffers hold beyond the mesh's cells
        self._vertex_room = 0  # 'ssbo': pieces whose vertices fit after the mesh's
        try:
            self._setup(volume, fetch, budget_bytes, psi_resolution, chunk_cells, max_image_pixels,
                        resident, ctx)
        except BaseException:
            self.release()
            raise

    def _setup(self, volume, fetch, budget_bytes, psi_resolution, chunk_cells, max_image_pixels,
               resident, ctx):
        if fetch not in FETCHES:
            raise HaptError(f"fetch must be one of {FETCHES}, got {fetch!r}")
        if volume.n_tets == 0:
            raise HaptError(f"{volume.source or volume.name}: the volume has no tetrahedra")
        self.ctx = ctx or get_context()
        try:
            check_context(GL_REQUIRES[fetch], self.ctx)
        except GLRequirementError as exc:
            raise HaptError(f"HAPT fetch={fetch!r} {exc}") from None
        self.volume = volume
        self.fetch = fetch
        self.budget_bytes = int(budget_bytes)
        self._programs: dict = {}
        #: extra GLSL defines for every program (bench probes), set before the first render
        self.extra_defines: dict = {}
        self._vaos: dict = {}
        self._tf_tex = None
        self._psi_tex = psi_texture(self.ctx, psi_resolution)
        self.psi_resolution = psi_resolution
        self._allocated = {"psi_texture": psi_resolution * psi_resolution * 4}
        self._target = None
        self._vertex_ssbo = None
        self._cells_buffer = None
        self._index = None
        self._order_key = None
        self._order = None
        #: the near-plane split of the current camera (core.render.near_clip)
        self.near_split = SplitCache(volume.positions, volume.tets)
        self.set_scalars(volume.normalized_scalars)
        per_cell = 64 if fetch == "attributes" else 16
        resident_vertices = self._allocated.get("vertex_ssbo", 0)
        # the budget covers everything allocated here: resident vertices, psi and TF textures,
        # the RGBA32F target (reserved for up to max_image_pixels) and the streaming buffer
        self._target_reserve = int(max_image_pixels) * 16
        room = (self.budget_bytes - resident_vertices - self._allocated["psi_texture"] - 256 * 16
                - self._target_reserve)
        if room < per_cell * 1024:
            raise HaptError(
                f"budget of {self.budget_bytes} bytes leaves no room to stream cells "
                f"({resident_vertices} bytes of resident vertices)"
            )
        m = volume.n_tets
        # Resident: the per-cell records stay on the GPU (uploaded once, again only when the
        # scalars change) and a frame uploads just the visibility order as a 4-byte index
        # buffer. Otherwise (mesh over the budget, or a fixed chunk asked for) the sorted
        # records stream through one orphaned buffer of chunk_cells records.
        fits = m * (per_cell + 4) <= room
        if resident is None:
            resident = fits and chunk_cells is None
        elif resident and not fits:
            raise HaptError(f"a resident mesh needs {m * (per_cell + 4)} bytes, the budget leaves {room}")
        self.resident = bool(resident)
        self.per_cell_bytes = per_cell
        if self.resident:
            self.chunk_cells = m
            self._allocate_resident(0)
        else:
            self.chunk_cells = int(min(m, room // per_cell))
            if chunk_cells is not None:  # a smaller fixed chunk (tests of the streaming path)
                self.chunk_cells = max(1, min(self.chunk_cells, int(chunk_cells)))
            self._stream = self.ctx.buffer(reserve=self.chunk_cells * per_cell, dynamic=True)
            self._allocated["stream_buffer"] = self.chunk_cells * per_cell

    def _allocate_resident(self, piece_room: int) -> None:
        """(Re)allocate the resident cell records and index buffer with room for ``piece_room``
        near-plane pieces after the mesh's cells; the vertex arrays are rebuilt on next use."""
        m = self.volume.n_tets
        for vao in self._vaos.values():
            vao.release()
        self._vaos.clear()
        for old in (self._cells_buffer, self._index):
            if old is not None:
                old.release()
        cells = m + piece_room
        self._cells_buffer = self.ctx.buffer(reserve=cells * self.per_cell_bytes)
        self._cells_buffer.write(self._cells.tobytes())
        self._index = self.ctx.buffer(reserve=cells * 4, dynamic=True)
        self._allocated["cell_buffer"] = cells * self.per_cell_bytes
        self._allocated["index_buffer"] = cells * 4
        self._stream = self._cells_buffer
        self._piece_room = piece_room

    def _allocate_vertices(self, piece_room: int) -> None:
        """The 'ssbo' vertex buffer with room for 4 vertices per near-plane piece."""
        n = self.volume.n_vertices
        if self._vertex_ssbo is not None:
            self._vertex_ssbo.release()
        self._vertex_ssbo = self.ctx.buffer(reserve=(n + 4 * piece_room) * 16)
        self._vertex_ssbo.write(self._verts.tobytes())
        self._allocated["vertex_ssbo"] = (n + 4 * piece_room) * 16
        self._vertex_room = piece_room

    def _room_for_pieces(self, count: int) -> None:
        """Grow the resident buffers (and the 'ssbo' vertices) to hold ``count`` pieces."""
        grow = max(2 * count, 1024)
        extra = 0
        if self.resident and count > self._piece_room:
            extra += (grow - self._piece_room) * (self.per_cell_bytes + 4)
        if self.fetch == "ssbo" and count > self._vertex_room:
            extra += (grow - self._vertex_room) * 64
        if not extra:
            return
        if self.gpu_bytes + extra > self.budget_bytes:
            raise HaptError(
                f"the {count} cells the near plane cuts need {extra} more bytes than the budget "
                f"of {self.budget_bytes} leaves; move the camera's near plane (clip start) or "
                "raise budget_bytes")
        if self.resident and count > self._piece_room:
            self._allocate_resident(grow)
        if self.fetch == "ssbo" and count > self._vertex_room:
            self._allocate_vertices(grow)

    # ------------------------------------------------------------------ data
    def set_scalars(self, normalized_scalars: np.ndarray):
        """Replace the per-vertex normalised scalars (one frame of a time series)."""
        s = np.asarray(normalized_scalars, dtype=np.float32)
        if s.shape != (self.volume.n_vertices,):
            raise HaptError(f"expected {self.volume.n_vertices} scalars, got {s.shape}")
        verts = np.empty((self.volume.n_vertices, 4), dtype=np.float32)
        verts[:, :3] = self.volume.positions
        verts[:, 3] = s
        self._scalars = s
        self._verts = verts
        if self.fetch == "attributes":
            self._cells = verts[self.volume.tets]  # (M, 4, 4): the per-cell records
            if self._cells_buffer is not None:
                self._cells_buffer.write(self._cells.tobytes())
        else:
            self._cells = np.ascontiguousarray(self.volume.tets, dtype=np.int32)
            if self._vertex_ssbo is None:
                self._allocate_vertices(0)
            else:
                self._vertex_ssbo.write(verts.tobytes())
        self._smin = self._scalars[self.volume.tets].min(axis=1)
        self._smax = self._scalars[self.volume.tets].max(axis=1)

    def _piece_records(self, split) -> np.ndarray:
        """The records of all near-plane pieces of ``split``: (S, 4, 4) float32 vertices
        ('attributes'), or, for 'ssbo', (S, 4) int32 indices of their vertices, which are written
        to the vertex buffer after the mesh's."""
        n = len(split.parent)
        verts = np.empty((n, 4, 4), dtype=np.float32)
        verts[..., :3] = split.piece_positions(self.volume.positions, self.volume.tets)
        verts[..., 3] = split.interpolate(self._scalars, self.volume.tets)
        if self.fetch == "attributes":
            return verts
        self._vertex_ssbo.write(verts.tobytes(), offset=self.volume.n_vertices * 16)
        return (self.volume.n_vertices + np.arange(4 * n, dtype=np.int32)).reshape(n, 4)

    # ------------------------------------------------------------------ GL objects
    def _program(self, mode: str, integration: str, null: bool = False, perspective: bool = False,
                 n_iso: int = MAX_ISO):
        key = (mode, integration, null, perspective) + ((n_iso,) if mode != "dvr" and not null else ())
        if key in self._programs:
            return self._programs[key], key
        defines = {"TTT_TABLE": glsl_table(), "COLLINEAR_PX": repr(float(COLLINEAR_PX)),
                   **self.extra_defines}
        if mode == "iso":  # the smallest max_vertices for this many iso-values (it costs speed)
            defines["ISO_MAX_VERTICES"] = 4 * max(1, int(n_iso))
        if self.fetch == "ssbo":  # storage buffers: the stages compile as #version 430
            defines.update(FETCH_SSBO=1, GLSL_VERSION=GL_REQUIRES["ssbo"].version)
        if integration == "average":
            defines["INTEGRATION_AVERAGE"] = 1
        if mode == "dvr+iso" and not null:
            # the fragment stage visits the iso-values in an unrolled loop of N_ISO steps
            defines["ISO_IN_DVR"] = 1
            defines["N_ISO"] = max(1, int(n_iso))
        if perspective:
            defines["PERSPECTIVE"] = 1
        if null == "emit":
            geom, frag = "hapt_emit.geom", "hapt.frag"
        elif null:
            geom, frag = "hapt_null.geom", "hapt.frag"
        elif mode == "iso":
            geom, frag = "hapt_iso.geom", "hapt_iso.frag"
        else:
            geom, frag = "hapt_dvr.geom", "hapt.frag"
        self._programs[key] = load_program(self.ctx, vertex="hapt.vert", geometry=geom, fragment=frag,
                                           defines=defines)
        return self._programs[key], key

    def _vao(self, key):
        """The vertex array of program ``key`` over the current cell buffer (made on first use
        and again after the resident buffers grow)."""
        if key not in self._vaos:
            prog = self._programs[key]
            idx = dict(index_buffer=self._index, index_element_size=4) if self.resident else {}
            if self.fetch == "attributes":
                self._vaos[key] = self.ctx.vertex_array(
                    prog, [(self._stream, "4f 4f 4f 4f", "in_v0", "in_v1", "in_v2", "in_v3")], **idx)
            else:
                self._vaos[key] = self.ctx.vertex_array(prog, [(self._stream, "4i", "in_index")], **idx)
        return self._vaos[key]

    def _target_for(self, camera) -> RenderTarget:
        if camera.width * camera.height * 16 > self._target_reserve:
            raise HaptError(
                f"a {camera.width}x{camera.height} image exceeds the render-target reserve "
                f"({self._target_reserve // 16} pixels); pass max_image_pixels"
            )
        self._target = sized_target(self._target, camera, self.ctx)
        self._allocated["render_target"] = camera.width * camera.height * 16
        return self._target

    @property
    def gpu_bytes(self) -> int:
        """Bytes of GPU memory this renderer allocated (buffers, textures, target)."""
        return int(sum(self._allocated.values()))

    # ------------------------------------------------------------------ rendering
    def visible_cells(self, order: np.ndarray, tf_table: np.ndarray, iso_values=(), mode="dvr") -> np.ndarray:
        """Early discard on the CPU (thesis 3.4): drop cells that cannot contribute -- in DVR a
        scalar interval with zero attenuation and no iso-value; in 'iso' mode a cell crossing no
        iso-value."""
        smin, smax = self._smin[order], self._smax[order]
        if mode == "iso":
            keep = np.zeros(len(order), dtype=bool)
            for v in iso_values:
                keep |= (smin <= v) & (v <= smax)
            return order[keep]
        from .common import transparent_tets

        empty = transparent_tets(smin, smax, tf_table, iso_values)
        return order[~empty]

    def render(self, camera, tf, *, mode: str = "dvr", iso=(), integration: str = "psi",
               sort: str | np.ndarray = "centroid", background=None, discard: bool = True,
               lighting=DEFAULT_LIGHTING, null: bool | str = False):
        """Render one frame. ``null`` (bench probes): True = the null pass (geometry stage emits
        nothing), 'emit' = unclassified 4-triangle strips (the emission floor).
        ``sort``: 'centroid', 'exact' (MPVONC) or a precomputed order (back to front).
        ``iso``: up to 4 ``(value_in_data_units, rgba)``. Returns ``(image, timings)``; timings
        in ms: sort_ms, filter_ms, draw_ms (upload + GPU, finished), readback_ms, frame_ms, plus
        cells_drawn, chunks, gpu_bytes, sort_cached (the view's order was reused)."""
        if mode not in MODES:
            raise HaptError(f"mode must be one of {MODES}, got {mode!r}")
        if integration not in INTEGRATIONS:
            raise HaptError(f"integration must be one of {INTEGRATIONS}, got {integration!r}")
        iso_values, iso_colours = parse_iso(iso, self.volume.scalar_range, HaptError)
        if mode != "dvr" and len(iso_values) == 0:
            raise HaptError(f"mode {mode!r} needs at least one iso-value")
        if mode == "dvr":
            iso_values, iso_colours = iso_values[:0], iso_colours[:0]
        t0 = time.perf_counter()
        sort_cached = False
        if isinstance(sort, str):
            # the order depends on the mesh and the view only: reuse it while the view is unchanged
            key = (sort, camera.view.tobytes(), bool(camera.is_perspective))
            if key == self._order_key:
                order, sort_cached = self._order, True
            else:
                if sort == "centroid":
                    order = centroid_order_fast(self.volume.centroids, camera)
                else:
                    order = _sort(self.volume, camera, sort)
                self._order_key, self._order = key, order
        else:
            order = np.asarray(sort, dtype=np.int64).ravel()
            if order.size and (order.min() < 0 or order.max() >= self.volume.n_tets):
                raise HaptError(f"sort order has cell indices outside [0, {self.volume.n_tets})")
        t1 = time.perf_counter()
        table = transfer_table(tf)
        if discard and not null and not (mode != "iso" and np.all(table[:, 3] > 0)):
            order = self.visible_cells(order, table, iso_values, mode)
        # the near plane: hidden cells left out, cut cells replaced by their visible pieces
        # (not for surfaces alone: the GL clipper cuts those exactly)
        split = self.near_split(camera) if mode != "iso" else None
        ids = expanded_order(order, split)
        records = None
        if split is not None and len(split.parent):
            self._room_for_pieces(len(split.parent))
            records = self._piece_records(split)
            if self.resident:
                self._cells_buffer.write(records.tobytes(), offset=self.volume.n_tets * self.per_cell_bytes)
        t2 = time.perf_counter()

        ctx = self.ctx
        persp = bool(camera.is_perspective)
        prog, key = self._program(mode, integration, null, persp, len(iso_values))
        vao = self._vao(key)
        self._tf_tex = tf_texture(ctx, table, self._tf_tex)
        self._allocated["tf_texture"] = table.nbytes
        prog["view"].write(camera.gl_matrix(camera.view))
        if "proj" in prog:
            proj = camera.without_far_plane() if mode == "iso" else camera.projection
            prog["proj"].write(camera.gl_matrix(proj))
        set_viewport_uniform(prog, camera)
        bind_tables(prog, self._tf_tex, len(table), self._psi_tex, self.psi_resolution)
        if mode != "dvr" and not null:
            n = len(iso_values)
            vals = np.zeros(MAX_ISO, dtype=np.float32)
            cols = np.zeros((MAX_ISO, 4), dtype=np.float32)
            vals[:n], cols[:n] = iso_values, iso_colours
            if "n_iso" in prog:
                prog["n_iso"].value = n
            # the TF at each iso-value ('dvr+iso': the split pieces' inner ends), as the texture's
            # linear filter gives it at s (N - 1) between entries
            grid = np.arange(len(table), dtype=np.float64) / (len(table) - 1)
            at_iso = np.stack([np.interp(np.clip(vals, 0.0, 1.0), grid, table[:, c]) for c in range(4)],
                              axis=1).astype(np.float32)
            # the active length of the arrays: 4 ('iso'), N_ISO ('dvr+iso', unused slots optimised out)
            for name, data in (("iso_value", vals), ("iso_rgba", cols), ("iso_transfer", at_iso)):
                if name in prog:
                    prog[name].write(data[:prog[name].array_length].tobytes())
            prog["lighting"].value = tuple(float(x) for x in lighting)
        if self.fetch == "ssbo":
            self._vertex_ssbo.bind_to_storage_buffer(0)

        import moderngl

        m = self.volume.n_tets

        def gather(part):  # the records of cells and pieces, in draw order
            if records is None:
                return self._cells[part]
            out = np.empty((len(part),) + self._cells.shape[1:], dtype=self._cells.dtype)
            whole = part < m
            out[whole] = self._cells[part[whole]]
            out[~whole] = records[part[~whole] - m]
            return out

        def draw():  # -> number of draw calls (chunks)
            if self.resident:
                if len(ids):
                    self._index.orphan()
                    self._index.write(np.ascontiguousarray(ids, dtype=np.int32))
                    vao.render(moderngl.POINTS, vertices=len(ids))
                return 1
            chunks = 0
            for a in range(0, len(ids), self.chunk_cells):
                part = ids[a:a + self.chunk_cells]
                self._stream.orphan()
                self._stream.write(np.ascontiguousarray(gather(part)))
                vao.render(moderngl.POINTS, vertices=len(part))
                chunks += 1
            return chunks

        frame = draw_back_to_front(ctx, self._target_for(camera), draw, background)
        timings = stage_timings(("sort_ms", "filter_ms", "draw_ms", "readback_ms"),
                                (t0, t1, t2, frame.drawn, frame.read))
        timings.update({
            "cells_drawn": int(len(ids)),
            "sort_cached": sort_cached,
            "chunks": frame.value,
            "gpu_bytes": self.gpu_bytes,
            "near_cut_cells": 0 if split is None else int(split.cut.sum()),
            "near_hidden_cells": 0 if split is None else int(split.hidden.sum()),
        })
        image = frame.image
        return image, timings

    def release(self):
        for vao in self._vaos.values():
            vao.release()
        for prog in self._programs.values():
            prog.release()
        self._vaos.clear()
        self._programs.clear()
        for obj in (self._stream, self._index, self._vertex_ssbo, self._tf_tex, self._psi_tex):
            if obj is not None:
                obj.release()
        if self._target is not None:
            self._target.release()
        self._stream = self._vertex_ssbo = self._tf_tex = self._psi_tex = self._target = None
        self._index = self._cells_buffer = None


def image_reserve(camera) -> int:
    """Pixels of render target to reserve in the budget for ``camera`` (at least 1024 x 1024)."""
    return max(1 << 20, int(camera.width) * int(camera.height))


def render_hapt(volume, camera, tf, *, mode: str = "dvr", iso=(), integration: str = "psi",
                sort="centroid", background=None, budget_bytes: int = 256 << 20,
                fetch: str = "attributes", discard: bool = True):
    """Render a TetVolume (or each frame of a TimeSeries: returns lists) with HAPT.

    Returns ``(image, timings)``: float32 (H, W, 4) premultiplied RGBA, row 0 bottom.
    """
    from ..volume.model import TimeSeries

    if isinstance(volume, TimeSeries):
        return render_time_series(volume, camera, tf, mode=mode, iso=iso, integration=integration,
                                  sort=sort, background=background, budget_bytes=budget_bytes,
                                  fetch=fetch, discard=discard)
    r = HaptRenderer(volume, fetch=fetch, budget_bytes=budget_bytes,
                     max_image_pixels=image_reserve(camera))
    try:
        return r.render(camera, tf, mode=mode, iso=iso, integration=integration, sort=sort,
                        background=background, discard=discard)
    finally:
        r.release()


def render_time_series(series, camera, tf, **kw):
    """HAPT over a TimeSeries, frame by frame (thesis 3.4 "Time-Varying Rendering"): a series on
    one mesh keeps one renderer and re-streams the cells with each frame's scalars (the visibility
    order depends on the mesh only and is computed once); a series of meshes renders each one.
    Returns ``(images, timings)`` lists."""
    budget = kw.pop("budget_bytes", 256 << 20)
    fetch = kw.pop("fetch", "attributes")
    images, timings = [], []
    if series.mesh is not None:
        first = series.frame(0)
        r = HaptRenderer(first, fetch=fetch, budget_bytes=budget, max_image_pixels=image_reserve(camera))
        try:
            sort = kw.pop("sort", "centroid")
            order = _sort(first, camera, sort) if isinstance(sort, str) else np.asarray(sort)
            for i in range(len(series)):
                if i:
                    r.set_scalars(series.frame(i).normalized_scalars)
                img, t = r.render(camera, tf, sort=order, **kw)
                images.append(img)
                timings.append(t)
        finally:
            r.release()
    else:
        for i in range(len(series)):
            img, t = render_hapt(series.frame(i), camera, tf, budget_bytes=budget, fetch=fetch, **kw)
            images.append(img)
            timings.append(t)
    return images, timings

