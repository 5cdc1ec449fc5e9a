"""RPTINT: Regular Projected Tetrahedra with partial pre-INTegration (thesis 3.2, Fig. 3.6-3.8;
Table 5.5-5.6).

A regular grid (:class:`core.volume.model.RegularVolume`) is rendered as the projected
tetrahedra of its cells, five per cell with alternating parity -- the same mesh as
``RegularVolume.to_tets()`` -- without building that mesh: the GPU holds the scalars (a 3-D
texture, 1, 2 or 4 bytes a scalar, :func:`encode_scalars`; one grid point a texel, or four on the
brick path, see Memory) and small tables.

Per frame (the thesis's four steps):

1. **Basis hexahedron** (:mod:`.rptint_basis`, orthographic): the five tetrahedra of the two
   basis cells are classified once (appendix D) and their thick vertices, thicknesses and fans
   stored; the fans become the index pattern of a run of cells (13 vertices per cell).
2. **Traversal order** (:mod:`.rptint_order`): from the view direction (8 orders) or, in
   perspective, the eye's cell (per axis: ascending below it, descending above) -- no sort.
3. **Boxes** (:mod:`.rptint_bricks`): bricks whose scalar range the transfer function makes fully
   transparent (and that hold no iso-value) are left out; the clipping box restricts the cells;
   the visible bricks are drawn as boxes, each one instanced draw (no per-cell arrays).
4. **GPU** (``rptint.vert`` / ``rptint.frag``): the vertex stage places every vertex from its
   cell's three integer indices and the basis tables (perspective: classifies each tetrahedron
   itself); the fragment stage integrates the segment by partial pre-integration
   (``core.render.common``'s psi and transfer-function textures, blended back to front), clips it
   to the clipping box, the clipping plane and the near plane, and lights iso-surfaces by the
   grid's gradients (IPTINT's per-fragment crossings of the five tetrahedra's linear fields).

Every mode, by default (``ortho_dvr`` / ``perspective_dvr`` = 'brick', :mod:`.rptint_cast`): the cells
are drawn a UNIT at a time -- a box of up to ``unit_cells``^3 cells (whole bricks, sized per frame
by :func:`.rptint_cast.choose_unit`), units in the grid's visibility order one level up -- as the
unit's exit faces, and the fragment casts its ray through the unit's cells front to back, in
each cell through its five tetrahedra (the central one's linear field plus a kink per face: up
to three pieces, the same exact integral of the same piecewise-linear field as the per-cell
paths; iso-surfaces met where a piece crosses them, lit by the grid's gradients interpolated in
the tetrahedron), blending once per unit. On llvmpipe this is 2.6x the cell path's frame rate
(docs/benchmarks.md, "RPTINT brick casting"): a cell of a 512^2 view covers ~20 pixels, which
shades about twice as many (8-pixel blocks), blends per cell and pays a vertex stage per cell.
The tetrahedra paths stay for comparisons: orthographic 'cell' (ONE triangle per cell enclosing
its projection, the five tetrahedra integrated per fragment, :mod:`.rptint_cell`), 'silhouette'
(one enclosing triangle per tetrahedron, :func:`.rptint_basis.basis_silhouette`), 'fan' (the
thesis's basis fans; with 'cell' or 'silhouette' set, what 'iso' and 'dvr+iso' draw); perspective
'tets' (each cell's tetrahedra classified in the vertex stage, in every mode). The TF and psi are looked up
unfiltered as in HAPT, and psi comes from its Taylor series when every segment's optical depth
is small enough (``psi_series``).

Clipping (the thesis's clipping tool, extended): ``clip_box`` = per-axis fractions of the grid's
extent (cells wholly outside are not drawn, cells across a face are cut exactly, per fragment);
``clip_plane`` = ``(normal, offset)`` in the volume's coordinates, removing ``normal . p >
offset`` (ParaView's Clip default: the side the normal points to goes).

Memory: scalars 1 byte per voxel (8-bit data), 2 (16-bit integers) or 4 (anything else); the
brick path holds them as a corner texture, four points a texel (:func:`.rptint_cast.corner_blocks`:
a cell's 8 corners in two fetches, the cast's dominant cost otherwise), so 4, 8 or 16 bytes per
voxel; the tetrahedra paths one point a texel (one texture at a time: switching paths re-uploads).
Besides: the psi table (4 MB), the transfer function (256 KB resampled), the index patterns of the
fan and perspective paths (~250 KB each, when used) and the image. A grid over ``budget_bytes``
(counted at the corner texture's size) is drawn by memory bricks (whole bricks plus a one-point
apron), each uploaded and drawn in visibility order.

Cameras: orthographic (the thesis) and perspective. The brick path handles a perspective eye
inside the grid (rays start at the near plane, the unit holding the eye is drawn last, its exit
faces surround the eye). The tetrahedra paths refuse it (:class:`RptintError` says how to get
out: move the camera, or shrink the clipping box); there, cells with a corner behind the eye
plane are not drawn (outside the view unless the near plane is closer than a cell to the eye),
cells across the near plane are cut there.

Why one module of about 700 lines (issue 15's ~500): it is the renderer class alone -- GL
objects, per-frame uniforms and the draw loops of the brick and tetrahedra paths; the thesis's
stages already live in :mod:`.rptint_basis`, :mod:`.rptint_cell`, :mod:`.rptint_cast`,
:mod:`.rptint_order`, :mod:`.rptint_bricks`, the textures in :mod:`.rptint_textures`, and the shaders, and splitting
the class would scatter the GL state it owns.
"""
from __future__ import annotations

import time

import numpy as np

from ..gpu import get_context, load_program
from ..gpu.requirements import GLRequirementError, check_context, requires
from ..volume.model import RegularVolume, TimeSeries
from .errors import RenderError
from .common import (PSI_SERIES_MAX, TF_FINE_SAMPLES, bind_tables, draw_back_to_front, fine_tf_texture, psi_texture,
                     psi_series_applies, sized_target, stage_timings, tf_texture, transfer_table, transparent_tets)
from .hapt import image_reserve, parse_iso  # noqa: F401  (image_reserve: the same rule as HAPT's)
from .ptint import Light
from .rptint_basis import (PERSPECTIVE_INDICES, SILHOUETTE_VERTS, basis_projection, basis_silhouette,
                           ortho_pattern, perspective_defines, perspective_pattern, silhouette_uniforms)
from .rptint_cell import basis_cell, cell_uniforms
from .rptint_cast import (CORNER_TEXELS, UNIT_CELLS, UNIT_VERTICES, cast_defines, choose_unit, frame_uniforms,
                          pool_visible, unit_layout)
from .rptint_textures import GridTextures
from .rptint_bricks import BRICK_CELLS, brick_ranges, draw_plan, memory_bricks, opaque_range
from .rptint_order import Observer

MODES = ("dvr", "iso", "dvr+iso")
INTEGRATIONS = ("psi", "average")
FORMATS = ("auto", "float32")
#: how orthographic DVR draws a cell (``RptintRenderer.ortho_dvr``)
ORTHO_DVR = ("brick", "cell", "silhouette", "fan")
#: how perspective frames draw (``RptintRenderer.perspective_dvr``), every mode: 'brick' -- cast per
#: unit of cells (:mod:`.rptint_cast`); 'tets' -- every cell's five tetrahedra classified in the vertex stage
PERSPECTIVE_DVR = ("brick", "tets")
#: Cells per instance of the index patterns.
INSTANCE_CELLS = 1024
#: Indices per cell of the orthographic pattern at most (5 tetrahedra x 4 triangles x 3).
ORTHO_MAX_INDICES = 60
#: GL needed (core.gpu.requirements): vertex and fragment stages, 3-D textures, instancing, float
#: targets -- macOS's 4.1 core profile.
GL_REQUIRES = requires(410, "float_targets")


class RptintError(RenderError):
    """Bad RPTINT input (not a regular grid, mode, iso-values, clipping, budget, camera)."""


def encode_scalars(scalars: np.ndarray, scalar_range, fmt: str = "auto"):
    """The texture content of grid scalars: ``(array, moderngl dtype, (a, b))`` such that the
    normalised scalar is ``texel * a + b`` in the shader (``texel`` in [0, 1] for normalised
    integer formats). ``'auto'``: integer-valued data spanning at most 256 (65536) levels is
    stored exactly as unsigned normalised 8 (16) bits of ``value - min``; anything else as
    float32 normalised scalars. ``'float32'``: always the latter."""
    if fmt not in FORMATS:
        raise RptintError(f"scalar format must be one of {FORMATS}, got {fmt!r}")
    s = np.asarray(scalars)
    lo, hi = (float(x) for x in scalar_range)
    span = hi - lo if hi > lo else 1.0
    if fmt == "auto" and lo == np.rint(lo) and hi - lo <= 65535 and np.array_equal(s, np.rint(s)):
        levels, dtype, store = (255, "f1", np.uint8) if hi - lo <= 255 else (65535, "nu2", np.uint16)
        data = np.clip(s - np.float32(lo), 0, hi - lo).astype(store)
        return data, dtype, (levels / span, 0.0)
    norm = np.clip((s.astype(np.float64) - lo) / span, 0.0, 1.0).astype(np.float32)
    return norm, "f4", (1.0, 0.0)


def _plane_rows(planes) -> np.ndarray:
    return np.asarray(planes, dtype=np.float64).reshape(-1, 4)


class RptintRenderer:
    """GPU resources of RPTINT for one regular grid (its scalar texture or memory bricks, the psi
    and TF tables, the index patterns, the target). ``render(camera, tf, ...)`` ->
    ``(image, timings)``; ``set_scalars`` swaps in a time step on the same grid."""

    def __init__(self, volume: RegularVolume, *, budget_bytes: int = 256 << 20,
                 max_image_pixels: int = 1 << 20, brick_cells: int = BRICK_CELLS,
                 scalar_format: str = "auto", psi_resolution: int = 1024, fine_tables: bool = True,
                 ctx=None):
        if not isinstance(volume, RegularVolume):
            what = type(volume).__name__
            raise RptintError(f"{getattr(volume, 'source', None) or getattr(volume, 'name', 'volume')}: "
                              f"RPTINT renders regular grids (.nrrd/.nhdr, .vti, STRUCTURED_POINTS, "
                              f"raw); this is a {what}: use HAPT or PTINT")
        if int(brick_cells) < 1:
            raise RptintError(f"brick_cells must be >= 1, got {brick_cells}")
        self.volume = volume
        self.dims = tuple(int(n) for n in volume.dims)
        self.brick_cells = int(brick_cells)
        self.ctx = ctx or get_context()
        try:
            check_context(GL_REQUIRES, self.ctx)
        except GLRequirementError as exc:
            raise RptintError(f"RPTINT {exc}") from None
        self.scalar_format = scalar_format
        self.budget_bytes = int(budget_bytes)
        self.psi_resolution = int(psi_resolution)
        self.max_3d = int(self.ctx.info.get("GL_MAX_3D_TEXTURE_SIZE", 2048))
        self._allocated: dict = {}
        self._programs: dict = {}
        self._vaos: dict = {}
        #: HAPT's unfiltered tables (docs/benchmarks.md, "Making HAPT faster"): the TF resampled at
        #: TF_FINE_SAMPLES points and psi (1024^2) looked up NEAREST; False: both filtered
        self.fine_tables = bool(fine_tables)
        self._psi_tex = psi_texture(self.ctx, self.psi_resolution, nearest=self.fine_tables)
        #: psi from its Taylor series instead of the table (psi_series.glsl: more exact than
        #: the table's nearest entry, and cheaper) in the frames where every segment's optical
        #: depth D_f + D_b is at most this (twice the TF's largest attenuation times the cells'
        #: longest diagonal); 0: always the table
        self.psi_series = PSI_SERIES_MAX
        self._allocated["psi_texture"] = self.psi_resolution ** 2 * 4
        self._tf_tex = None
        self._target = None
        self._target_reserve = int(max_image_pixels) * 16
        self._textures = GridTextures(self.ctx, self._allocated)
        self._ortho_index = self._persp_index = None
        self._ortho_key = None
        #: extra #defines for every program (bench probes: FRAGMENT_FLOOR)
        self.extra_defines: dict = {}
        #: how orthographic DVR draws a cell (:data:`ORTHO_DVR`): 'cell' -- one triangle, the five
        #: tetrahedra integrated per fragment (:mod:`.rptint_cell`, ``CELL`` in the shaders);
        #: 'silhouette' -- one enclosing triangle per tetrahedron (:func:`basis_silhouette`);
        #: 'fan' -- the basis fans (13 vertices, up to 18 triangles), also what 'iso' and
        #: 'dvr+iso' draw; the others are kept for comparisons (bench/rptint_bench.py)
        self.ortho_dvr = "brick"
        #: how perspective frames draw (:data:`PERSPECTIVE_DVR`)
        self.perspective_dvr = "brick"
        #: the most cells per unit edge of the brick path (:mod:`.rptint_cast`; each frame takes
        #: whole bricks up to this, :func:`.rptint_cast.choose_unit`)
        self.unit_cells = UNIT_CELLS
        self.set_scalars(volume.scalars, volume.scalar_range)

    # ------------------------------------------------------------------ data
    def set_scalars(self, scalars, scalar_range=None):
        """The grid's scalars in data units (one time step; ``scalar_range``: the series' global
        range, default the volume's): encoded, brick ranges computed, uploaded if resident."""
        s = np.asarray(scalars).reshape(-1)
        if s.size != int(np.prod(self.dims)):
            raise RptintError(f"expected {int(np.prod(self.dims))} scalars, got {s.size}")
        rng = tuple(float(x) for x in (scalar_range or self.volume.scalar_range))
        self.scalar_range = rng
        data, dtype, mapping = encode_scalars(s, rng, self.scalar_format)
        nx, ny, nz = self.dims
        self._data = data.reshape(nz, ny, nx)
        self._dtype = dtype
        self.scalar_map = mapping
        #: bytes of one stored scalar (1, 2 or 4); the GPU holds 4 of them per voxel on the brick
        #: path (its corner texture), 1 on the tetrahedra paths: ``texture_bytes_per_voxel``
        self.bytes_per_voxel = int(self._data.itemsize)
        lo, hi = brick_ranges(self._data, self.brick_cells)
        a, b = mapping
        levels = 1.0 if dtype == "f4" else (255.0 if dtype == "f1" else 65535.0)
        self._brick_min = lo.astype(np.float64) / levels * a + b
        self._brick_max = hi.astype(np.float64) / levels * a + b
        room = self.budget_bytes - self.fixed_bytes(self._target_reserve // 16, self.psi_resolution,
                                                    TF_FINE_SAMPLES if self.fine_tables else 256)
        try:
            self.bricks = memory_bricks(self.dims, CORNER_TEXELS * self.bytes_per_voxel, room, self.max_3d,
                                        self.brick_cells)
        except ValueError as exc:
            raise RptintError(f"{self.volume.source or self.volume.name}: {exc} (raise the budget)") from None
        self.resident = len(self.bricks) == 1
        self._textures.set_data(self._data, self._dtype, self.bricks, self.resident)  # written when drawn

    @staticmethod
    def fixed_bytes(image_pixels: int, psi_resolution: int = 1024, tf_samples: int = TF_FINE_SAMPLES) -> int:
        """GPU bytes besides the scalars: psi table, transfer function, both index patterns,
        the render target reserved for ``image_pixels``."""
        return (psi_resolution ** 2 * 4 + tf_samples * 16 + image_pixels * 16
                + INSTANCE_CELLS * (PERSPECTIVE_INDICES + 2 * ORTHO_MAX_INDICES) * 4)

    # ------------------------------------------------------------------ GL objects
    def _program(self, perspective: bool, mode: str, integration: str, n_iso: int, n_clip: int,
                 n_cull: int, path: str = "fan", cell_verts: int = 0, series: bool = False):
        key = (perspective, mode, integration, n_iso, n_clip, n_cull, path, cell_verts, series,
               tuple(sorted(self.extra_defines.items())))
        if key in self._programs:
            return self._programs[key], self._vaos[key]
        defines = {"N_CLIP": int(n_clip), "N_CULL": int(n_cull), **self.extra_defines}
        if series:
            defines["PSI_SERIES"] = 1
        if perspective:
            defines["PERSPECTIVE"] = 1
            defines.update(perspective_defines())
        if path == "silhouette":
            defines["SILHOUETTE"] = 1
        elif path == "cell":
            defines.update(CELL=1, CELL_VERTS=int(cell_verts))
        if integration == "average":
            defines["INTEGRATION_AVERAGE"] = 1
        if mode != "dvr":
            defines.update(GRADIENTS=1, N_ISO=int(n_iso))
            if mode == "iso":
                defines["ISO_ONLY"] = 1
        prog = load_program(self.ctx, vertex="rptint.vert", fragment="rptint.frag", defines=defines)
        if path in ("silhouette", "cell"):  # no index buffer: the vertex stage knows each vertex's role
            vao = self.ctx.vertex_array(prog, [])
        else:
            index = self._index_buffer(perspective)
            vao = self.ctx.vertex_array(prog, [], index_buffer=index, index_element_size=4)
        self._programs[key], self._vaos[key] = prog, vao
        return prog, vao

    def _index_buffer(self, perspective: bool):
        if perspective:
            if self._persp_index is None:
                data = perspective_pattern(INSTANCE_CELLS)
                self._persp_index = self.ctx.buffer(data.tobytes())
                self._allocated["perspective_pattern"] = data.nbytes
            return self._persp_index
        if self._ortho_index is None:  # both halves (start parity 0, 1), 4 triangles per tet at most
            size = INSTANCE_CELLS * 2 * ORTHO_MAX_INDICES * 4
            self._ortho_index = self.ctx.buffer(reserve=size, dynamic=True)
            self._allocated["ortho_pattern"] = size
        return self._ortho_index

    def _write_ortho_pattern(self, basis) -> int:
        """Fill the orthographic index buffer (start parity 0, then 1); returns the indices per
        half. Rewritten only when the fans change."""
        key = tuple(t.tobytes() for t in basis.triangles)
        half = INSTANCE_CELLS // 2 * 3 * sum(basis.n_triangles)
        if key != self._ortho_key:
            data = np.concatenate([ortho_pattern(basis, INSTANCE_CELLS, 0), ortho_pattern(basis, INSTANCE_CELLS, 1)])
            self._ortho_index.write(data.tobytes())
            self._ortho_key = key
        return half

    @property
    def texture_bytes_per_voxel(self) -> int:
        """GPU bytes per voxel of the scalars as the last frame held them (before any frame: as
        the orthographic path will): 4 scalars a texel on the brick path, 1 otherwise."""
        kind = self._textures.held_kind or ("corners" if self.ortho_dvr == "brick" else "scalars")
        return (CORNER_TEXELS if kind == "corners" else 1) * self.bytes_per_voxel

    @property
    def gpu_bytes(self) -> int:
        """Bytes of GPU memory allocated (scalar texture, tables, index patterns, target)."""
        return int(sum(self._allocated.values()))

    # ------------------------------------------------------------------ geometry of a frame
    def grid_to_world(self) -> np.ndarray:
        m = np.eye(4)
        m[:3, :3] = np.diag(self.volume.spacing)
        m[:3, 3] = self.volume.origin
        return m

    def clip_cells(self, clip_box):
        """``(cell_lo, cell_hi, index-space planes)`` of a clipping box given as per-axis fractions
        ``((x0, y0, z0), (x1, y1, z1))`` of the grid's extent: the cells it touches, and the faces
        that cut through cells (the others are cell faces already)."""
        cells = np.array(self.dims) - 1
        if clip_box is None:
            return np.zeros(3, dtype=np.int64), cells, []
        try:
            lo, hi = (np.asarray(v, dtype=np.float64).reshape(3) for v in clip_box)
        except (TypeError, ValueError):
            raise RptintError(f"clip_box must be ((x0, y0, z0), (x1, y1, z1)) fractions, got {clip_box!r}") from None
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise RptintError(f"clip_box must be finite, got {clip_box!r}")
        lo_i = np.clip(lo, 0.0, 1.0) * cells
        hi_i = np.clip(hi, 0.0, 1.0) * cells
        planes = []
        for a in range(3):
            e = np.zeros(3)
            e[a] = 1.0
            if abs(lo_i[a] - np.rint(lo_i[a])) > 1e-9:
                planes.append(np.append(e, -lo_i[a]))
            if abs(hi_i[a] - np.rint(hi_i[a])) > 1e-9:
                planes.append(np.append(-e, hi_i[a]))
        clo = np.floor(lo_i + 1e-9).astype(np.int64)
        chi = np.ceil(hi_i - 1e-9).astype(np.int64)
        return clo, np.maximum(chi, clo), planes

    def clip_plane_index(self, clip_plane) -> np.ndarray | None:
        """The clipping plane ``(normal, offset)`` (volume coordinates; ``normal . p > offset``
        removed) as an index-space half-space ``(a, b, c, d)``, kept where ``a i + b j + c k + d
        >= 0``."""
        if clip_plane is None:
            return None
        try:
            normal, offset = clip_plane
            n = np.asarray(normal, dtype=np.float64).reshape(3)
            d = float(offset)
        except (TypeError, ValueError):
            raise RptintError(f"clip_plane must be ((nx, ny, nz), offset), got {clip_plane!r}") from None
        if not (np.all(np.isfinite(n)) and np.isfinite(d)) or np.linalg.norm(n) == 0:
            raise RptintError(f"clip_plane needs a finite non-zero normal and offset, got {clip_plane!r}")
        world = np.append(-n, d)  # kept: d - n . p >= 0
        return world @ self.grid_to_world()

    def visible_bricks(self, table, iso_values, mode, cull_planes) -> np.ndarray:
        """(nbz, nby, nbx) bool: bricks that can contribute (thesis 3.2's discard): DVR -- a scalar
        range with some attenuation, or holding an iso-value; 'iso' -- holding an iso-value; and
        not wholly on the removed side of the clipping plane."""
        lo, hi = self._brick_min, self._brick_max
        if mode == "iso":
            keep = np.zeros(lo.shape, dtype=bool)
            for v in iso_values:
                keep |= (lo <= v) & (v <= hi)
        elif np.all(table[:, 3] > 0):
            keep = np.ones(lo.shape, dtype=bool)
        else:
            keep = ~transparent_tets(lo, hi, table, iso_values)
        b = self.brick_cells
        for plane in cull_planes:  # the brick's farthest corner along the plane's normal
            nb = keep.shape
            axes = [np.arange(nb[2 - a]) * b for a in range(3)]  # brick origins, x y z
            size = [np.minimum(axes[a] + b, self.dims[a] - 1) for a in range(3)]
            far = [np.where(plane[a] > 0, size[a], axes[a]) * plane[a] for a in range(3)]
            best = far[2][:, None, None] + far[1][None, :, None] + far[0][None, None, :] + plane[3]
            keep &= best >= 0
        return keep

    # ------------------------------------------------------------------ rendering
    def render(self, camera, tf, *, mode: str = "dvr", iso=(), integration: str = "psi", light=None,
               clip_box=None, clip_plane=None, background=None, discard: bool = True):
        """Render one frame. ``mode``: 'dvr', 'iso' (the iso-surfaces alone) or 'dvr+iso';
        ``iso``: up to 4 ``(value in data units, (r, g, b, a))``; ``integration``: 'psi' or
        'average'; ``light``: :class:`core.render.ptint.Light` (head light by default);
        ``clip_box``, ``clip_plane``: see the module docstring; ``discard``: skip transparent
        bricks. Returns ``(image, timings)``: float32 (H, W, 4) premultiplied RGBA, row 0 bottom;
        timings in ms (plan_ms: order, bricks, basis; draw_ms incl. uploads; readback_ms;
        frame_ms) and cells_drawn, tets_drawn, boxes, draws, uploads, gpu_bytes,
        bytes_per_voxel."""
        if mode not in MODES:
            raise RptintError(f"mode must be one of {MODES}, got {mode!r}")
        if integration not in INTEGRATIONS:
            raise RptintError(f"integration must be one of {INTEGRATIONS}, got {integration!r}")
        try:
            iso_values, iso_colours = parse_iso(iso, self.scalar_range)
            lt = Light.coerce(light)
        except ValueError as exc:
            raise RptintError(str(exc)) from None
        if mode != "dvr" and len(iso_values) == 0:
            raise RptintError(f"mode {mode!r} needs at least one iso-value")
        if mode == "dvr":
            iso_values, iso_colours = iso_values[:0], iso_colours[:0]
        t0 = time.perf_counter()
        persp = bool(camera.is_perspective)
        g2w = self.grid_to_world()
        g2v = np.asarray(camera.view, dtype=np.float64) @ g2w
        observer = Observer.of_view(g2v, persp)
        clo, chi, box_planes = self.clip_cells(clip_box)
        plane_idx = self.clip_plane_index(clip_plane)
        cull = [] if plane_idx is None else [plane_idx]
        index_planes = list(box_planes) + cull
        if (self.perspective_dvr if persp else self.ortho_dvr) == "brick":
            path = "brick"  # every mode
        else:
            path = "perspective" if persp else "fan" if mode != "dvr" else self.ortho_dvr
        if path not in ("perspective",) + ORTHO_DVR or (persp and self.perspective_dvr not in PERSPECTIVE_DVR):
            raise RptintError(f"ortho_dvr must be one of {ORTHO_DVR} and perspective_dvr one of "
                              f"{PERSPECTIVE_DVR}, got {self.ortho_dvr!r}, {self.perspective_dvr!r}")
        if persp and path != "brick":
            self._check_eye(observer, clo, chi, plane_idx)
        view_planes = [p @ np.linalg.inv(g2v) for p in index_planes] + self._depth_planes(camera, g2v, clo, chi)
        table = transfer_table(tf)
        if discard:
            visible = self.visible_bricks(table, iso_values, mode, cull)
        else:
            visible = np.ones(self._brick_min.shape, dtype=bool)
        if path == "brick":  # the plan's boxes in units: a unit is drawn when one of its bricks is
            unit = choose_unit(visible, self.brick_cells, self.unit_cells, clo, chi)
            plan = draw_plan(self.bricks, pool_visible(visible, unit // self.brick_cells), clo, chi, observer, unit)
            return self._render_cast(camera, table, g2v, observer, plan, unit, view_planes, integration, discard,
                                     t0, background, mode, iso_values, iso_colours, lt)
        plan = draw_plan(self.bricks, visible, clo, chi, observer, self.brick_cells, odd=path == "fan")
        basis = None if persp else basis_projection(g2v, camera.projection, observer)
        tables = (basis_silhouette(g2v, camera.projection, basis) if path == "silhouette"
                  else basis_cell(g2v, camera.projection) if path == "cell" else None)
        verts_per_cell = SILHOUETTE_VERTS if path == "silhouette" else tables.n_vertices if path == "cell" else 0

        prog, vao = self._program(persp, mode, integration, len(iso_values), len(view_planes), len(cull),
                                  path, verts_per_cell if path == "cell" else 0,
                                  self._psi_by_series(table, g2v))
        if path == "fan":
            half = self._write_ortho_pattern(basis)
        self._set_uniforms(prog, camera, g2v, observer, basis, view_planes, cull, iso_values,
                           iso_colours, lt, path, tables)
        tf_samples = self._bind_tf(prog, table)
        if "opaque_range" in prog:  # the cell path's per-cell discard
            prog["opaque_range"].value = opaque_range(table, tf_samples) if discard else (-1.0, 2.0)
        t1 = time.perf_counter()
        counts = {"cells": 0, "draws": 0, "uploads": 0, "boxes": 0}

        def draw():
            import moderngl

            prog["scalars"].value = 2
            for brick, boxes in plan:
                if self._textures.use("scalars", brick, 2) and not self.resident:
                    counts["uploads"] += 1
                prog["tex_origin"].value = tuple(int(x) for x in self._textures.origin)
                for box in boxes:
                    prog["box_lo"].value = box.lo
                    prog["box_size"].value = box.size
                    prog["box_split"].value = box.split
                    n = box.cells
                    instances = -(-n // INSTANCE_CELLS)
                    cells = INSTANCE_CELLS if instances > 1 else n + (n % 2)
                    if persp:
                        vao.render(moderngl.TRIANGLES, vertices=cells * PERSPECTIVE_INDICES, instances=instances)
                    elif path != "fan":
                        vao.render(moderngl.TRIANGLES, vertices=cells * verts_per_cell, instances=instances)
                    else:
                        per_cell = half // (INSTANCE_CELLS // 2)  # indices per cell pair
                        vao.render(moderngl.TRIANGLES, vertices=cells // 2 * per_cell,
                                   first=box.start_parity() * half, instances=instances)
                    counts["cells"] += n
                    counts["draws"] += 1
                counts["boxes"] += len(boxes)

        image, timings = self._blended_frame(camera, draw, background, t0, t1, counts)
        timings.update({"path": path, "triangles_per_cell": (None if persp else [verts_per_cell // 3] * 2 if path != "fan"
                                                             else [int(x) for x in basis.n_triangles])})
        return image, timings

    def _blended_frame(self, camera, draw, background, t0, t1, counts):
        """The frame's back-to-front pass (``draw()`` issues the draws and fills ``counts``) into
        the target sized for ``camera``; ``(image, timings)`` with the stage times since ``t0``
        (plan until ``t1``) and what was drawn."""
        if camera.width * camera.height * 16 > self._target_reserve:
            raise RptintError(f"a {camera.width}x{camera.height} image exceeds the render-target reserve "
                              f"({self._target_reserve // 16} pixels); pass max_image_pixels")
        self._target = sized_target(self._target, camera, self.ctx)
        self._allocated["render_target"] = camera.width * camera.height * 16
        frame = draw_back_to_front(self.ctx, self._target, draw, background)
        timings = stage_timings(("plan_ms", "draw_ms", "readback_ms"), (t0, t1, frame.drawn, frame.read))
        timings.update({
            "cells_drawn": counts["cells"], "tets_drawn": 5 * counts["cells"], "boxes": counts["boxes"],
            "draws": counts["draws"], "uploads": counts["uploads"], "resident": self.resident,
            "gpu_bytes": self.gpu_bytes, "bytes_per_voxel": self.texture_bytes_per_voxel})
        return frame.image, timings

    def _bind_tf(self, prog, table) -> int:
        """Write the frame's transfer function into its texture and bind it and psi; returns the
        TF's samples."""
        self._tf_tex = (fine_tf_texture(self.ctx, table, self._tf_tex) if self.fine_tables
                        else tf_texture(self.ctx, table, self._tf_tex))
        tf_samples = self._tf_tex.size[0]
        self._allocated["tf_texture"] = tf_samples * 16
        bind_tables(prog, self._tf_tex, tf_samples, self._psi_tex, self.psi_resolution)
        return tf_samples

    def _render_cast(self, camera, table, g2v, observer, plan, unit, view_planes, integration, discard, t0,
                     background=None, mode="dvr", iso_values=(), iso_colours=(), lt=None):
        """The brick path (:mod:`.rptint_cast`): each drawn box as units of cells, one instance
        per unit, its exit faces rasterised and the ray cast through its cells per fragment."""
        import moderngl

        ctx = self.ctx
        persp = bool(camera.is_perspective)
        series = self._psi_by_series(table, g2v)
        key = ("brick", persp, integration, len(view_planes), series, unit, mode, len(iso_values),
               tuple(sorted(self.extra_defines.items())))
        if key not in self._programs:
            defines = {"N_CLIP": len(view_planes), "CAST_SKIP": 1, **cast_defines(unit),
                       **self.extra_defines}
            if mode != "dvr":
                defines.update(GRADIENTS=1, N_ISO=len(iso_values))
                if mode == "iso":
                    defines["ISO_ONLY"] = 1
            if persp:
                defines["PERSPECTIVE"] = 1
            if series:
                defines["PSI_SERIES"] = 1
            if integration == "average":
                defines["INTEGRATION_AVERAGE"] = 1
            prog = load_program(ctx, vertex="rptint_cast.vert", fragment="rptint_cast.frag", defines=defines)
            self._programs[key], self._vaos[key] = prog, ctx.vertex_array(prog, [])
        prog, vao = self._programs[key], self._vaos[key]
        tf_samples = self._bind_tf(prog, table)

        prog["grid_to_view"].write(_matrix_bytes(g2v))
        prog["proj"].write(_matrix_bytes(camera.projection))
        prog["scalar_map"].value = tuple(float(x) for x in self.scalar_map)
        frame = frame_uniforms(g2v, camera.projection, camera.width, camera.height, persp)
        prog["near_index"].write(_matrix_bytes(frame["near_index"]))
        if persp:
            prog["near_view"].write(_matrix_bytes(frame["near_view"]))
            prog["eye_index"].value = tuple(float(x) for x in frame["eye_index"])
        else:
            prog["ray_direction"].value = tuple(float(x) for x in frame["ray_direction"])
            prog["exit_side"].value = tuple(int(x) for x in frame["exit_side"])
        prog["edge_on"].value = tuple(float(x) for x in frame["edge_on"])
        if view_planes:  # view space -> index space
            planes = np.array([np.asarray(p, dtype=np.float64) @ g2v for p in view_planes])
            prog["clip_plane"].write(planes.astype(np.float32).tobytes())
        if len(iso_values):
            self._set_iso_uniforms(prog, camera, iso_values, iso_colours, lt)
        # 'iso': every cell without an iso-value skipped
        prog["opaque_range"].value = ((2.0, -1.0) if mode == "iso" else opaque_range(table, tf_samples)
                                      if discard else (-1.0, 2.0))
        t1 = time.perf_counter()
        counts = {"cells": 0, "draws": 0, "uploads": 0, "boxes": 0, "units": 0}

        def draw():
            prog["scalars"].value = 2
            for brick, boxes in plan:
                if self._textures.use("corners", brick, 2) and not self.resident:
                    counts["uploads"] += 1
                prog["tex_origin"].value = tuple(int(x) for x in self._textures.origin)
                for box in boxes:
                    layout = unit_layout(box, observer, unit)
                    prog["box_lo"].value = box.lo
                    prog["box_hi"].value = box.hi
                    prog["unit_origin"].value = layout.origin
                    prog["unit_count"].value = layout.count
                    prog["unit_split"].value = layout.split
                    vao.render(moderngl.TRIANGLES, vertices=UNIT_VERTICES, instances=layout.units)
                    counts["cells"] += box.cells
                    counts["units"] += layout.units
                    counts["draws"] += 1
                counts["boxes"] += len(boxes)

        image, timings = self._blended_frame(camera, draw, background, t0, t1, counts)
        timings.update({"units": counts["units"], "unit_cells": unit, "path": "brick", "triangles_per_cell": None})
        return image, timings

    def _psi_by_series(self, table, g2v) -> bool:
        """Whether every segment of this frame has an optical depth D_f + D_b <= psi_series: twice
        the largest attenuation times the longest diagonal of a cell in view space (a segment
        lies inside one cell)."""
        if self.psi_series <= 0:
            return False
        m = np.asarray(g2v, dtype=np.float64)[:3, :3]
        diagonals = np.array([[1, 1, 1], [-1, 1, 1], [1, -1, 1], [1, 1, -1]], dtype=np.float64) @ m.T
        return psi_series_applies(table, np.linalg.norm(diagonals, axis=1).max(), self.psi_series)

    def _check_eye(self, observer: Observer, clo, chi, plane_idx) -> None:
        """Refuse a perspective eye inside the drawn part of the grid (see the module docstring)."""
        e = observer.eye
        inside = bool(np.all(e >= clo) and np.all(e <= chi))
        if inside and plane_idx is not None:
            # the eye is outside the drawn part when it is a cell diagonal beyond the clipping plane
            inside = plane_idx[:3] @ e + plane_idx[3] > -np.abs(plane_idx[:3]).sum()
        if inside:
            where = ", ".join(f"{x:.1f}" for x in e)
            raise RptintError(
                f"the perspective camera is inside the grid (at index {where} of "
                f"{'x'.join(str(n) for n in self.dims)} points): RPTINT projects the cells in front "
                "of the camera only -- move the camera out of the volume, or shrink the clipping box "
                "(or move the clipping plane) so that the camera is outside the part drawn")

    def _depth_planes(self, camera, g2v, clo, chi) -> list:
        """View-space near and far planes (kept between them), when the drawn box crosses them."""
        p = np.asarray(camera.projection, dtype=np.float64)
        corners = np.array([[x, y, z, 1.0] for x in (clo[0], chi[0]) for y in (clo[1], chi[1])
                            for z in (clo[2], chi[2])]) @ g2v.T
        z = corners[:, 2]
        out = []
        for ndc, sign in ((-1.0, 1.0), (1.0, -1.0)):  # near: kept z <= z_near; far: kept z >= z_far
            den = p[2, 2] - ndc * p[3, 2]
            if den == 0:
                continue
            z_plane = (ndc * p[3, 3] - p[2, 3]) / den
            crosses = z.max() > z_plane if sign > 0 else z.min() < z_plane
            if crosses:
                out.append(np.array([0.0, 0.0, -sign, sign * z_plane]))
        return out

    def _set_uniforms(self, prog, camera, g2v, observer, basis, view_planes, cull, iso_values,
                      iso_colours, lt, path="fan", tables=None):
        prog["grid_to_view"].write(_matrix_bytes(g2v))
        prog["proj"].write(_matrix_bytes(camera.projection))
        prog["scalar_map"].value = tuple(float(x) for x in self.scalar_map)
        if "grid_points" in prog:
            prog["grid_points"].value = self.dims
        prog["cells_per_instance"].value = INSTANCE_CELLS
        if cull:
            prog["cull_plane"].write(np.asarray(cull, dtype=np.float32).tobytes())
        if view_planes:
            prog["clip_plane"].write(np.asarray(view_planes, dtype=np.float32).tobytes())
        if path == "silhouette":
            prog["tet_corner"].write(basis.tet_corners.reshape(10, 4).astype(np.int32).tobytes())
            _write_uniforms(prog, silhouette_uniforms(tables))
        elif path == "cell":
            _write_uniforms(prog, cell_uniforms(tables))
        elif not camera.is_perspective:
            prog["tet_corner"].write(basis.tet_corners.reshape(10, 4).astype(np.int32).tobytes())
            prog["weight_front"].write(basis.weight_front.reshape(10, 4).astype(np.float32).tobytes())
            prog["weight_back"].write(basis.weight_back.reshape(10, 4).astype(np.float32).tobytes())
            off = np.concatenate([basis.offset.reshape(10, 3), basis.thickness.reshape(10, 1)], axis=1)
            prog["thick_offset"].write(off.astype(np.float32).tobytes())
        else:
            prog["eye_index"].value = tuple(float(x) for x in observer.eye)
            w_row = -np.asarray(g2v[2], dtype=np.float64)  # perspective: clip w = -z_view
            prog["w_plane"].value = tuple(float(x) for x in w_row)
            scale = float(np.abs(g2v[:3, :3]).max())
            prog["w_min"].value = 1e-6 * scale
        if len(iso_values):
            self._set_iso_uniforms(prog, camera, iso_values, iso_colours, lt)

    def _set_iso_uniforms(self, prog, camera, iso_values, iso_colours, lt) -> None:
        """The iso-surfaces' uniforms (``iso_lighting.glsl``) and the map of the grid's index
        differences to view-space gradients."""
        rot = np.asarray(camera.view, dtype=np.float64)[:3, :3]
        normal = np.linalg.inv(rot).T @ np.diag(1.0 / np.asarray(self.volume.spacing))
        prog["gradient_to_view"].write(_matrix_bytes(normal))
        head = lt.direction is None  # a head light, or a directional light turned into view space
        towards = np.array([0.0, 0.0, 1.0]) if head else rot @ np.asarray(lt.direction, dtype=np.float64)
        prog["light_direction"].value = tuple(float(x) for x in towards / np.linalg.norm(towards))
        prog["head_light"].value = int(head)
        prog["lighting"].value = (lt.ambient, lt.diffuse, lt.specular, lt.shininess)
        prog["iso_value"].write(np.asarray(iso_values, dtype=np.float32).tobytes())
        prog["iso_rgba"].write(np.asarray(iso_colours, dtype=np.float32).tobytes())
        if "grid_points" in prog:
            prog["grid_points"].value = self.dims

    #: the renderer's own GL objects besides its programs and vertex arrays
    GL_OBJECTS = ("_tf_tex", "_psi_tex", "_ortho_index", "_persp_index", "_target")

    def release(self):
        """Free every GL object (the renderer cannot render afterwards)."""
        owned = [getattr(self, name) for name in self.GL_OBJECTS]
        for obj in [*self._vaos.values(), *self._programs.values(), *owned]:
            if obj is not None:
                obj.release()
        self._vaos.clear()
        self._programs.clear()
        for name in self.GL_OBJECTS:
            setattr(self, name, None)
        self._textures.release()


def _matrix_bytes(m) -> bytes:
    """A matrix as GLSL reads a mat uniform: float32, column by column."""
    return np.ascontiguousarray(np.asarray(m, dtype=np.float32).T).tobytes()


def _write_uniforms(prog, values: dict) -> None:
    """Write float32 arrays into the uniforms of ``prog`` that it uses (a bench probe's
    fragment stage may leave some out)."""
    for name, value in values.items():
        if name in prog:
            prog[name].write(np.ascontiguousarray(value, dtype=np.float32).tobytes())


def render_rptint(volume, camera, tf, *, budget_bytes: int = 256 << 20, brick_cells: int = BRICK_CELLS,
                  scalar_format: str = "auto", **kw):
    """Render a RegularVolume (or each frame of a TimeSeries on one grid, or of grids: lists) with
    RPTINT. ``kw``: :meth:`RptintRenderer.render`'s options. Returns ``(image, timings)``."""
    if isinstance(volume, TimeSeries):
        return render_time_series(volume, camera, tf, budget_bytes=budget_bytes,
                                  brick_cells=brick_cells, scalar_format=scalar_format, **kw)
    r = RptintRenderer(volume, budget_bytes=budget_bytes, max_image_pixels=image_reserve(camera),
                       brick_cells=brick_cells, scalar_format=scalar_format)
    try:
        return r.render(camera, tf, **kw)
    finally:
        r.release()


def render_time_series(series: TimeSeries, camera, tf, *, budget_bytes: int = 256 << 20,
                       brick_cells: int = BRICK_CELLS, scalar_format: str = "auto", **kw):
    """RPTINT over a TimeSeries: on one grid, one renderer whose texture gets each step's scalars
    (with the series' global range); a sequence of grids renders each. ``(images, timings)``."""
    images, timings = [], []
    if series.mesh is not None:
        grid = series.mesh
        r = RptintRenderer(grid, budget_bytes=budget_bytes, max_image_pixels=image_reserve(camera),
                           brick_cells=brick_cells, scalar_format=scalar_format)
        try:
            for i in range(len(series)):
                r.set_scalars(series.scalars[i], series.scalar_range)
                img, t = r.render(camera, tf, **kw)
                images.append(img)
                timings.append(t)
        finally:
            r.release()
        return images, timings
    for i in range(len(series)):
        img, t = render_rptint(series.frame(i), camera, tf, budget_bytes=budget_bytes,
                               brick_cells=brick_cells, scalar_format=scalar_format, **kw)
        images.append(img)
        timings.append(t)
    return images, timings
