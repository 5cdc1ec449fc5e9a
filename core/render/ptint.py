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
2. **CPU**: the targets are read back; the tetrahedra are sorted by the step-1 centroid depth
   (``sort='centroid'``: a full sort, the thesis's merge sort for still frames; ``'slices'``: the
   thesis's cheap bucket sort for rotation -- the depth range cut into ``slices`` intervals,
   tetrahedra unsorted inside each) and, as in HAPT, cells that cannot contribute are dropped
   (:func:`core.render.common.transparent_tets`). The thick vertices are written after the mesh
   vertices in the vertex buffers and the index buffer of triangle fans is built (vectorised):
   per tetrahedron up to 6 indices (thick vertex first, 3-6 vertices for classes 4-1/2) padded
   with primitive-restart indices to 7 -- the primitive-restart equivalent of the thesis's
   ``glMultiDrawElements`` with its indices and count arrays.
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
near plane on; the cells the plane cuts are split on the CPU (:mod:`core.render.near_clip`) and
their pieces go through the CPU twin of step 1 (:func:`core.render.classification.thick_vertex`,
float64), their vertices after the thick vertices in the vertex buffers, their fans in their
cell's place in the index buffer.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..gpu import RenderTarget, get_context, load_program
from ..gpu.requirements import GLRequirementError, check_context, requires
from ..volume.model import TetVolume
from .classification import COLLINEAR_PX, classify, fan_triangles, glsl_table, packed_table, thick_vertex
from .common import (bind_tables, draw_back_to_front, psi_texture, set_viewport_uniform, stage_timings,
                     tf_texture, sized_target, transfer_table, transparent_tets)
from .errors import RenderError
from .iso import parse_iso
from .near_clip import SplitCache, expanded_order

VARIANTS = ("pt", "ptint", "iptint")
SORTS = ("centroid", "slices", "exact")
#: Texels per row of the Tetrahedra / Vertices textures and of the step-1 targets.
TEXTURE_WIDTH = 2048
#: Indices per tetrahedron in the fan index buffer (at most 6 fan vertices + a restart).
FAN_SLOTS = 7
RESTART = 0xFFFFFFFF
DEFAULT_SLICES = 256
#: Added to the TTT code of a thick vertex stored at its lone vertex as the segment's back end.
LONE_BACK = 4096
#: Vertices per near-plane piece in the vertex buffers: its 4 thin vertices and its thick vertex.
PIECE_VERTICES = 5


class PtintError(RenderError):
    """Bad PTINT/IPTINT arguments (variant, iso-values, sort, light...)."""


@dataclasses.dataclass(frozen=True)
class Light:
    """Phong lighting of the iso-surfaces (thesis 3.3): ``colour = rgb (ambient + diffuse
    max(n.L, 0)) + specular max(R.V, 0)^shininess`` with the normal turned towards the viewer
    (two-sided), ``R`` the reflection of ``L`` about ``n``. ``direction``: world-space direction
    *towards* the light (a directional light); None = a head light (``L = V``)."""

    ambient: float = 0.25
    diffuse: float = 0.75
    specular: float = 0.3
    shininess: float = 32.0
    direction: tuple | None = None

    @classmethod
    def coerce(cls, light) -> "Light":
        """A :class:`Light` from a Light, None (default), a dict of its fields or HAPT's
        ``(ambient, diffuse, specular, shininess)`` tuple."""
        if light is None:
            return cls()
        if isinstance(light, cls):
            out = light
        elif isinstance(light, dict):
            out = cls(**light)
        else:
            vals = tuple(float(x) for x in light)
            if len(vals) != 4:
                raise PtintError(f"light must be (ambient, diffuse, specular, shininess), got {light!r}")
            out = cls(*vals)
        if out.direction is not None:
            d = np.asarray(out.direction, dtype=np.float64).reshape(-1)
            if d.size != 3 or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
                raise PtintError(f"light direction must be a non-zero 3-vector, got {out.direction!r}")
        if min(out.ambient, out.diffuse, out.specular) < 0 or not out.shininess > 0:
            raise PtintError(f"light coefficients must be >= 0 and shininess > 0, got {out}")
        return out


def _fan_template() -> np.ndarray:
    """(5, FAN_SLOTS) int64 per class: the triangle fan as positions in the TTT permutation
    (0-3), 4 = the thick vertex, -1 = primitive restart; derived from
    :func:`core.render.classification.fan_triangles` (consecutive triangles share the edge from
    the thick vertex, so they form one fan)."""
    out = np.full((5, FAN_SLOTS), -1, dtype=np.int64)
    for cls in range(1, 5):
        tris = fan_triangles(cls, (0, 1, 2, 3))
        fan = [4, tris[0][1], tris[0][2]]
        for a, b, c in tris[1:]:
            assert a == 4 and b == fan[-1], (cls, tris)
            fan.append(c)
        out[cls, :len(fan)] = fan
    return out


FAN_TEMPLATE = _fan_template()


def _code_table() -> np.ndarray:
    """(4096, FAN_SLOTS) int64: for every packed TTT code (``class | perm << 4 ..``) its fan as
    columns of the extended cell table of :func:`extended_cells` (0-3 the tetrahedron's
    vertices, 4 its thick vertex, 5 a primitive restart)."""
    codes = np.arange(4096)
    cls = codes & 15
    perm = np.stack([(codes >> (4 + 2 * k)) & 3 for k in range(4)], axis=1)
    tmpl = FAN_TEMPLATE[np.where(cls <= 4, cls, 0)]
    local = np.take_along_axis(perm, np.clip(tmpl, 0, 3), axis=1)
    return np.where(tmpl == 4, 4, np.where(tmpl < 0, 5, local))


CODE_TABLE = _code_table()


def extended_cells(tets: np.ndarray, n_vertices: int) -> np.ndarray:
    """(M, 6) uint32 per tetrahedron: its 4 mesh vertex ids, its thick vertex id
    ``n_vertices + t`` and the restart index -- the rows the fan indices are gathered from."""
    m = len(tets)
    ext = np.empty((m, 6), dtype=np.uint32)
    ext[:, :4] = tets
    ext[:, 4] = n_vertices + np.arange(m, dtype=np.uint32)
    ext[:, 5] = RESTART
    return ext


def fan_indices(codes: np.ndarray, cells: np.ndarray, tets: np.ndarray, n_vertices: int,
                extended: np.ndarray | None = None) -> np.ndarray:
    """uint32 index buffer (len(cells) * FAN_SLOTS) of the triangle fans of ``cells`` (in draw
    order) from their packed TTT codes (``class | perm0 << 4 | ...``): thin vertices are mesh
    vertex ids ``tets[cell, perm[k]]``, the thick vertex of cell ``t`` is vertex
    ``n_vertices + t``, unused slots are primitive restarts. One gather per index
    (``extended``: :func:`extended_cells`, cached by the renderer)."""
    ext = extended_cells(tets, n_vertices) if extended is None else extended
    cells = np.asarray(cells, dtype=np.int64)
    flat = CODE_TABLE[np.asarray(codes, dtype=np.int64)] + (cells * 6)[:, None]
    return ext.reshape(-1)[flat.reshape(-1)]


def slices_order(depth: np.ndarray, slices: int = DEFAULT_SLICES) -> np.ndarray:
    """The thesis's sorting by slices (3.3 "Preparing the Arrays"): the depth range is cut into
    ``slices`` equal intervals, ordered far to near; inside an interval the tetrahedra keep their
    index order (bucket sort: a stable radix sort of 16-bit keys, O(M))."""
    if not 1 <= int(slices) <= 32767:
        raise PtintError(f"slices must be in 1..32767, got {slices}")
    d = np.asarray(depth, dtype=np.float64)
    lo, hi = float(d.min()), float(d.max())
    span = hi - lo if hi > lo else 1.0
    key = np.minimum(((hi - d) / span * slices).astype(np.int64), slices - 1).astype(np.int16)
    return np.argsort(key, kind="stable")


def _grid(n: int, width: int = TEXTURE_WIDTH) -> tuple[int, int]:
    w = max(1, min(width, n))
    return w, max(1, -(-n // w))


def _padded(a: np.ndarray, rows: int, width: int) -> np.ndarray:
    out = np.zeros((rows * width,) + a.shape[1:], dtype=a.dtype)
    out[:len(a)] = a
    return out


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
        self.tet_grid = _grid(self.n_tets)
        self.vertex_grid = _grid(self.n_vertices)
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
        tets = _padded(np.ascontiguousarray(volume.tets, dtype=np.int32), th, tw)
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
        self._vert_tex.write(_padded(verts, vh, vw).tobytes())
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
        self._grad_tex.write(_padded(g4, vh, vw).tobytes())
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
        """Step 1 for the near-plane pieces, on the CPU (float64, the same classification and
        thick vertex as ``ptint_step1.frag``): their 4 thin vertices and thick vertex are written
        after the step-1 slots of the vertex buffers; returns their fans, (S, FAN_SLOTS) uint32."""
        n = len(split.parent)  # (render() made room for them)
        tets = self.volume.tets
        world = split.piece_positions(self.volume.positions, tets)  # float32: bit-identical corners
        s = split.interpolate(self._scalars, tets)
        flat = world.reshape(-1, 3).astype(np.float64)
        ndc, w = camera.project(flat)
        ndc, w = ndc[:, :2].reshape(n, 4, 2), w.reshape(n, 4)
        view = camera.to_view(flat).reshape(n, 4, 3)
        half = (camera.width / 2.0, camera.height / 2.0)
        extra = world.astype(np.float64)
        g = None
        if gradients:
            g = split.interpolate(self._gradients, tets)
            extra = np.concatenate([extra, g], axis=2)
        idx, cls, perm = classify(ndc, half_viewport=half)
        t = thick_vertex(view, w, ndc, s, half_viewport=half, extra=extra)
        lone = perm[:, 0]
        lone_back = t["lone_is_back"] & (cls != 2) & (cls > 0)
        code = packed_table()[idx].astype(np.int64) + LONE_BACK * lone_back
        verts = np.zeros((4, n, PIECE_VERTICES, 4), dtype=np.float32)  # position, segment, g_f, g_b
        verts[0, :, :4, :3] = world
        verts[0, :, 4, :3] = np.where((cls == 2)[:, None], t["extra_front"][:, :3], world[np.arange(n), lone])
        verts[0, :, 4, 3] = code
        verts[1, :, :4, 0] = verts[1, :, :4, 1] = s
        verts[1, :, 4, :3] = np.stack([t["scalar_front"], t["scalar_back"], t["thickness"]], axis=1)
        names = ["position", "segment"]
        if gradients:
            verts[2, :, :4, :3] = verts[3, :, :4, :3] = g
            verts[2, :, 4, :3] = t["extra_front"][:, 3:]
            verts[3, :, 4, :3] = t["extra_back"][:, 3:]
            names += ["gradient_front", "gradient_back"]
        base = self.n_vertices + self.n_slots
        for k, name in enumerate(names):
            self._buffers[name].write(verts[k].tobytes(), offset=16 * base)
        ext = np.empty((n, 6), dtype=np.uint32)
        ext[:, :5] = base + PIECE_VERTICES * np.arange(n, dtype=np.uint32)[:, None] + np.arange(5, dtype=np.uint32)
        ext[:, 5] = RESTART
        return fan_indices(code & (LONE_BACK - 1), np.arange(n), None, None, ext).reshape(n, FAN_SLOTS)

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
        if isinstance(sort, str):
            if sort == "centroid":
                order = np.argsort(-depth, kind="stable")
            elif sort == "slices":
                order = slices_order(depth, slices)
            else:  # MPVONC (Williams 1992), the exact order, for comparisons
                from ..volume.visibility import mpvonc_order

                order = mpvonc_order(self.volume, camera)
                order = np.asarray(order[0] if isinstance(order, tuple) else order, dtype=np.int64)
        else:
            order = np.asarray(sort, dtype=np.int64)
            if order.ndim != 1 or (len(order) and (order.min() < 0 or order.max() >= self.n_tets)):
                raise PtintError(f"sort order must be tetrahedron indices in 0..{self.n_tets - 1}")
        t3 = time.perf_counter()
        code_sorted = codes[order].astype(np.int64)
        keep = (code_sorted & 15) > 0
        if split is not None:  # cut cells: drawn as pieces (whatever step 1 made of them)
            keep |= split.cut[order]
        if discard:
            table = transfer_table(tf)
            smin, smax = self._smin[order], self._smax[order]
            if iso_only:
                cross = np.zeros(len(order), dtype=bool)
                for v in iso_values:
                    cross |= (smin <= v) & (v <= smax)
                keep &= cross
            else:
                keep &= ~transparent_tets(smin, smax, table, iso_values)
        cells = order[keep]
        if split is None:
            indices = fan_indices(code_sorted[keep] & (LONE_BACK - 1), cells, self.volume.tets,
                                  self.n_vertices, self._extended)
        else:
            ids = expanded_order(cells, split)
            whole = ids < self.n_tets
            rows = np.empty((len(ids), FAN_SLOTS), dtype=np.uint32)
            rows[whole] = fan_indices(codes[ids[whole]].astype(np.int64) & (LONE_BACK - 1), ids[whole],
                                      self.volume.tets, self.n_vertices, self._extended).reshape(-1, FAN_SLOTS)
            if not whole.all():
                rows[~whole] = self._piece_fans(split, camera, gradients)[ids[~whole] - self.n_tets]
            indices = rows.reshape(-1)
            cells = ids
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
            rot = np.asarray(camera.view, dtype=np.float64)[:3, :3]
            normal_matrix = np.linalg.inv(rot).T
            prog["normal_matrix"].write(np.ascontiguousarray(normal_matrix.T, dtype=np.float32).tobytes())
            prog["iso_value"].write(np.asarray(iso_values, dtype=np.float32).tobytes())
            prog["iso_rgba"].write(np.asarray(iso_colours, dtype=np.float32).tobytes())
            prog["lighting"].value = (lt.ambient, lt.diffuse, lt.specular, lt.shininess)
            if lt.direction is None:
                prog["head_light"].value = 1
                prog["light_direction"].value = (0.0, 0.0, 1.0)
            else:
                d = rot @ np.asarray(lt.direction, dtype=np.float64)
                d /= np.linalg.norm(d)
                prog["head_light"].value = 0
                prog["light_direction"].value = tuple(float(x) for x in d)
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

