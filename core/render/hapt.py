"""HAPT: Hardware-Assisted Projected Tetrahedra (thesis 3.4, Fig. 3.13-3.14; appendices C, D).

Pipeline (one pass after sorting): the sorted tetrahedra are streamed as one point primitive
each; the vertex stage (``hapt.vert``) transforms the four vertices; the geometry stage
classifies the projection with the four cross products and the Ternary Truth Table
(:mod:`core.render.classification`), computes the thick vertex and its
(scalar_front, scalar_back, thickness) and emits 1-4 triangles (``hapt_dvr.geom``), or marching
tetrahedra iso-surface triangles (``hapt_iso.geom``); orthographic DVR draws one triangle per cell
covering its projection instead, with the face planes' depths, from which each fragment takes its
segment exactly (``hapt_silhouette.glsl``: a third of the fan's triangles for the same
fragments), and by default without a geometry stage: three vertices per cell, each vertex-stage
invocation reading the cell from textures and writing its own corner (``hapt_silhouette.vert``,
:mod:`core.render.hapt_textures`; ``silhouette_stage='geometry'``: one point per cell through
``hapt_silhouette.geom``, the same triangles; docs/benchmarks.md); the fragment stage integrates the segment
by partial pre-integration or PT averaging (``hapt.frag``), blended back to front
(ONE, ONE_MINUS_SRC_ALPHA) into an RGBA32F target.

Modes: ``'dvr'``, ``'iso'`` (marching tetrahedra, flat normals, head light) and ``'dvr+iso'``
(one program per iso count: the DVR fragments split the ray integral at every iso-value the
segment crosses and composite the cell's shaded iso colour between the pieces, which orders DVR
and surface exactly inside the cell; the crossings are visited front to back from the sign of
sb - sf in an unrolled loop, without local arrays or sorting; the iso-surface's coverage is that
of the crossing segments).

Stages, one module each: the visibility sort (:mod:`core.render.hapt_sort`: centroid depths
in float32 by a two-pass radix sort, or MPVONC; the order is reused while the view does not
change, ``timings['sort_cached']``), the geometry upload (:mod:`core.render.hapt_upload`: the
cell records, resident on the GPU with a per-frame 4-byte index buffer when the mesh fits
``budget_bytes``, else streamed through one fixed-size buffer; ``fetch='attributes'`` or
``'ssbo'``, which measure the same on llvmpipe, docs/benchmarks.md "HAPT") and the draw, this
module (programs, uniforms, the blended pass). The budget (default 256 MB) covers everything
allocated: cell records, resident vertices for 'ssbo', psi and TF textures, the render target
reserved for ``max_image_pixels``.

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
from .common import (PSI_SERIES_MAX, TF_FINE_SAMPLES, bind_tables, draw_back_to_front, fine_tf_texture, psi_texture,
                     psi_series_applies, set_viewport_uniform, sized_target, stage_timings, transfer_table)
from .errors import HaptError
from .hapt_sort import SORTS, centroid_order_fast, depth_order, sort_cells
from .hapt_textures import TEXTURE_WIDTH_LOG2, CellTextures
from .hapt_upload import RECORD_BYTES, CellRecords
from .iso import MAX_ISO, parse_iso
from .near_clip import SplitCache, expanded_order

__all__ = ["HaptRenderer", "HaptError", "render_hapt", "render_time_series", "image_reserve",
           "depth_order", "centroid_order_fast", "sort_cells", "MODES", "INTEGRATIONS", "SORTS", "FETCHES",
           "GL_REQUIRES", "DEFAULT_LIGHTING"]

MODES = ("dvr", "iso", "dvr+iso")
INTEGRATIONS = ("psi", "average")
FETCHES = ("attributes", "ssbo")
#: ambient, diffuse, specular, shininess of the head light on iso-surfaces
DEFAULT_LIGHTING = (0.25, 0.75, 0.3, 32.0)


#: GL needed per vertex-fetch path (core.gpu.requirements): 'attributes' runs on macOS's 4.1 core;
#: integer textures: the cell texture of orthographic DVR without a geometry stage (hapt_textures)
GL_REQUIRES = {"attributes": requires(410, "geometry_shaders", "float_targets", "integer_textures"),
               "ssbo": requires(430, "geometry_shaders", "float_targets", "integer_textures", "storage_buffers")}


class HaptRenderer:
    """GPU resources of HAPT for one volume: programs, the streaming buffer, TF/psi textures.

    ``render(camera, tf, ...)`` -> ``(image, timings)``; image float32 (H, W, 4) premultiplied,
    row 0 bottom. Reuse one renderer across frames and views (the sort is redone per call; a
    time step changes scalars only: :meth:`set_scalars`).
    """

    def __init__(self, volume: TetVolume, *, fetch: str = "attributes", budget_bytes: int = 256 << 20,
                 psi_resolution: int = 1024, chunk_cells: int | None = None,
                 max_image_pixels: int = 1024 * 1024, resident: bool | None = None, ctx=None):
        # GPU objects made before a failure (e.g. the budget check) are released, not leaked
        self._programs = {}
        self._tf_tex = self._psi_tex = self._target = self.records = self._textures = None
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
        #: extra GLSL defines for every program (bench probes), set before the first render
        self.extra_defines: dict = {}
        #: orthographic DVR draws one triangle per cell covering its projection
        #: (hapt_silhouette.glsl); False: the thick-vertex fan of hapt_dvr.geom (3-4 triangles),
        #: kept for perspective, 'dvr+iso' and comparisons (bench/hapt_variants.py)
        self.silhouette = True
        #: where the silhouette triangles come from: 'vertex' (hapt_silhouette.vert, three
        #: vertices per cell read from textures, no geometry stage) or 'geometry'
        #: (hapt_silhouette.geom, one point per cell); the same triangles and fragments. Streamed
        #: records, and a mesh whose textures do not fit the budget or the context's largest
        #: texture, are drawn through 'geometry'.
        self.silhouette_stage = "vertex"
        #: draw calls of a vertex-stage frame, each over a consecutive range of the sorted cells
        #: and flushed (llvmpipe rasterises one while the main thread bins the next); None: by
        #: cell count (:func:`core.render.hapt_textures.draw_calls`), 1: one draw (benches)
        self.draw_calls = None
        self._textures_fit = None
        # psi looked up unfiltered: its error is weighted by the colour change along the segment
        # (C = F (1 - zeta) + (B - F)(psi - zeta)), so the nearest of 1024^2 entries images as
        # well as the filtered 512^2 table (docs/benchmarks.md, "Making HAPT faster")
        self._psi_tex = psi_texture(self.ctx, psi_resolution, nearest=True)
        self.psi_resolution = psi_resolution
        #: psi from its Taylor series instead of the table (gpu_shaders/psi_series.glsl: closer
        #: to the exact psi than the table's nearest entry, and cheaper) in the frames where every
        #: segment's optical depth D_f + D_b is at most this (twice the TF's largest attenuation
        #: times the longest cell edge in view space); 0: always the table
        self.psi_series = PSI_SERIES_MAX
        self._longest_edge = None
        self._allocated = {"psi_texture": psi_resolution * psi_resolution * 4}
        self._order_key = None
        self._order = None
        #: the near-plane split of the current camera (core.render.near_clip)
        self.near_split = SplitCache(volume.positions, volume.tets)
        # the budget covers everything allocated here: resident vertices, psi and TF textures,
        # the RGBA32F target (reserved for up to max_image_pixels) and the cell records
        self._target_reserve = int(max_image_pixels) * 16
        reserved = self._allocated["psi_texture"] + TF_FINE_SAMPLES * 16 + self._target_reserve
        self.records = CellRecords(self.ctx, volume, fetch, budget_bytes, reserved, self._allocated,
                                   chunk_cells=chunk_cells, resident=resident)

    @property
    def budget_bytes(self) -> int:
        return self.records.budget_bytes

    @property
    def resident(self) -> bool:
        """Whether the cell records stay on the GPU (:mod:`core.render.hapt_upload`)."""
        return self.records.resident

    @property
    def chunk_cells(self) -> int:
        return self.records.chunk_cells

    @property
    def per_cell_bytes(self) -> int:
        return RECORD_BYTES[self.fetch]

    # ------------------------------------------------------------------ data
    def set_scalars(self, normalized_scalars: np.ndarray):
        """Replace the per-vertex normalised scalars (one frame of a time series)."""
        self.records.set_scalars(normalized_scalars)
        if self._textures is not None:
            self._textures.set_scalars(normalized_scalars)

    # ------------------------------------------------------------------ GL objects
    def _vertex_stage(self, mode: str, null, perspective: bool) -> bool:
        """Whether this draw is the silhouette from the vertex stage (:attr:`silhouette_stage`),
        the cell textures made on first use (when they fit the budget and the context)."""
        if not (self.silhouette and self.silhouette_stage == "vertex" and mode == "dvr"
                and not perspective and not null and self.records.resident):
            return False
        if self._textures_fit is None:
            self._textures_fit = CellTextures.fits(self.ctx, self.volume, self._budget_left())
            if self._textures_fit:
                self._textures = CellTextures(self.ctx, self.volume, self.records.scalars, self._allocated)
        return self._textures_fit

    def _budget_left(self) -> int:
        """Bytes of the budget not allocated nor reserved (the TF texture and the render target
        have their reserves whether allocated yet or not)."""
        held = sum(v for k, v in self._allocated.items() if k not in ("tf_texture", "render_target"))
        return self.budget_bytes - held - TF_FINE_SAMPLES * 16 - self._target_reserve

    def _psi_by_series(self, table: np.ndarray, camera) -> bool:
        """Whether every segment of this frame has an optical depth D_f + D_b <= psi_series: a
        segment lies inside one cell (or a near-plane piece of it), so it is no longer than the
        cell's longest edge, times the view's largest scale; D_f, D_b <= the TF's largest
        attenuation times that length."""
        if self.psi_series <= 0:
            return False
        if self._longest_edge is None:  # once per mesh, in chunks of cells (bounded memory)
            longest = 0.0
            tets, pos = self.volume.tets, self.volume.positions
            for start in range(0, len(tets), 1 << 20):
                p = pos[tets[start:start + (1 << 20)]]
                for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)):
                    longest = max(longest, float(np.max(np.sum((p[:, i] - p[:, j]) ** 2, axis=1))))
            self._longest_edge = float(np.sqrt(longest))
        scale = float(np.linalg.norm(np.asarray(camera.view, dtype=np.float64)[:3, :3], 2))
        return psi_series_applies(table, self._longest_edge * scale, self.psi_series)

    def _program(self, mode: str, integration: str, null: bool = False, perspective: bool = False,
                 n_iso: int = MAX_ISO, vertex_stage: bool = False, series: bool = False):
        silhouette = self.silhouette and mode == "dvr" and not perspective and not null
        series = bool(series) and integration == "psi" and mode != "iso" and not null
        key = (mode, integration, null, perspective, silhouette, vertex_stage, series) + (
            (n_iso,) if mode != "dvr" and not null else ())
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
        if series:
            defines["PSI_SERIES"] = 1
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
        elif silhouette and vertex_stage:
            defines.update(SILHOUETTE=1, TEXTURE_WIDTH_LOG2=TEXTURE_WIDTH_LOG2)
            defines.pop("GLSL_VERSION", None)  # textures only: GLSL 4.10 with either fetch
            defines.pop("FETCH_SSBO", None)
            self._programs[key] = load_program(self.ctx, vertex="hapt_silhouette.vert", fragment="hapt.frag",
                                               defines=defines)
            return self._programs[key], key
        elif silhouette:
            geom, frag = "hapt_silhouette.geom", "hapt.frag"
            defines["SILHOUETTE"] = 1
        else:
            geom, frag = "hapt_dvr.geom", "hapt.frag"
        self._programs[key] = load_program(self.ctx, vertex="hapt.vert", geometry=geom, fragment=frag,
                                           defines=defines)
        return self._programs[key], key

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
        smin, smax = self.records.smin[order], self.records.smax[order]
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
                    order = sort_cells(self.volume, camera, sort)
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
        persp = bool(camera.is_perspective)
        vertex_stage = self._vertex_stage(mode, null, persp)
        if vertex_stage:
            records = None
            self._textures.put_pieces(split, self.records.piece_vertices(split), self._budget_left())
        else:
            records = self.records.upload_pieces(split)
        t2 = time.perf_counter()

        ctx = self.ctx
        prog, key = self._program(mode, integration, null, persp, len(iso_values), vertex_stage,
                                  self._psi_by_series(table, camera))
        if vertex_stage:
            vao = self._textures.vertex_array(key, prog)
            self._textures.bind(prog)
        else:
            vao = self.records.vertex_array(key, prog)
        self._tf_tex = fine_tf_texture(ctx, table, self._tf_tex)
        tf_samples = self._tf_tex.size[0]
        self._allocated["tf_texture"] = tf_samples * 16
        prog["view"].write(camera.gl_matrix(camera.view))
        if "proj" in prog:
            proj = camera.without_far_plane() if mode == "iso" else camera.projection
            prog["proj"].write(camera.gl_matrix(proj))
        set_viewport_uniform(prog, camera)
        bind_tables(prog, self._tf_tex, tf_samples, self._psi_tex, self.psi_resolution)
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
        if vertex_stage:
            draw = lambda: self._textures.draw(vao, ids, self.draw_calls)  # noqa: E731
        else:
            self.records.bind()
            draw = lambda: self.records.draw(vao, ids, records)  # noqa: E731
        frame = draw_back_to_front(ctx, self._target_for(camera), draw, background)
        timings = stage_timings(("sort_ms", "filter_ms", "draw_ms", "readback_ms"),
                                (t0, t1, t2, frame.drawn, frame.read))
        timings.update({
            "cells_drawn": int(len(ids)),
            "sort_cached": sort_cached,
            "vertex_stage_silhouette": vertex_stage,
            "chunks": frame.value,
            "gpu_bytes": self.gpu_bytes,
            "near_cut_cells": 0 if split is None else int(split.cut.sum()),
            "near_hidden_cells": 0 if split is None else int(split.hidden.sum()),
        })
        image = frame.image
        return image, timings

    def release(self):
        if self.records is not None:  # its vertex arrays go before the programs
            self.records.release()
        if self._textures is not None:
            self._textures.release()
            self._textures = None
        for prog in self._programs.values():
            prog.release()
        self._programs.clear()
        for obj in (self._tf_tex, self._psi_tex, self._target):
            if obj is not None:
                obj.release()
        self._tf_tex = self._psi_tex = self._target = None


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
            order = sort_cells(first, camera, sort) if isinstance(sort, str) else np.asarray(sort)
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

