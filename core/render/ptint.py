"""PTINT and IPTINT: projected tetrahedra in two fragment-shader steps (thesis 3.3, Fig. 3.9-3.11;
appendix D), with the PT averaging ('pt', the thesis's "Basic"), partial pre-integration
('ptint', "+INT") or partial pre-integration plus per-fragment, gradient-lit iso-surfaces
('iptint', "+ISO", Table 5.8).

Pipeline per frame:

1. **Step 1** (``ptint_step1.vert|frag``): the mesh lives on the GPU as textures -- the
   Tetrahedra Texture (RGBA32I vertex indices), the Vertices Texture (RGBA32F x, y, z, normalised
   scalar) and, for IPTINT, the Gradients Texture (per-vertex gradients,
   :func:`core.volume.gradients.vertex_gradients`). One fragment per tetrahedron classifies its
   projection (appendix D's four cross products and the Ternary Truth Table of
   :mod:`core.render.classification`, the same as HAPT's), computes the thick vertex, its
   (scalar_front, scalar_back, thickness), the centroid depth and, for IPTINT, the front and back
   gradients, into 2 (PTINT) or 4 (IPTINT) RGBA32F render targets (MRT).
2. **CPU** (:mod:`core.render.ptint_arrays`, "Preparing the Arrays"): the targets are read back;
   the tetrahedra are sorted by the step-1 centroid depth (``sort='centroid'``: a full sort, the
   thesis's merge sort for still frames; ``'slices'``: the thesis's cheap bucket sort for
   rotation), cells that cannot contribute are dropped
   (:func:`core.render.common.transparent_tets`), the thick vertices are written after the mesh
   vertices in the vertex buffers and the index buffer of triangle fans is built (vectorised,
   padded with primitive restarts: the equivalent of the thesis's ``glMultiDrawElements``).
3. **Step 2** (``ptint_step2.vert|frag``): the fans are drawn back to front, blended
   (ONE, ONE_MINUS_SRC_ALPHA) into an RGBA32F target; the fragment stage integrates each segment
   and, for IPTINT, detects the iso-values between scalar_front and scalar_back and Phong-shades
   them with the normal blended from the front and back gradients (thesis 3.3 "Rendering
   Iso-surfaces"); several iso-values, opaque or translucent, DVR + ISO or ISO alone.

The thin vertices are the mesh's own vertices (shared by all their tetrahedra, not copied per
tetrahedron as in the original), so the GPU holds per tetrahedron: one texel of the Tetrahedra
Texture (16 B), 2 or 4 step-1 texels (32 / 64 B), one thick vertex (32 / 64 B) and 7 indices
(28 B), plus per vertex 16 B of texture (32 B with gradients) and 32 B (64 B) of thin vertex:
:attr:`PtintRenderer.gpu_bytes`.

Orthographic and perspective cameras, the same conventions as HAPT: float32 (H, W, 4)
premultiplied RGBA, row 0 bottom; in perspective the segment is measured along each pixel's
eye ray (front surface perspective-correct, the back surface from perspective-correct
attributes too, see ``ptint_step2.vert``). Any camera, as HAPT: the volume is drawn from the
near plane on; the cells the plane cuts are split on the CPU (:mod:`core.render.near_clip`),
their pieces go through the CPU twin of step 1 (:func:`core.render.ptint_arrays.piece_vertices`).
"""
from __future__ import annotations

import time

import numpy as np

from ..gpu import RenderTarget, get_context, load_program
from ..gpu.requirements import GLRequirementError, check_context, requires
from ..volume.model import TetVolume
from .classification import COLLINEAR_PX, glsl_table
from .common import (bind_tables, draw_back_to_front, psi_texture, set_viewport_uniform, stage_timings,
                     tf_texture, sized_target, transfer_table, transparent_tets)
from .errors import PtintError
from .iso import parse_iso
from .near_clip import SplitCache
from .ptint_arrays import (CODE_TABLE, DEFAULT_SLICES, FAN_SLOTS, FAN_TEMPLATE, LONE_BACK, PIECE_VERTICES,
                           RESTART, TEXTURE_WIDTH, cell_order, extended_cells, fan_index_buffer,
                           fan_indices, grid, padded, piece_vertices, slices_order)
from .ptint_shading import Light, set_iso_uniforms

__all__ = ["PtintRenderer", "PtintError", "Light", "render_ptint", "slices_order", "fan_indices",
           "extended_cells", "VARIANTS", "SORTS", "TEXTURE_WIDTH", "FAN_SLOTS", "FAN_TEMPLATE",
           "CODE_TABLE", "RESTART", "DEFAULT_SLICES", "LONE_BACK", "PIECE_VERTICES", "GL_REQUIRES"]

VARIANTS = ("pt", "ptint", "iptint")
SORTS = ("centroid", "slices", "exact")


#: GL needed by PT, PTINT and IPTINT (core.gpu.requirements): runs on macOS's 4.1 core profile
GL_REQUIRES = requires(410, "float_targets", "integer_textures")


class PtintRenderer:
    """GPU resources of PTINT / IPTINT for one volume (textures, targets, vertex/index buffers).

    ``render(camera, tf, variant=..., ...)`` -> ``(image, timings)``. One renderer serves all three
    variants; the gradient texture and buffers are allocated on the first IPTINT frame.
    """

    def __init__(self, volume: TetVolume, *, psi_resolution: int = 512, ctx=None):
        if volume.n_tets == 0:
            raise PtintError(f"{volume.source or volume.name}: the volume has no tetrahedra")
        self.ctx = ctx or get_context()
        try:
            check_context(GL_REQUIRES, self.ctx)
        except GLRequirementError as exc:
            raise PtintError(f"PTINT {exc}") from None
        max_tex = int(self.ctx.info.get("GL_MAX_TEXTURE_SIZE", 16384))
        self.volume = volume
        self.n_vertices = int(volume.n_vertices)
        self.n_tets = int(volume.n_tets)
        self.tet_grid = grid(self.n_tets)
        self.vertex_grid = grid(self.n_vertices)
        for what, (w, h) in (("tetrahedra", self.tet_grid), ("vertices", self.vertex_grid)):
            if h > max_tex:
                raise PtintError(f"{volume.source or volume.name}: too many {what} for a "
                                 f"{TEXTURE_WIDTH} x {max_tex} texture")
        self.n_slots = self.tet_grid[0] * self.tet_grid[1]  # thick vertices (padded)
        self._programs: dict = {}
        self._vaos: dict = {}
        self._allocated: dict = {}
        self._tf_tex = None
        self.psi_resolution = psi_resolution
        self._psi_tex = psi_texture(self.ctx, psi_resolution)
        self._allocated["psi_texture"] = psi_resolution * psi_resolution * 4
        self._target = None
        self._step1_targets: dict = {}
        self._grad_tex = None
        self._buffers: dict = {}

        import moderngl

        tw, th = self.tet_grid
        tets = padded(np.ascontiguousarray(volume.tets, dtype=np.int32), th, tw)
        self._tets_tex = self.ctx.texture((tw, th), 4, data=tets.tobytes(), dtype="i4")
        self._tets_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._allocated["tets_texture"] = tets.nbytes
        vw, vh = self.vertex_grid
        self._vert_tex = self.ctx.texture((vw, vh), 4, dtype="f4")
        self._vert_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._allocated["vertices_texture"] = vw * vh * 16
        self._thin: dict = {}  # CPU copies of the thin vertices' attributes (buffer regrowth)
        self._piece_room = 0  # near-plane pieces the vertex and index buffers have room for
        self._index = None
        for name in ("position", "segment"):
            self._make_buffer(name)
        self._make_index()
        self._extended = extended_cells(volume.tets, self.n_vertices)
        self._gradients = None
        #: the near-plane split of the current camera (core.render.near_clip)
        self.near_split = SplitCache(volume.positions, volume.tets)
        self.set_scalars(volume.normalized_scalars)

    def _make_buffer(self, name: str) -> None:
        """Vertex buffer ``name``: the N thin vertices, the thick vertex slots of step 1, then
        room for the near-plane pieces (5 vertices each); the thin part is (re)written."""
        if name in self._buffers:
            self._buffers[name].release()
        stride = 16 * (self.n_vertices + self.n_slots + PIECE_VERTICES * self._piece_room)
        self._buffers[name] = self.ctx.buffer(reserve=stride, dynamic=True)
        self._allocated[f"{name}_buffer"] = stride
        if name in self._thin:
            self._buffers[name].write(self._thin[name].tobytes())

    def _make_index(self) -> None:
        if self._index is not None:
            self._index.release()
        n = (self.n_tets + self._piece_room) * FAN_SLOTS * 4
        self._index = self.ctx.buffer(reserve=n, dynamic=True)
        self._allocated["index_buffer"] = n

    def _room_for_pieces(self, count: int) -> None:
        """Grow the vertex and index buffers to hold ``count`` near-plane pieces (the step-2
        vertex arrays are rebuilt on next use)."""
        if count <= self._piece_room:
            return
        self._piece_room = max(2 * count, 1024)
        for name in list(self._buffers):
            self._make_buffer(name)
        self._make_index()
        for key in [k for k in self._vaos if k[0] == "step2"]:
            self._vaos.pop(key).release()

    # ------------------------------------------------------------------ data
    def set_scalars(self, normalized_scalars: np.ndarray, gradients: np.ndarray | None = None):
        """Replace the per-vertex normalised scalars (one frame of a time series); the gradients
        are recomputed on the next IPTINT frame unless given (N, 3)."""
        s = np.asarray(normalized_scalars, dtype=np.float32)
        if s.shape != (self.n_vertices,):
            raise PtintError(f"expected {self.n_vertices} scalars, got {s.shape}")
        self._scalars = s
        verts = np.empty((self.n_vertices, 4), dtype=np.float32)
        verts[:, :3] = self.volume.positions
        verts[:, 3] = s
        vw, vh = self.vertex_grid
        self._vert_tex.write(padded(verts, vh, vw).tobytes())
        # thin vertices: position, and (s, s, 0) as their segment
        pos = verts.copy()
        pos[:, 3] = 0.0
        seg = np.zeros((self.n_vertices, 4), dtype=np.float32)
        seg[:, 0] = seg[:, 1] = s
        self._thin["position"], self._thin["segment"] = pos, seg
        self._buffers["position"].write(pos.tobytes())
        self._buffers["segment"].write(seg.tobytes())
        ts = s[self.volume.tets]
        self._smin, self._smax = ts.min(axis=1), ts.max(axis=1)
        self._gradients = None if gradients is None else np.asarray(gradients, dtype=np.float32)
        if self._grad_tex is not None:
            self._upload_gradients()

    def _upload_gradients(self):
        import moderngl

        g = self._gradients
        if g is None:
            if self.volume.gradients is not None and self._scalars is not None and np.array_equal(
                    self._scalars, self.volume.normalized_scalars):
                g = self.volume.gradients
            else:
                from ..volume.gradients import vertex_gradients

                g = vertex_gradients(positions=self.volume.positions, tets=self.volume.tets,
                                     scalars=self._scalars)
        g = np.asarray(g, dtype=np.float32)
        if g.shape != (self.n_vertices, 3):
            raise PtintError(f"expected ({self.n_vertices}, 3) gradients, got {g.shape}")
        self._gradients = g
        g4 = np.zeros((self.n_vertices, 4), dtype=np.float32)
        g4[:, :3] = g
        vw, vh = self.vertex_grid
        self._thin["gradient_front"] = self._thin["gradient_back"] = g4
        if self._grad_tex is None:
            self._grad_tex = self.ctx.texture((vw, vh), 4, dtype="f4")
            self._grad_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._allocated["gradients_texture"] = vw * vh * 16
            for name in ("gradient_front", "gradient_back"):
                self._make_buffer(name)
        self._grad_tex.write(padded(g4, vh, vw).tobytes())
        self._buffers["gradient_front"].write(g4.tobytes())
        self._buffers["gradient_back"].write(g4.tobytes())

    # ------------------------------------------------------------------ GL objects
    def _step1_program(self, gradients: bool, perspective: bool):
        key = ("step1", gradients, perspective)
        if key not in self._programs:
            defines = {"TTT_TABLE": glsl_table(), "COLLINEAR_PX": repr(float(COLLINEAR_PX))}
            if gradients:
                defines["GRADIENTS"] = 1
            if perspective:
                defines["PERSPECTIVE"] = 1
            prog = load_program(self.ctx, vertex="ptint_step1.vert", fragment="ptint_step1.frag",
                                defines=defines)
            self._programs[key] = prog
            self._vaos[key] = self.ctx.vertex_array(prog, [])
        return self._programs[key], self._vaos[key]

    def _step2_program(self, variant: str, perspective: bool, iso_only: bool, n_iso: int = 0):
        key = ("step2", variant, perspective, iso_only, n_iso)
        if key not in self._programs:
            defines = {}
            if variant == "pt":
                defines["INTEGRATION_AVERAGE"] = 1
            if variant == "iptint":
                defines["GRADIENTS"] = 1
                defines["N_ISO"] = int(n_iso)
                if iso_only:
                    defines["ISO_ONLY"] = 1
            if perspective:
                defines["PERSPECTIVE"] = 1
            self._programs[key] = load_program(self.ctx, vertex="ptint_step2.vert",
                                               fragment="ptint_step2.frag", defines=defines)
        if key not in self._vaos:  # (again after the buffers grew)
            content = [(self._buffers["position"], "4f", "in_position"),
                       (self._buffers["segment"], "4f", "in_segment")]
            if variant == "iptint":
                content += [(self._buffers["gradient_front"], "4f", "in_gradient_front"),
                            (self._buffers["gradient_back"], "4f", "in_gradient_back")]
            self._vaos[key] = self.ctx.vertex_array(self._programs[key], content,
                                                    index_buffer=self._index, index_element_size=4)
        return self._programs[key], self._vaos[key]

    def _step1_target(self, attachments: int) -> RenderTarget:
        t = self._step1_targets.get(attachments)
        if t is None:
            w, h = self.tet_grid
            t = self._step1_targets[attachments] = RenderTarget(w, h, attachments=attachments, ctx=self.ctx)
            self._allocated[f"step1_targets_{attachments}"] = w * h * 16 * attachments
        return t

    def _target_for(self, camera) -> RenderTarget:
        self._target = sized_target(self._target, camera, self.ctx)
        self._allocated["render_target"] = camera.width * camera.height * 16
        return self._target

    @property
    def gpu_bytes(self) -> int:
        """Bytes of GPU memory this renderer allocated (textures, targets, buffers)."""
        return int(sum(self._allocated.values()))

    def bytes_per_tet(self, include_image: bool = False) -> float:
        """GPU bytes held per tetrahedron (mesh-dependent parts only unless ``include_image``:
        the TF/psi tables and the output image are left out)."""
        skip = {"psi_texture", "tf_texture"} | (set() if include_image else {"render_target"})
        return sum(v for k, v in self._allocated.items() if k not in skip) / self.n_tets

    # ------------------------------------------------------------------ step 1
    def step1(self, camera, *, gradients: bool = False) -> dict:
        """Run step 1 for ``camera`` and read its targets back: a dict of (M, 4) float32 arrays
        ``thick`` (xyz: the front point for class 2, else the lone vertex; w: the packed TTT code,
        plus :data:`LONE_BACK` when that vertex is the back end), ``segment`` (scalar_front, scalar_back,
        thickness, centroid depth) and, with ``gradients``, ``gradient_front`` and
        ``gradient_back`` (xyz, 0). They are also copied into the step-2 vertex buffers (after
        the mesh's N thin vertices)."""
        self._draw_step1(camera, gradients)
        return self._read_step1(gradients)

    def _draw_step1(self, camera, gradients: bool) -> None:
        import moderngl

        if gradients and self._grad_tex is None:
            self._upload_gradients()
        prog, vao = self._step1_program(gradients, bool(camera.is_perspective))
        target = self._step1_target(4 if gradients else 2)
        prog["view"].write(camera.gl_matrix(camera.view))
        prog["proj"].write(camera.gl_matrix(camera.projection))
        prog["n_tets"].value = self.n_tets
        set_viewport_uniform(prog, camera)
        prog["tets_width"].value = self.tet_grid[0]
        prog["vertices_width"].value = self.vertex_grid[0]
        self._tets_tex.use(0)
        prog["tets_texture"].value = 0
        self._vert_tex.use(1)
        prog["vertices_texture"].value = 1
        if gradients:
            self._grad_tex.use(2)
            prog["gradients_texture"].value = 2
        self.ctx.disable(moderngl.BLEND | moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        target.use()
        vao.render(moderngl.TRIANGLES, vertices=3)
        self.ctx.finish()

    def _read_step1(self, gradients: bool) -> dict:
        target = self._step1_target(4 if gradients else 2)
        names = ["thick", "segment"] + (["gradient_front", "gradient_back"] if gradients else [])
        buffers = ["position", "segment", "gradient_front", "gradient_back"]
        out = {}
        offset = 16 * self.n_vertices
        for i, (name, buf) in enumerate(zip(names, buffers)):
            data = target.fbo.read(components=4, attachment=i, dtype="f4")
            self._buffers[buf].write(data, offset=offset)
            out[name] = np.frombuffer(data, dtype=np.float32).reshape(-1, 4)[:self.n_tets]
        return out

    # ------------------------------------------------------------------ near plane
    def _piece_fans(self, split, camera, gradients: bool) -> np.ndarray:
        """Step 1 for the near-plane pieces on the CPU (:func:`piece_vertices`): their vertices
        go after the step-1 slots of the vertex buffers; returns their fans, (S, FAN_SLOTS)."""
        base = self.n_vertices + self.n_slots  # (render() made room for them)
        verts, fans = piece_vertices(split, camera, self.volume, self._scalars,
                                     self._gradients if gradients else None, base)
        for k, name in enumerate(("position", "segment", "gradient_front", "gradient_back")[:len(verts)]):
            self._buffers[name].write(verts[k].tobytes(), offset=16 * base)
        return fans

    # ------------------------------------------------------------------ rendering
    def render(self, camera, tf, *, variant: str = "ptint", iso=(), iso_units: str = "data",
               iso_only: bool = False, sort="centroid", slices: int = DEFAULT_SLICES, light=None,
               background=None, discard: bool = True):
        """Render one frame.

        ``variant``: 'pt' (PT averaging, "Basic"), 'ptint' (partial pre-integration, "+INT") or
        'iptint' (+ per-fragment Phong-lit iso-surfaces, "+ISO"). ``iso``: up to 4
        ``(value, (r, g, b[, a]))`` or bare values (opaque white), values in the data's units
        (``iso_units='data'``, the default, as HAPT) or normalised to [0, 1]
        (``'normalized'``); colour alpha < 1
        gives translucent surfaces. ``iso_only``: no DVR, surfaces alone. ``sort``: 'centroid'
        (full sort of the step-1 centroid depths), 'slices' (bucket sort into ``slices``
        intervals), 'exact' (MPVONC, :func:`core.volume.visibility.mpvonc_order`) or a precomputed
        back-to-front order. ``light``: :class:`Light` or HAPT's
        (ambient, diffuse, specular, shininess). Returns ``(image, timings)``: float32
        (H, W, 4) premultiplied RGBA, row 0 bottom; timings in ms (step1_ms, readback_ms,
        sort_ms, arrays_ms, draw_ms, image_readback_ms, frame_ms) plus cells_drawn, gpu_bytes.
        """
        import moderngl

        if variant not in VARIANTS:
            raise PtintError(f"variant must be one of {VARIANTS}, got {variant!r}")
        if iso_units not in ("normalized", "data"):
            raise PtintError(f"iso_units must be 'normalized' or 'data', got {iso_units!r}")
        rng = self.volume.scalar_range if iso_units == "data" else (0.0, 1.0)
        iso_values, iso_colours = parse_iso(iso, rng, PtintError)
        if variant == "iptint" and len(iso_values) == 0:
            raise PtintError("variant 'iptint' needs at least one iso-value")
        if variant != "iptint" and len(iso_values):
            raise PtintError(f"iso-values need variant 'iptint', not {variant!r}")
        if iso_only and variant != "iptint":
            raise PtintError("iso_only needs variant 'iptint'")
        if isinstance(sort, str) and sort not in SORTS:
            raise PtintError(f"sort must be one of {SORTS} or an order array, got {sort!r}")
        lt = Light.coerce(light)
        gradients = variant == "iptint"
        ctx = self.ctx
        persp = bool(camera.is_perspective)

        t0 = time.perf_counter()
        split = self.near_split(camera)
        if split is not None:  # grown before step 1 writes its thick vertices into the buffers
            self._room_for_pieces(len(split.parent))
        self._draw_step1(camera, gradients)
        t1 = time.perf_counter()
        data = self._read_step1(gradients)
        t2 = time.perf_counter()
        codes = data["thick"][:, 3]
        depth = data["segment"][:, 3]
        order = cell_order(sort, depth, slices, self.volume, camera)
        t3 = time.perf_counter()
        visible = None  # early discard, in draw order
        if discard:
            smin, smax = self._smin[order], self._smax[order]
            if iso_only:
                visible = np.zeros(len(order), dtype=bool)
                for v in iso_values:
                    visible |= (smin <= v) & (v <= smax)
            else:
                visible = ~transparent_tets(smin, smax, transfer_table(tf), iso_values)
        cells, indices = fan_index_buffer(order, codes, visible, split, self.volume.tets, self.n_vertices,
                                          self._extended, lambda: self._piece_fans(split, camera, gradients))
        if len(indices):
            self._index.write(indices.tobytes())
        t4 = time.perf_counter()

        prog, vao = self._step2_program(variant, persp, iso_only, len(iso_values))
        table = transfer_table(tf)
        self._tf_tex = tf_texture(ctx, table, self._tf_tex)
        self._allocated["tf_texture"] = table.nbytes
        prog["view"].write(camera.gl_matrix(camera.view))
        prog["proj"].write(camera.gl_matrix(camera.projection))
        bind_tables(prog, self._tf_tex, len(table), self._psi_tex, self.psi_resolution)
        if gradients:
            set_iso_uniforms(prog, camera, iso_values, iso_colours, lt)

        def draw():
            if len(indices):
                vao.render(moderngl.TRIANGLE_FAN, vertices=len(indices))

        frame = draw_back_to_front(ctx, self._target_for(camera), draw, background)
        timings = stage_timings(
            ("step1_ms", "readback_ms", "sort_ms", "arrays_ms", "draw_ms", "image_readback_ms"),
            (t0, t1, t2, t3, t4, frame.drawn, frame.read))
        timings.update({"cells_drawn": int(len(cells)), "gpu_bytes": self.gpu_bytes,
                        "near_cut_cells": 0 if split is None else int(split.cut.sum()),
                        "near_hidden_cells": 0 if split is None else int(split.hidden.sum())})
        image = frame.image
        return image, timings

    def release(self):
        for vao in self._vaos.values():
            vao.release()
        for prog in self._programs.values():
            prog.release()
        self._vaos.clear()
        self._programs.clear()
        for obj in [self._tf_tex, self._psi_tex, self._tets_tex, self._vert_tex, self._grad_tex,
                    self._index, *self._buffers.values()]:
            if obj is not None:
                obj.release()
        for t in [self._target, *self._step1_targets.values()]:
            if t is not None:
                t.release()
        self._buffers.clear()
        self._step1_targets.clear()
        self._tf_tex = self._psi_tex = self._tets_tex = self._vert_tex = self._grad_tex = None
        self._index = self._target = None


def render_ptint(volume, camera, tf, *, variant: str = "ptint", iso=(), iso_units: str = "data",
                 iso_only: bool = False, sort="centroid", slices: int = DEFAULT_SLICES, light=None,
                 background=None, discard: bool = True):
    """Render a TetVolume with PT ('pt'), PTINT ('ptint') or IPTINT ('iptint'); see
    :meth:`PtintRenderer.render`. Returns ``(image, timings)``: float32 (H, W, 4) premultiplied
    RGBA, row 0 bottom. A :class:`~core.volume.model.TimeSeries` gives lists, frame by frame (one
    renderer for a series on one mesh: only the scalars and gradients are re-uploaded)."""
    from ..volume.model import TimeSeries

    kw = dict(variant=variant, iso=iso, iso_units=iso_units, iso_only=iso_only, sort=sort,
              slices=slices, light=light, background=background, discard=discard)
    if isinstance(volume, TimeSeries):
        images, timings = [], []
        if volume.mesh is not None:
            first = volume.frame(0)
            r = PtintRenderer(first)
            try:
                for i in range(len(volume)):
                    if i:
                        r.set_scalars(volume.frame(i).normalized_scalars)
                    img, t = r.render(camera, tf, **kw)
                    images.append(img)
                    timings.append(t)
            finally:
                r.release()
        else:
            for i in range(len(volume)):
                img, t = render_ptint(volume.frame(i), camera, tf, **kw)
                images.append(img)
                timings.append(t)
        return images, timings
    r = PtintRenderer(volume)
    try:
        return r.render(camera, tf, **kw)
    finally:
        r.release()

