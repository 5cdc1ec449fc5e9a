"""One VTK scene for every bench that compares with VTK (dev-only: VTK from pip, not shipped).

Builds, from our own objects, what VTK needs to render the same picture we do:

* :func:`unstructured_grid` -- a ``vtkUnstructuredGrid`` of the TetVolume's tetrahedra with its
  *normalised* scalars (our transfer functions are defined on s in [0, 1]); :func:`image_data`
  -- a ``vtkImageData`` of a RegularVolume for the GPU ray caster of image data (``'gpu'``:
  ``vtkOpenGLGPUVolumeRayCastMapper`` with its defaults, trilinear samples; ``'gpu-fine'``: the
  same with a fixed sample distance of a quarter of the smallest grid spacing).
* :func:`opacity_values` -- the 256 scalar-opacity values and the unit distance to hand to a
  given VTK mapper so that it integrates OUR attenuation ``tau(s)`` (thesis eq 2.1; house
  convention ``tau = -ln(1 - min(a, .9999)) / unit_distance * opacity_scale``). VTK's mappers
  read the scalar-opacity function differently:

  - ``'ppi'`` (``vtkUnstructuredGridVolumeRayCastMapper`` + ``vtkUnstructuredGridPartialPreIntegration``):
    the value is *attenuation x unit distance* (``tau = value / unit_distance``, its
    ``GetTransferFunction``). We pass ``tau * unit_distance``.
  - ``'pt'`` (``vtkProjectedTetrahedraMapper``, OpenGL2): the per-vertex value is quantised to
    an unsigned char (``MapScalarsToColors``: ``value * 255.9999`` cast, so values above 1 wrap
    around) and the fragment opacity is ``1 - exp(-value * depth / unit_distance)``
    (``ProjectTetrahedra``: texture coordinate ``depth / unit_distance``), i.e. also
    ``tau = value / unit_distance``, but the value must lie in [0, 1]. We pass
    ``tau / max(tau)`` with unit distance ``1 / max(tau)``: the same tau, at 8-bit precision.

  - ``'gpu'`` (``vtkOpenGLGPUVolumeRayCastMapper``): the value is the opacity of a slab of
    thickness unit distance (it corrects it for its sample distance), our own convention: we pass
    ``1 - exp(-tau * unit_distance)`` (the TF's alphas, with ``opacity_scale`` applied).

  ``raw=True`` hands VTK the TF's alphas unchanged with the TF's unit distance (the naive setup;
  for the PT mapper this renders tau = a / unit_distance instead of -ln(1 - a) / unit_distance,
  a much more transparent volume where a is large).
* :class:`VtkScene` -- mapper + property + renderer + offscreen window (EGL through
  ``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow``, set here before vtk is imported), camera
  from our :class:`core.volume.camera.Camera` (parallel scale = our half-height, view angle = our
  vertical fov, eye, view direction, up and clipping range from our matrices), timed frames
  and the frame buffer as float RGB in [0, 1], row 0 at the bottom. Over the black
  background VTK's frame buffer holds the image composited over black, i.e. our premultiplied
  RGB.

Timing boundary, the same as our renderers' ``frame_ms`` (sort + draw + finish + readback):
a VTK frame is ``Render()`` (VTK's own sort, projection, draw and the copy of the mapper's float
framebuffer into the window), ``WaitForCompletion()`` (``glFinish``) and the readback of the
window's RGBA8 pixels into host memory (``GetRGBACharPixelData``), each stage timed. The window
has ``SetMultiSamples(0)``: VTK's default asks for 8 samples, our targets have none, and
timing a multisampled peer makes it about 2.7x slower (``/work/shared/spec/notes.md``). What
stays asymmetric and is measured per frame (``readback_ms``): VTK reads 4 bytes per pixel (its
window is RGBA8; the PT mapper blends in a float framebuffer, ``UseFloatingPointFrameBuffer``,
and copies it into the window inside ``Render()``), we read our RGBA32F target, 16 bytes per
pixel. ``vtkWindowToImageFilter`` is not used for timed frames: it re-renders the window.

Pixel sampling: VTK's OpenGL mappers (PT) rasterise at pixel centres like ours; VTK's
unstructured ray caster casts its rays through pixel *corners* (see bench/reference_vs_vtk.py,
which shifts OUR camera by half a pixel, :func:`pixel_corner_camera`, to compare with it).
"""
from __future__ import annotations

import os
import time

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import numpy as np  # noqa: E402

MAPPERS = ("pt", "ppi", "gpu", "gpu-fine")
#: 'gpu-fine': the GPU ray caster sampling every quarter of the grid's smallest spacing
FINE_SAMPLES = 4


def unstructured_grid(vol):
    """vtkUnstructuredGrid of ``vol`` (TetVolume) with point scalars ``vol.normalized_scalars``."""
    import vtk
    from vtk.util import numpy_support as ns

    pts = vtk.vtkPoints()
    pts.SetData(ns.numpy_to_vtk(np.ascontiguousarray(vol.positions, dtype=np.float64), deep=True))
    ug = vtk.vtkUnstructuredGrid()
    ug.SetPoints(pts)
    m = vol.n_tets
    cells = vtk.vtkCellArray()
    offsets = ns.numpy_to_vtkIdTypeArray(np.arange(0, 4 * m + 1, 4, dtype=np.int64), deep=True)
    cells.SetData(offsets, ns.numpy_to_vtkIdTypeArray(
        np.ascontiguousarray(vol.tets, dtype=np.int64).ravel(), deep=True))
    ug.SetCells(vtk.VTK_TETRA, cells)
    sc = ns.numpy_to_vtk(np.ascontiguousarray(vol.normalized_scalars, dtype=np.float64), deep=True)
    sc.SetName("s")
    ug.GetPointData().SetScalars(sc)
    return ug


def image_data(grid):
    """vtkImageData of a RegularVolume (dims, spacing, origin) with point scalars
    ``grid.normalized_scalars`` (x fastest, VTK's order), for the image-data mappers ('gpu')."""
    import vtk
    from vtk.util import numpy_support as ns

    img = vtk.vtkImageData()
    img.SetDimensions(*map(int, grid.dims))
    img.SetSpacing(*map(float, grid.spacing))
    img.SetOrigin(*map(float, grid.origin))
    sc = ns.numpy_to_vtk(np.ascontiguousarray(grid.normalized_scalars, dtype=np.float32), deep=True)
    sc.SetName("s")
    img.GetPointData().SetScalars(sc)
    return img


def opacity_values(tf, mapper: str, raw: bool = False) -> tuple[np.ndarray, float]:
    """(256 scalar-opacity values, unit distance) that make ``mapper`` integrate ``tf``'s tau."""
    if mapper not in MAPPERS:
        raise ValueError(f"mapper must be one of {MAPPERS}, got {mapper!r}")
    if raw:
        return np.minimum(np.asarray(tf.rgba)[:, 3], 0.9999).astype(np.float64), float(tf.unit_distance)
    tau = np.asarray(tf.attenuation(), dtype=np.float64)
    if mapper == "ppi":
        return tau * tf.unit_distance, float(tf.unit_distance)
    if mapper.startswith("gpu"):  # vtkGPUVolumeRayCastMapper: the opacity of a slab of the unit distance
        return -np.expm1(-tau * tf.unit_distance), float(tf.unit_distance)
    tau_max = float(tau.max())
    if tau_max <= 0:
        return np.zeros_like(tau), float(tf.unit_distance)
    return tau / tau_max, 1.0 / tau_max


def volume_property(tf, mapper: str, raw: bool = False):
    import vtk

    ctf = vtk.vtkColorTransferFunction()
    ctf.SetColorSpaceToRGB()
    otf = vtk.vtkPiecewiseFunction()
    col = np.asarray(tf.colour(), dtype=np.float64)
    values, unit = opacity_values(tf, mapper, raw)
    n = len(values)
    for i in range(n):
        x = i / (n - 1)
        ctf.AddRGBPoint(x, *map(float, col[i]))
        otf.AddPoint(x, float(values[i]))
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(ctf)
    prop.SetScalarOpacity(otf)
    prop.SetScalarOpacityUnitDistance(unit)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()
    return prop


def pixel_corner_camera(cam):
    """Our camera shifted by half a pixel in x and y: its pixel centres are VTK's ray-caster
    sample points (pixel corners)."""
    from core.volume.camera import Camera

    shift = np.eye(4)
    shift[0, 3] = 1.0 / cam.width
    shift[1, 3] = 1.0 / cam.height
    return Camera(cam.view, shift @ cam.projection, cam.width, cam.height)


class VtkScene:
    """One TetVolume rendered by one VTK mapper offscreen. ``mapper``: 'pt' or 'ppi'."""

    def __init__(self, vol, tf, mapper: str = "pt", size=(512, 512), raw_alpha: bool = False,
                 background=(0.0, 0.0, 0.0)):
        import vtk

        self.vtk = vtk
        self.mapper_kind = mapper
        self.size = (int(size[0]), int(size[1])) if not np.isscalar(size) else (int(size), int(size))
        grid = image_data(vol) if mapper.startswith("gpu") else unstructured_grid(vol)
        if mapper.startswith("gpu"):  # the GPU ray caster of image data, with VTK's defaults (as ParaView)
            m = vtk.vtkOpenGLGPUVolumeRayCastMapper()
            if mapper == "gpu-fine":  # ... or a fixed fine sampling
                m.AutoAdjustSampleDistancesOff()
                m.SetSampleDistance(float(min(vol.spacing)) / FINE_SAMPLES)
        elif mapper == "pt":
            m = vtk.vtkProjectedTetrahedraMapper()
        elif mapper == "ppi":
            m = vtk.vtkUnstructuredGridVolumeRayCastMapper()
            m.SetRayIntegrator(vtk.vtkUnstructuredGridPartialPreIntegration())
            m.AutoAdjustSampleDistancesOff()
            m.SetImageSampleDistance(1.0)
        else:
            raise ValueError(f"mapper must be one of {MAPPERS}, got {mapper!r}")
        m.SetInputData(grid)
        self.mapper = m
        self.volume = vtk.vtkVolume()
        self.volume.SetMapper(m)
        self.volume.SetProperty(volume_property(tf, mapper, raw_alpha))
        self.renderer = vtk.vtkRenderer()
        self.renderer.SetBackground(*map(float, background))
        self.renderer.AddVolume(self.volume)
        self.window = vtk.vtkRenderWindow()
        self.window.SetMultiSamples(0)  # how a peer is timed: our targets are not multisampled
        self.window.SetOffScreenRendering(1)
        self.window.SetSize(*self.size)
        self.window.AddRenderer(self.renderer)
        self._camera_set = False
        self._pixels = vtk.vtkUnsignedCharArray()
        self._last = None

    def set_camera(self, cam):
        """Copy our Camera (orthographic or perspective) into VTK's active camera."""
        if (cam.width, cam.height) != self.size:
            raise ValueError(f"camera is {cam.width}x{cam.height}, the VTK window {self.size}")
        c = self.renderer.GetActiveCamera()
        p = cam.projection
        eye = cam.eye
        c.SetPosition(*map(float, eye))
        c.SetFocalPoint(*map(float, eye + cam.view_direction))
        c.SetViewUp(*map(float, cam.view[1, :3]))
        if cam.is_perspective:
            c.ParallelProjectionOff()
            c.SetViewAngle(float(np.degrees(2.0 * np.arctan(1.0 / p[1, 1]))))
            # gluPerspective: p22 = (f+n)/(n-f), p23 = 2fn/(n-f)
            n = p[2, 3] / (p[2, 2] - 1.0)
            f = p[2, 3] / (p[2, 2] + 1.0)
        else:
            c.ParallelProjectionOn()
            c.SetParallelScale(float(1.0 / p[1, 1]))
            # glOrtho: p22 = -2/(f-n), p23 = -(f+n)/(f-n)
            n, f = (p[2, 3] + 1.0) / p[2, 2], (p[2, 3] - 1.0) / p[2, 2]
        c.SetClippingRange(float(min(n, f)), float(max(n, f)))
        self._camera_set = True

    def render(self, read: bool = True) -> dict:
        """One frame with our renderers' timing boundary: ``Render()``, ``WaitForCompletion()``
        (glFinish) and, with ``read``, the RGBA8 readback of the window into host memory.
        Returns milliseconds: render_ms, finish_ms, readback_ms, frame_ms (their sum)."""
        if not self._camera_set:
            raise RuntimeError("set_camera() first")
        w, h = self.size
        t0 = time.perf_counter()
        self.window.Render()
        t1 = time.perf_counter()
        self.window.WaitForCompletion()
        t2 = time.perf_counter()
        if read:
            self.window.GetRGBACharPixelData(0, 0, w - 1, h - 1, 0, self._pixels)
            self._last = self._pixels
        t3 = time.perf_counter()
        return {"render_ms": (t1 - t0) * 1e3, "finish_ms": (t2 - t1) * 1e3,
                "readback_ms": (t3 - t2) * 1e3, "frame_ms": (t3 - t0) * 1e3}

    def read(self) -> np.ndarray:
        """The last frame read back (or the window now) as float64 (H, W, 3) RGB in [0, 1], row
        0 bottom (8-bit precision)."""
        from vtk.util import numpy_support as ns

        w, h = self.size
        if self._last is None:
            self.window.GetRGBACharPixelData(0, 0, w - 1, h - 1, 0, self._pixels)
            self._last = self._pixels
        arr = ns.vtk_to_numpy(self._last).reshape(h, w, 4)[..., :3]
        return arr.astype(np.float64) / 255.0  # rows from the bottom

    def gl_renderer(self) -> str:
        info = self.window.ReportCapabilities().splitlines()
        return next((ln.split(":", 1)[1].strip() for ln in info if "OpenGL renderer" in ln), "")

    @staticmethod
    def version() -> str:
        import vtk

        return vtk.vtkVersion.GetVTKVersion()

    def close(self):
        self.window.Finalize()


class _Mesh:
    """The arrays of a TetVolume that :func:`unstructured_grid` reads, or of a RegularVolume that
    :func:`image_data` reads (picklable)."""

    def __init__(self, vol):
        if hasattr(vol, "tets"):
            self.positions = np.ascontiguousarray(vol.positions)
            self.tets = np.ascontiguousarray(vol.tets)
        else:
            self.dims, self.spacing, self.origin = tuple(vol.dims), tuple(vol.spacing), tuple(vol.origin)
        self.normalized_scalars = np.ascontiguousarray(vol.normalized_scalars)
        self.n_tets = int(vol.n_tets)


def _serve(conn, mesh, tf, mapper, size, raw_alpha):
    scene = VtkScene(mesh, tf, mapper, size, raw_alpha=raw_alpha)
    scene.window.Render()  # creates the GL context (the renderer string needs one)
    conn.send(("ready", scene.version(), scene.gl_renderer(), scene.window.GetMultiSamples()))
    while True:
        msg = conn.recv()
        if msg[0] == "close":
            scene.close()
            conn.send(("closed",))
            return
        _, cam, want_image = msg
        scene.set_camera(cam)
        c0 = time.process_time()
        t = scene.render()
        t["cpu_ms"] = (time.process_time() - c0) * 1e3
        conn.send(("frame", t, scene.read() if want_image else None))


class VtkProcess:
    """A :class:`VtkScene` in a child process (spawned, so nothing of ours is shared with it).

    VTK's EGL window initialises and terminates the process's default EGL display, which
    invalidates our moderngl context; in a child process VTK and our renderers can be timed
    alternately, view by view, in one bench run. ``frame(cam)`` -> (timings in ms as
    :meth:`VtkScene.render`, plus ``cpu_ms``: CPU time of the child incl. its llvmpipe threads;
    the RGB image or None). The child's first frame (made at start-up, untimed) is its only
    warm-up; each call renders the view once.
    """

    def __init__(self, vol, tf, mapper: str = "pt", size=(512, 512), raw_alpha: bool = False):
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, _Mesh(vol), tf, mapper, size, raw_alpha),
                                 daemon=True)
        self._proc.start()
        msg = self._conn.recv()
        if msg[0] != "ready":
            raise RuntimeError(f"VTK child process failed: {msg}")
        self.version, self.gl_renderer, self.multisamples = msg[1], msg[2], msg[3]

    def frame(self, cam, image: bool = False):
        self._conn.send(("frame", cam, bool(image)))
        _, t, img = self._conn.recv()
        return t, img

    def close(self):
        try:
            self._conn.send(("close",))
            self._conn.recv()
        except (EOFError, OSError):
            pass
        self._proc.join(timeout=30)
