"""VF-Ray-GPU: Visible-Face Driven Ray Casting as GL compute shaders (thesis 3.1, Figs. 3.2-3.5,
appendix B; tables 5.2-5.4).

Data (resident SSBOs, thesis Fig. 3.3): ``vertList`` (positions, and the normalised scalars in
their own buffer so a time step uploads only them), ``tetList`` (the vertex indices of each
tetrahedron, whose order defines its faces: face ``fi`` = ``(v_i, v_{i+1}, v_{i+2})``),
``conTet`` (the neighbour across each face, the tetrahedron itself on the boundary) and
``extFaces`` (``t * 4 + fi``), built by :mod:`core.render.vfray_mesh`.

Per frame (one compute dispatch each, ``gpu_shaders/vfray_*.comp``):

0. ``vfray_transform``: the vertices in view space (every predicate then reads the same floats).
1. ``vfray_faces`` (first kernel): the visible external faces and their z and scalar plane
   equations (face creation), appended to ``visFaces``.
2. ``vfray_project`` (second kernel): each visible face projected and its pixel bounding box cut
   into tiles (``projVisFaces`` work items).
3. ``vfray_cast`` (third kernel, dispatched indirectly, one workgroup per tile): the visible set
   by the point-inside-triangle test, then one ray per visible-face pixel through ``conTet``,
   internal faces created on the way and reused through the per-invocation ``computedFaces``
   hash keyed by the face centroid's z; every cell segment (sf, sb, l) integrated by partial
   pre-integration with the psi table of HAPT (:func:`core.render.common.psi_texture`), split
   where the transfer function's slope changes so each piece is exact.
   With a perspective eye inside the mesh, ``vfray_eye`` casts one ray per pixel from the
   tetrahedron containing the eye.
4. ``vfray_resolve``: the runs of each pixel (one per entry of its ray into the mesh: non-convex
   meshes enter several times) composited front to back by entry depth, over the box of the
   pixels with rays only (the visible-set kernel's tiles bound it); the host reads back the
   box's rows, the rest of the image is transparent.

Degenerate hits (rays through vertices and edges) are decided by exact orientation predicates
with Simulation of Simplicity instead of the thesis's ray perturbation: the decision for an edge
is a function of the edge and the ray only, so every cell around it agrees, no ray is lost or
counted twice (``vfray_common.glsl``). Early ray termination: a ray stops once its opacity
reaches ``max_opacity`` (default 0.995; 1.0 turns it off). The output is the house image:
premultiplied RGBA float32 (H, W, 4), row 0 at the bottom, rays through pixel centres.

GPU memory: the resident mesh (:attr:`VFRayRenderer.mesh_bytes`: tetList 16 + conTet 16 bytes
per tetrahedron, positions 12 + scalars 4 + view-space vertices 16 bytes per vertex, 4 per
external face; 39-40 bytes per tetrahedron on the CFD meshes, thesis table 5.2: 38) plus the
per-frame lists (visible faces, tiles, the ray list, the image), sized for a band of at most
``max_image_pixels`` pixels: a larger image is cast in bands of rows, so the working set does not
grow with the image. Everything allocated is counted in :attr:`gpu_bytes` and kept within
``budget_bytes``: a mesh whose data does not fit is refused with a :class:`VFRayError` naming the
budget; the lists grow (within the budget) when a band needs more, and a band that cannot fit
is refused the same way.

Why one module of about 550 lines (issue 15's ~500): it is the renderer class alone -- the GL
buffers it owns, the budget, and the host side of the three compute stages, whose work is in the
shaders (one file per stage); splitting the class would scatter the GL state it owns.
"""
from __future__ import annotations

import time

import numpy as np

from ..gpu import GLRequirementError, get_context, load_compute, requires
from ..gpu.requirements import check_context
from .common import composite_background, psi_texture, tf_texture, transfer_table
from .errors import RenderError
from .vfray_mesh import MAX_TETS, CameraError, TetLocator, gpu_mesh, ray_frame, transfer_kinks

#: GL needed by VF-Ray (core.gpu.requirements): not on macOS's 4.1 core profile
GL_REQUIRES = requires(430, "compute_shaders", "storage_buffers")
#: shader storage buffer bindings used (``vfray_common.glsl``) and the most one kernel reads
N_BINDINGS, N_ACTIVE_BLOCKS = 14, 8
#: SSBO binding of each buffer (``vfray_common.glsl``)
BINDINGS = ("positions", "scalars", "view_vertices", "tet_list", "con_tet", "ext_faces", "vis_faces",
            "work_items", "counters", "rays", "ray_rgba", "heads", "image", "tables")
TILE = (16, 16)
DEFAULT_MAX_OPACITY = 0.995
N_COUNTERS = 24
# counters[] (vfray_common.glsl)
C_VISIBLE, C_WORK, C_RAYS, C_CELLS_LO, C_CELLS_HI, C_LOST, C_TERMINATED, C_EYE, C_CAST, C_TILES = (
    0, 1, 4, 5, 6, 7, 8, 9, 10, 13)
C_BOX, C_RESOLVE = 16, 20
#: tiles one workgroup of the visible-set kernel takes in turn (a workgroup costs a software
#: rasteriser a call; most tiles hold a few pixels)
TILES_PER_GROUP = 8
#: the most workgroups a dispatch may have in x (GL's guaranteed minimum); more run as x by y
MAX_GROUPS_X = 65535
#: bytes per entry of the per-frame lists: a tile; a ray (its start and link, its run's colour)
WORK_BYTES, RAY_BYTES = 16, 32 + 16
#: default tolerance of the transfer function's piecewise-linear breakpoints (a fraction of each
#: channel's range; docs/benchmarks.md, VF-Ray: the image error with it, 90-102 dB against the reference)
TF_TOLERANCE = 1e-3


class VFRayError(RenderError):
    """Bad arguments, or what the mesh / frame needs exceeds the GPU budget or the context."""


def capability_problem(ctx=None) -> str | None:
    """Why the GL context cannot run VF-Ray (``None`` if it can): :data:`GL_REQUIRES` (OpenGL 4.3
    compute shaders and storage buffers), then :data:`N_BINDINGS` shader storage buffer bindings
    and :data:`N_ACTIVE_BLOCKS` per compute shader (GL 4.3 guarantees only 8 bindings)."""
    try:
        ctx = ctx or get_context()
    except Exception as exc:  # the context itself is missing: say so
        return f"VF-Ray {GL_REQUIRES.text}: {exc}"
    try:
        check_context(GL_REQUIRES, ctx)
    except GLRequirementError as exc:
        return f"VF-Ray {exc}"
    blocks = int(ctx.info.get("GL_MAX_COMPUTE_SHADER_STORAGE_BLOCKS", 0) or 0)
    bindings = int(ctx.info.get("GL_MAX_SHADER_STORAGE_BUFFER_BINDINGS", 0) or 0)
    if blocks < N_ACTIVE_BLOCKS or bindings < N_BINDINGS:
        return (f"VF-Ray needs {N_ACTIVE_BLOCKS} shader storage buffers in a compute shader and "
                f"{N_BINDINGS} bindings; {ctx.info.get('GL_RENDERER', '?')} offers {blocks} and {bindings}")
    return None


def is_software(ctx) -> bool:
    """A CPU rasteriser (Mesa llvmpipe / softpipe): one invocation per SIMD lane and both sides of
    every branch executed, so VF-Ray runs one 8-lane vector per workgroup and without the
    computedFaces hash there (docs/benchmarks.md, VF-Ray: the hash costs 15% more CPU there);
    GPUs get 64-lane workgroups and the thesis's hash (32 slots)."""
    name = str(ctx.info.get("GL_RENDERER", "")).lower() if hasattr(ctx, "info") else ""
    return any(k in name for k in ("llvmpipe", "softpipe", "swrast", "lavapipe"))


def _set(prog, **values):
    """Set the uniforms a program uses (inactive ones are skipped)."""
    for key, value in values.items():
        if key in prog:
            prog[key].value = value


class VFRayRenderer:
    """GPU resources of VF-Ray-GPU for one volume: the resident mesh, the kernels, the per-frame
    lists. ``render(camera, tf)`` -> ``(image, timings)``. Reuse one renderer across frames and
    views; a time step changes only the scalars (:meth:`set_scalars`)."""

    def __init__(self, volume, *, budget_bytes: int = 256 << 20, max_image_pixels: int = 1 << 20,
                 hash_size: int | None = None, local_size: int | None = None, rays_per_thread: int = 4,
                 reorder: bool = True, tf_tolerance: float = TF_TOLERANCE, psi_resolution: int = 1024,
                 psi_nearest: bool = True, ctx=None):
        self._buffers: dict = {}
        self._programs: dict = {}
        self._tf_tex = self._psi_tex = None
        self._tables_key = None
        #: the transfer function is split where it departs from linear by more than this
        #: fraction of a channel's range (:func:`vfray_mesh.transfer_breakpoints`); None: never
        self.tf_tolerance = tf_tolerance
        #: extra GLSL defines for every kernel (bench probes), set before the first render
        self.extra_defines: dict = {}
        #: the psi table looked up unfiltered (the entry nearest to gamma), as HAPT: a filtered
        #: lookup costs a software rasteriser four texel reads (docs/benchmarks.md, VF-Ray:
        #: 1024^2 nearest, 10% less CPU, footprint PSNR 101.8 -> 100.1 / 90.5 -> 89.9 dB)
        self.psi_nearest = bool(psi_nearest)
        try:
            self._setup(volume, budget_bytes, max_image_pixels, hash_size, local_size,
                        rays_per_thread, reorder, psi_resolution, ctx)
        except BaseException:
            self.release()
            raise

    def _setup(self, volume, budget_bytes, max_image_pixels, hash_size, local_size, rays_per_thread,
               reorder, psi_resolution, ctx):
        if volume.n_tets == 0:
            raise VFRayError(f"{volume.source or volume.name}: the volume has no tetrahedra")
        self.ctx = ctx or get_context()
        problem = capability_problem(self.ctx)
        if problem:
            raise VFRayError(problem) from GLRequirementError(problem)
        software = is_software(self.ctx)
        if hash_size is None:
            hash_size = 0 if software else 32
        if local_size is None:
            local_size = 8 if software else 64
        if hash_size < 0 or (hash_size & (hash_size - 1)):
            raise VFRayError(f"hash_size must be 0 or a power of two, got {hash_size}")
        if local_size not in (8, 16, 32, 64):
            raise VFRayError(f"local_size must be 8, 16, 32 or 64, got {local_size}")
        if not 1 <= rays_per_thread <= 64:
            raise VFRayError(f"rays_per_thread must be in [1, 64], got {rays_per_thread}")
        self.rays_per_thread = int(rays_per_thread)
        self.volume = volume
        self.hash_size, self.local_size = int(hash_size), int(local_size)
        self.budget_bytes = int(budget_bytes)
        self.max_block = int(self.ctx.info.get("GL_MAX_SHADER_STORAGE_BLOCK_SIZE", 1 << 27) or 1 << 27)
        self.psi_resolution = int(psi_resolution)
        self._allocated: dict = {}
        self._locator = None
        if volume.n_tets > MAX_TETS:
            raise VFRayError(f"{volume.source or volume.name}: VF-Ray handles up to {MAX_TETS:,} "
                             f"tetrahedra, the mesh has {volume.n_tets:,}")
        self.mesh = gpu_mesh(volume, reorder=reorder)
        self.n_ext_faces = int(len(self.mesh.ext_faces))
        n, m = volume.n_vertices, volume.n_tets
        # the resident mesh (thesis table 5.2's bytes per tetrahedron) and the smallest frame
        # lists (one visible face per external face; the image reserve) must fit the budget
        self.mesh_bytes = 12 * n + 4 * n + 16 * n + 32 * m + 4 * self.n_ext_faces
        self.max_image_pixels = int(max_image_pixels)
        #: the scalar array whose values are on the GPU (:func:`reuse_renderer`)
        self.scalars_of = volume.scalars
        self._image_reserve = int(max_image_pixels) * (16 + 4)
        fixed = (self.mesh_bytes + 32 * self.n_ext_faces + self.psi_resolution ** 2 * 4 + 256 * 16
                 + 2 * 256 * 4 + N_COUNTERS * 4)
        if fixed + self._image_reserve > self.budget_bytes:
            raise VFRayError(
                f"{volume.source or volume.name}: VF-Ray needs {fixed + self._image_reserve:,} bytes "
                f"of GPU memory for this mesh ({m:,} tetrahedra, {self.mesh_bytes / m:.1f} bytes per "
                f"tetrahedron resident) and a {max_image_pixels:,}-pixel image, over the GPU budget "
                f"of {self.budget_bytes:,} bytes (budget_bytes / --budget-mb)")
        self._new_buffer("positions", self.mesh.positions.tobytes())
        self._new_buffer("scalars", reserve=4 * n)
        self._new_buffer("view_vertices", reserve=16 * n)
        self._new_buffer("tet_list", self.mesh.tets.tobytes())
        self._new_buffer("con_tet", self.mesh.con_tet.tobytes())
        self._new_buffer("ext_faces", self.mesh.ext_faces.tobytes())
        self._new_buffer("vis_faces", reserve=32 * max(1, self.n_ext_faces))
        self._new_buffer("counters", reserve=N_COUNTERS * 4)
        self._psi_tex = psi_texture(self.ctx, self.psi_resolution, nearest=self.psi_nearest)
        self._allocated["psi_texture"] = self.psi_resolution ** 2 * 4
        self._image_size = None
        self._capacity = {"work_items": 0, "rays": 0}
        self.set_scalars(volume.normalized_scalars)

    # ------------------------------------------------------------------ memory
    def _new_buffer(self, name, data=None, reserve=0):
        size = len(data) if data is not None else int(reserve)
        if size > self.max_block:
            raise VFRayError(f"{self.volume.source or self.volume.name}: the {name} buffer needs "
                             f"{size:,} bytes, over this context's shader storage block limit of "
                             f"{self.max_block:,} bytes")
        old = self._buffers.pop(name, None)
        if old is not None:
            old.release()
        buf = self.ctx.buffer(data) if data is not None else self.ctx.buffer(reserve=max(4, size))
        self._buffers[name] = buf
        self._allocated[name] = max(4, size)
        return buf

    @property
    def gpu_bytes(self) -> int:
        """Bytes of GPU memory this renderer holds (buffers and textures)."""
        return int(sum(self._allocated.values()))

    @property
    def bytes_per_tet(self) -> float:
        """Resident mesh bytes per tetrahedron (thesis table 5.2: 38 for VF-Ray-GPU)."""
        return self.mesh_bytes / self.volume.n_tets

    def _frame_lists(self, width, height, image_height=None, **capacity):
        """(Re)allocate the per-frame lists for a band of ``width`` x ``height`` pixels (of an
        image ``image_height`` rows high) and list capacities (``work_items``, ``rays``:
        entries), within the budget."""
        cap = {**self._capacity, **{k: int(v) for k, v in capacity.items()}}
        pixels = width * height
        per_frame = ("work_items", "rays", "ray_rgba", "heads", "image")
        need = (self.gpu_bytes - sum(self._allocated.get(k, 0) for k in per_frame)
                + WORK_BYTES * cap["work_items"] + RAY_BYTES * cap["rays"] + 20 * pixels)
        if need > self.budget_bytes:
            raise VFRayError(
                f"{self.volume.source or self.volume.name}: a {width}x{image_height or height} VF-Ray "
                f"frame (in bands of {height} rows) needs {need:,} bytes of GPU memory "
                f"({cap['work_items']:,} tiles, {cap['rays']:,} rays), "
                f"over the GPU budget of {self.budget_bytes:,} bytes (budget_bytes / --budget-mb)")
        if self._image_size != (width, height):
            # -1: no ray yet; the resolve empties the lists it reads, so this is written once
            self._new_buffer("heads", np.full(pixels, -1, dtype=np.int32).tobytes())
            self._new_buffer("image", reserve=16 * pixels)
            self._image_size = (width, height)
        if cap["work_items"] != self._capacity["work_items"]:
            self._new_buffer("work_items", reserve=WORK_BYTES * cap["work_items"])
        if cap["rays"] != self._capacity["rays"]:
            self._new_buffer("rays", reserve=32 * cap["rays"])
            self._new_buffer("ray_rgba", reserve=16 * cap["rays"])
        self._capacity = cap

    # ------------------------------------------------------------------ data
    def set_scalars(self, normalized_scalars) -> None:
        """Replace the per-vertex normalised scalars (one step of a time series): the only upload."""
        s = np.ascontiguousarray(normalized_scalars, dtype=np.float32)
        if s.shape != (self.volume.n_vertices,):
            raise VFRayError(f"expected {self.volume.n_vertices} scalars, got {s.shape}")
        self._buffers["scalars"].write(np.ascontiguousarray(s[self.mesh.vertex_order]).tobytes())
        self._scalars = s

    def _program(self, name, perspective, clips=()):
        key = (name, perspective, clips)
        if key not in self._programs:
            defines = {"HASH_SIZE": self.hash_size, "LOCAL_SIZE": self.local_size,
                       "TILE_W": TILE[0], "TILE_H": TILE[1], "RAYS_PER_THREAD": self.rays_per_thread,
                       "TILES_PER_GROUP": TILES_PER_GROUP}
            if perspective:
                defines["PERSPECTIVE"] = 1
            defines.update({c: 1 for c in clips})
            defines.update(self.extra_defines)
            self._programs[key] = load_compute(self.ctx, f"vfray_{name}.comp", defines=defines,
                                               version=GL_REQUIRES.version)
        return self._programs[key]

    def _bind(self):
        for binding, name in enumerate(BINDINGS):
            self._buffers[name].bind_to_storage_buffer(binding)

    def _eye(self, camera):
        """(view matrix, eye tet, eye scalar): for a perspective eye inside the mesh the eye is
        nudged off the faces of its cell by 1e-5 of the way to the cell's centroid (no ray may
        start on a face, edge or vertex), moving the view by the same amount."""
        view = np.asarray(camera.view, dtype=np.float64)
        if not camera.is_perspective:
            return view, -1, 0.0
        if self._locator is None:
            self._locator = TetLocator(self.volume)
        eye = camera.eye
        tet, bary = self._locator.locate(eye)
        if tet < 0:
            return view, -1, 0.0
        if bary.min() < 1e-6:
            centroid = self._locator.corners[tet].mean(axis=0)
            moved = eye + 1e-5 * (centroid - eye)
            view = view.copy()
            view[:3, 3] -= view[:3, :3] @ (moved - eye)
            eye = moved
            bary = self._locator.barycentric(tet, eye)
        scalar = float(np.dot(bary, self._scalars[self.volume.tets[tet]].astype(np.float64)))
        return view, int(self.mesh.tet_rank[tet]), scalar

    # ------------------------------------------------------------------ rendering
    def render(self, camera, tf, *, max_opacity: float = DEFAULT_MAX_OPACITY, background=None,
               profile: bool = False):
        """Render one frame. ``max_opacity``: early ray termination threshold (1.0: off).
        Returns ``(image, timings)``: image float32 (H, W, 4) premultiplied, row 0 bottom;
        timings: frame_ms (from the call to the image in host memory), cells_visited (cell
        segments walked), rays (visible-set pixels and eye rays), visible_faces, tiles, runs,
        rays_terminated (stopped by early termination), lost_rays (0 unless the walk failed),
        eye_inside, gpu_bytes, bytes_per_tet; with ``profile`` the per-stage times, each stage
        finished (glFinish) before the next starts, so frame_ms is a little longer: setup_ms (the
        host's work before the first kernel), then each kernel's ``<name>_ms`` (transform, faces,
        project, dispatch, visible, eye, cast, resolve; from the end of the previous stage, so
        its uniforms and buffer writes count), counters_ms, readback_ms, summed over the bands
        and attempts."""
        import moderngl

        if not 0.0 < max_opacity <= 1.0:
            raise VFRayError(f"max_opacity must be in (0, 1], got {max_opacity}")
        if max(camera.width, camera.height) > 32767:
            raise VFRayError(f"images up to 32767 pixels a side, got {camera.width}x{camera.height}")
        t_start = time.perf_counter()
        try:
            frame = ray_frame(camera)
        except CameraError as exc:
            raise VFRayError(str(exc)) from exc
        table = transfer_table(tf)
        ctx = self.ctx
        self._tables(table)
        view, eye_tet, eye_scalar = self._eye(camera)
        w, h = camera.width, camera.height
        # the image in bands of rows whose per-frame lists fit (one band up to max_image_pixels)
        band_rows = max(1, min(h, self.max_image_pixels // w, self.max_block // (16 * w)))
        if self._image_size != (w, band_rows) or not self._capacity["work_items"]:
            tiles = self.n_ext_faces + 4 * (w // TILE[0] + 1) * (band_rows // TILE[1] + 1)
            self._frame_lists(w, band_rows, h, work_items=max(self._capacity["work_items"], tiles),
                              rays=max(self._capacity["rays"], w * band_rows // 4 + 1024))
        persp = frame.perspective
        bb = self.volume.bbox
        corners = np.array([[x, y, z] for x in bb[:, 0] for y in bb[:, 1] for z in bb[:, 2]])
        zs = corners @ view[2, :3] + view[2, 3]
        z_lo, z_hi = float(zs.min()), float(zs.max())
        # the near plane enters the walk only where it cuts the mesh (its depth range t = -z);
        # the far plane cuts nothing (Camera.near_plane: the house convention, as the reference)
        clips = ("NEAR_CLIP",) if frame.t_near > -z_hi else ()
        rays_per_group = self.local_size * self.rays_per_thread
        common = dict(image_size=(w, h), pixel_to_u=tuple(frame.pixel_to_u),
                      pixel_to_v=tuple(frame.pixel_to_v), t_near=frame.t_near, t_far=3.0e38,
                      hash_z_min=z_lo, hash_z_scale=max(self.hash_size, 1) / max(z_hi - z_lo, 1e-30),
                      # 1.0 turns the termination off: a ray that saturates to alpha = 1 in float
                      # walks on (it adds nothing, but is not counted as stopped early)
                      max_opacity=float(max_opacity) if max_opacity < 1.0 else 2.0,
                      max_steps=int(min(self.volume.n_tets + 16, 2 ** 31)),
                      tf_size=float(len(table)), psi_size=float(self.psi_resolution), tf_texture=0,
                      psi_texture=1, inv_size=(1.0 / w, 1.0 / len(table)),
                      n_vertices=self.volume.n_vertices, n_ext_faces=self.n_ext_faces,
                      uv_to_col=tuple(frame.uv_to_col), uv_to_row=tuple(frame.uv_to_row),
                      eye_tet=eye_tet, eye_scalar=eye_scalar, rays_per_group=rays_per_group,
                      eye_clip=-1e-6 * max(z_hi - z_lo, 1e-30))
        stages: dict = {}  # profile: the milliseconds of each stage (finished before the next)
        stamp = [t_start]

        def stage_done(key):
            if profile:
                ctx.finish()
                now = time.perf_counter()
                stages[key] = stages.get(key, 0.0) + (now - stamp[0]) * 1e3
                stamp[0] = now

        def run(name, groups=None, indirect=None, perspective=persp, **extra):
            prog = self._program(name, perspective, clips if name == "cast" else ())
            _set(prog, **common, **extra)
            if indirect is None:
                groups = max(1, int(groups))
                rows = -(-groups // MAX_GROUPS_X)
                prog.run(group_x=-(-groups // rows), group_y=rows)
            else:
                prog.run_indirect(self._buffers["counters"], offset=4 * indirect)
            ctx.memory_barrier(moderngl.SHADER_STORAGE_BARRIER_BIT | moderngl.COMMAND_BARRIER_BIT)
            stage_done(f"{name}_ms")

        stage_done("setup_ms")  # the host's work before the first kernel
        self._tf_tex.use(0)
        self._psi_tex.use(1)
        self._bind()
        self._program("transform", persp)["view"].write(camera.gl_matrix(view))
        self._buffers["counters"].write(np.zeros(N_COUNTERS, dtype=np.uint32).tobytes())
        run("transform", (self.volume.n_vertices + 63) // 64)
        face_groups = (self.n_ext_faces + 63) // 64
        run("faces", face_groups)  # first kernel: visible faces, for every band
        image = np.zeros((h, w, 4), dtype=np.float32)  # outside the resolved boxes: transparent
        totals = dict.fromkeys(("cells", "rays", "eye", "tiles", "terminated", "lost"), 0)
        attempts = 0
        for row0 in range(0, h, band_rows):
            rows = min(band_rows, h - row0)
            common.update(band_row0=row0, band_rows=rows)
            for attempt in range(4):
                attempts += 1
                self._bind()
                common.update(work_capacity=self._capacity["work_items"],
                              ray_capacity=self._capacity["rays"])
                # every count but the visible faces' starts again
                # every count but the visible faces' starts again; the box of the pixels with
                # rays empty (the whole band when every pixel has an eye ray)
                counts = np.zeros(N_COUNTERS, dtype=np.uint32)
                counts[C_BOX:C_BOX + 4] = ((0, row0, w - 1, row0 + rows - 1) if eye_tet >= 0
                                           else (0xFFFFFFFF, 0xFFFFFFFF, 0, 0))
                self._buffers["counters"].write(counts[1:].tobytes(), offset=4)
                run("project", face_groups)        # second kernel
                run("dispatch", 1, dispatch_mode=0)
                run("visible", indirect=C_TILES)   # third kernel: the visible sets' rays ...
                if eye_tet >= 0:                   # (and the rays from the eye)
                    run("eye", (w * rows + 63) // 64, perspective=True)
                run("dispatch", 1, dispatch_mode=1)
                run("cast", indirect=C_CAST)       # ... cast
                run("dispatch", 1, dispatch_mode=2)
                run("resolve", indirect=C_RESOLVE)
                got = np.frombuffer(self._buffers["counters"].read(), dtype=np.uint32)
                stage_done("counters_ms")
                need = {"work_items": int(got[C_WORK]), "rays": int(got[C_RAYS])}
                short = {k: v for k, v in need.items() if v > self._capacity[k]}
                if not short:
                    break
                # a list was too small for this band: grow it (within the budget), render again
                self._frame_lists(w, band_rows, h, **{k: int(v * 1.25) + 1024 for k, v in short.items()})
            else:  # pragma: no cover - each retry sizes the lists from the counts of the last one
                raise VFRayError("VF-Ray frame lists did not settle after 4 attempts")
            # the rows of the resolved box; its columns only
            col0, box0, col1, box1 = (int(v) for v in got[C_BOX:C_BOX + 4])
            if col1 >= col0 and box1 >= box0:
                self._buffers["image"].read_into(image[box0:box1 + 1], size=16 * w * (box1 - box0 + 1),
                                                 offset=16 * w * (box0 - row0))
                image[box0:box1 + 1, :col0] = 0.0
                image[box0:box1 + 1, col1 + 1:] = 0.0
            stage_done("readback_ms")
            for key, at in (("rays", C_RAYS), ("eye", C_EYE), ("tiles", C_WORK),
                            ("terminated", C_TERMINATED), ("lost", C_LOST)):
                totals[key] += int(got[at])
            totals["cells"] += int(got[C_CELLS_LO]) + (int(got[C_CELLS_HI]) << 32)
        if background is not None:
            image = composite_background(image, background)
        timings = {"frame_ms": (time.perf_counter() - t_start) * 1e3}
        timings.update(stages)
        timings.update({
            "cells_visited": totals["cells"],
            "rays": totals["rays"] - totals["eye"],  # from the eye: a run + the walk on
            "eye_rays": totals["eye"],
            "eye_inside": eye_tet >= 0,
            "visible_faces": int(got[C_VISIBLE]),
            "tiles": totals["tiles"],
            "rays_terminated": totals["terminated"],
            "lost_rays": totals["lost"],
            "bands": -(-h // band_rows),
            "attempts": attempts,
            "gpu_bytes": self.gpu_bytes,
            "bytes_per_tet": round(self.bytes_per_tet, 2),
        })
        return image, timings

    def _tables(self, table):
        """The transfer function as a texture (unit 0) and, with its kinks, as a buffer."""
        self._tf_tex = tf_texture(self.ctx, table, self._tf_tex)
        self._allocated["tf_texture"] = table.nbytes
        key = (table.tobytes(), self.tf_tolerance)
        if key != self._tables_key:  # the breakpoints are a Python loop: once per table
            if self.tf_tolerance is None:
                kinks = np.concatenate([np.full(len(table), len(table)), np.full(len(table), -1)])
            else:
                kinks = transfer_kinks(table, self.tf_tolerance)
            kinks = np.concatenate([kinks, np.zeros(-len(kinks) % 4)]).astype(np.int32)
            self._tables_key = key
            self._tables_data = np.concatenate([table.view(np.int32).ravel(), kinks]).tobytes()
        data = self._tables_data
        if self._allocated.get("tables") != len(data):
            self._new_buffer("tables", reserve=len(data))
        self._buffers["tables"].write(data)

    def release(self):
        for prog in self._programs.values():
            prog.release()
        self._programs.clear()
        for buf in self._buffers.values():
            buf.release()
        self._buffers.clear()
        for tex in (self._tf_tex, self._psi_tex):
            if tex is not None:
                tex.release()
        self._tf_tex = self._psi_tex = None


def reuse_renderer(previous, volume, camera, **kw) -> VFRayRenderer:
    """A renderer for ``volume`` and ``camera``: ``previous`` when it holds the same mesh, scalar
    range and an image reserve large enough (its scalars replaced if ``volume`` has others: one
    time step of a series), otherwise a new one (``previous`` released)."""
    pixels = max(1 << 20, camera.width * camera.height)
    if previous is not None:
        v = previous.volume
        if (v.positions is volume.positions and v.tets is volume.tets
                and tuple(v.scalar_range) == tuple(volume.scalar_range)
                and previous.max_image_pixels >= camera.width * camera.height):
            if previous.scalars_of is not volume.scalars:
                previous.set_scalars(volume.normalized_scalars)
                previous.scalars_of = volume.scalars
            return previous
        previous.release()
    return VFRayRenderer(volume, max_image_pixels=pixels, **kw)


def render_vfray(volume, camera, tf, *, max_opacity: float = DEFAULT_MAX_OPACITY, background=None,
                 budget_bytes: int = 256 << 20, **kw):
    """Render a TetVolume (or each frame of a TimeSeries: returns lists) with VF-Ray-GPU.

    Returns ``(image, timings)``: float32 (H, W, 4) premultiplied RGBA, row 0 bottom."""
    from ..volume.model import TimeSeries

    if isinstance(volume, TimeSeries):
        return render_time_series(volume, camera, tf, max_opacity=max_opacity, background=background,
                                  budget_bytes=budget_bytes, **kw)
    kw.setdefault("max_image_pixels", max(1 << 20, camera.width * camera.height))
    r = VFRayRenderer(volume, budget_bytes=budget_bytes, **kw)
    try:
        return r.render(camera, tf, max_opacity=max_opacity, background=background)
    finally:
        r.release()


def render_time_series(series, camera, tf, *, max_opacity: float = DEFAULT_MAX_OPACITY, background=None,
                       budget_bytes: int = 256 << 20, **kw):
    """VF-Ray over a TimeSeries: on one mesh one renderer whose scalars are replaced per frame
    (the mesh, conTet and extFaces stay on the GPU); a series of meshes renders each one.
    Returns ``(images, timings)`` lists."""
    if series.mesh is None:
        pairs = [render_vfray(series.frame(i), camera, tf, max_opacity=max_opacity,
                              background=background, budget_bytes=budget_bytes, **kw)
                 for i in range(len(series))]
    else:
        kw.setdefault("max_image_pixels", max(1 << 20, camera.width * camera.height))
        r = VFRayRenderer(series.frame(0), budget_bytes=budget_bytes, **kw)
        pairs = []
        try:
            for i in range(len(series)):
                if i:  # the only upload between frames
                    r.set_scalars(series.frame(i).normalized_scalars)
                pairs.append(r.render(camera, tf, max_opacity=max_opacity, background=background))
        finally:
            r.release()
    return [p[0] for p in pairs], [p[1] for p in pairs]

