"""Volume preview: rendering the active volume into the float image named after it, the Render
Preview operator, and that image kept in the .blend (issue 8; the renderers of thesis 3.1-3.4).

Camera (:func:`preview_camera`): this module gathers Blender's numbers and ``core.volume.view``
composes them (the camera model, and the normalised volume's camera: see that module).

* Scene camera: the camera object's matrix, its lens / sensor / sensor fit / shift / clip planes /
  orthographic scale (``core.volume.view.CameraParameters``); the preview's aspect is the scene's
  render aspect (pixel aspect included), ``resolution`` its longer side.
* Viewport: the 3D view's own ``view_matrix`` and ``window_matrix`` (they already hold its lens,
  clip planes, zoom and camera-view framing), the aspect of its region.

Keeping the preview (:func:`pack_previews`, a ``save_pre`` handler): the image is generated float
data, which Blender does not write into a .blend by itself; when the file is saved, every volume's
preview that changed since the last save is packed into it as a float OpenEXR (exact: 32-bit
float, Non-Color, premultiplied), so the reopened file shows the last preview, in the Image Editor
and as a texture, on any machine. The next render writes into the same image again.
"""
from __future__ import annotations

import hashlib
import time

import numpy as np

import bpy
from bpy.app.handlers import persistent

from . import data_cache, renderers, tf_ramp

#: ``{object name: signature}`` of the last rendered preview (:func:`signature`; :mod:`.live`
#: renders again only when it changed).
last_signature: dict[str, str] = {}


class PreviewError(ValueError):
    """A preview cannot be rendered (no camera, no viewport...); the message says why."""


# ---------------------------------------------------------------------- camera
def _find_region_3d(context):
    """The 3D viewport's RegionView3D and its WINDOW region: the context's own, else the first
    one in any window."""
    space = getattr(context, "space_data", None)
    region = getattr(context, "region", None)
    if space is not None and space.type == "VIEW_3D" and region is not None and region.type == "WINDOW":
        return space.region_3d, region
    screens = []
    if getattr(context, "screen", None) is not None:
        screens.append(context.screen)
    wm = getattr(context, "window_manager", None) or bpy.context.window_manager
    screens += [w.screen for w in wm.windows if w.screen is not None]
    for screen in screens:
        for area in screen.areas:
            if area.type == "VIEW_3D":
                win = next((r for r in area.regions if r.type == "WINDOW"), None)
                if win is not None and area.spaces.active.region_3d is not None:
                    return area.spaces.active.region_3d, win
    return None, None


def _camera_parameters(cam_data):
    """A Blender Camera datablock's optics as ``core.volume.view.CameraParameters``."""
    from ...core.volume.view import CameraParameters

    if cam_data.type == "PANO":
        raise PreviewError(f"The scene camera {cam_data.name!r} is panoramic: the volume renderers "
                           "draw perspective and orthographic views; set its type to one of them")
    return CameraParameters(
        perspective=cam_data.type == "PERSP", lens=cam_data.lens, sensor_width=cam_data.sensor_width,
        sensor_height=cam_data.sensor_height, sensor_fit=cam_data.sensor_fit,
        ortho_scale=cam_data.ortho_scale, shift_x=cam_data.shift_x, shift_y=cam_data.shift_y,
        clip_start=cam_data.clip_start, clip_end=cam_data.clip_end)


def view_projection(context, obj):
    """(view 4x4, projection 4x4, width, height) of the object's camera source."""
    from ...core.volume import view as core_view

    s = obj.volsample_volume
    scene = context.scene
    try:
        if s.camera_source == "SCENE":
            cam = scene.camera
            if cam is None:
                raise PreviewError("The scene has no active camera: add one, or set the preview's "
                                   "camera to Viewport")
            if cam.type != "CAMERA":
                raise PreviewError(f"The scene camera {cam.name!r} is a {cam.type.lower()} object, not "
                                   "a camera: make a camera the scene's camera, or use Viewport")
            r = scene.render
            aspect = core_view.render_aspect(r.resolution_x, r.resolution_y, r.pixel_aspect_x,
                                             r.pixel_aspect_y)
            w, h = core_view.image_size(s.resolution, aspect)
            proj = core_view.camera_projection(_camera_parameters(cam.data), w, h)
            return core_view.camera_view(np.array(cam.matrix_world)), proj, w, h
        r3d, region = _find_region_3d(context)
        if r3d is None:
            raise PreviewError("No 3D viewport to render from: open one, or set the preview's "
                               "camera to Scene Camera")
        w, h = core_view.image_size(s.resolution, region.width / max(region.height, 1))
        return np.array(r3d.view_matrix), np.array(r3d.window_matrix), w, h
    except core_view.ViewError as exc:
        raise PreviewError(str(exc)) from None


def preview_camera(context, obj, volume):
    """The core Camera showing ``volume`` (normalised) as the camera source shows ``obj``."""
    from ...core.volume.view import ViewError, volume_camera

    view, proj, w, h = view_projection(context, obj)
    try:
        return volume_camera(view, proj, w, h, np.array(obj.matrix_world), volume.center, volume.scale)
    except ViewError as exc:
        raise PreviewError(str(exc)) from None


# ---------------------------------------------------------------------- rendering
def image_name(obj) -> str:
    """The preview image is named after the object."""
    return obj.name


def render_arrays(context, obj, step: int | None = None):
    """Compute (nothing written): ``(image (H, W, 4) float32, timings, step)``."""
    s = obj.volsample_volume
    if not renderers.ALGORITHMS:
        raise PreviewError("No volume renderer could be imported from the extension's core")
    entry = data_cache.entry_for(obj)
    step = data_cache.time_step(obj, context.scene) if step is None else int(step)
    algo = renderers.BY_ID.get(renderers.chosen(s))
    if algo is not None and algo.grids:  # a grid renderer draws the grid itself, no tetrahedra
        volume = entry.grid(step)
        if volume is None:
            raise PreviewError(f"{algo.label} renders regular grids (.nrrd/.nhdr, .vti, "
                               f"STRUCTURED_POINTS, raw); {obj.name} is not one: choose HAPT or PTINT")
    else:
        volume = entry.normalized(step)
    camera = preview_camera(context, obj, volume)
    tf = tf_ramp.transfer_function(s)
    iso = s.iso_list()
    mode = s.mode
    if mode != "dvr" and not iso:
        raise PreviewError("Enable at least one iso-value to show iso-surfaces")
    image, timings = renderers.render(renderers.chosen(s), volume, camera, tf, mode=mode, iso=iso,
                                      integration=s.integration, sort=s.sort, session=entry.session,
                                      max_opacity=s.ray_termination, **s.clip_options())
    return np.asarray(image, dtype=np.float32), dict(timings or {}), step


def render_object(context, obj, step: int | None = None):
    """Render the object's preview into the Image named after it. Returns the image.
    Raises on failure (the previous image is left as it was)."""
    from ..bridge import image_from_array

    t0 = time.perf_counter()
    pixels, timings, step = render_arrays(context, obj, step)
    img = image_from_array(image_name(obj), pixels)
    s = obj.volsample_volume
    if s.image != img:
        s.image = img
    s.last_frame_ms = float(timings.get("frame_ms", (time.perf_counter() - t0) * 1e3))
    s.last_error = ""
    last_signature[obj.name] = signature(context, obj)
    return img


def friendly_error(exc: BaseException) -> str:
    """The message shown to the user for a failed render."""
    from ...core.gpu import GLContextError

    if isinstance(exc, MemoryError):
        return "Out of memory while rendering the preview: lower the resolution or use a smaller volume"
    if isinstance(exc, GLContextError):
        return f"No OpenGL context for the preview: {exc}"
    text = str(exc) or type(exc).__name__
    if isinstance(exc, (PreviewError, ValueError, OSError)):
        return text
    return f"Preview failed ({type(exc).__name__}): {text}"


def is_volume(obj) -> bool:
    return obj is not None and obj.type == "MESH" and obj.volsample_volume.is_volume


def poll_volume(cls, context, need_renderer: bool = True) -> bool:
    """An operator's poll: the active object is a volume (and a renderer exists)."""
    if not is_volume(context.object):
        cls.poll_message_set("The active object is not a VolSample volume (File > Import > "
                             "VolSample Volume)")
        return False
    if need_renderer and not renderers.ALGORITHMS:
        cls.poll_message_set("No volume renderer is available in this installation")
        return False
    return True


class VOLSAMPLE_OT_preview_render(bpy.types.Operator):
    """Render the active volume from the scene camera or the viewport into an image named after it"""

    bl_idname = "volsample.preview_render"
    bl_label = "Render Preview"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return poll_volume(cls, context)

    def execute(self, context):
        obj = context.object
        try:
            img = render_object(context, obj)
        except Exception as exc:  # reported, never a traceback; the old image is untouched
            msg = friendly_error(exc)
            obj.volsample_volume.last_error = msg
            self.report({"ERROR"}, msg)
            return {"CANCELLED"}
        self.report({"INFO"}, f"{img.name}: {img.size[0]}x{img.size[1]} in "
                              f"{obj.volsample_volume.last_frame_ms:.0f} ms")
        return {"FINISHED"}


# ---------------------------------------------------------------------- live
def signature(context, obj) -> str:
    """A hash of everything a preview depends on (settings, ramp, camera, object, time step)."""
    s = obj.volsample_volume
    h = hashlib.sha1()
    parts = [s.algorithm, s.mode, s.resolution, s.opacity_scale, s.unit_distance, s.sort,
             s.integration, s.ray_termination, s.camera_source, s.load_options, s.filepath, s.sequence,
             data_cache.time_step(obj, context.scene), repr(s.iso_list()), repr(s.clip_options())]
    h.update(repr(parts).encode())
    tex = s.tf_texture
    if tex is not None and tex.color_ramp is not None:
        h.update(tf_ramp.ramp_table(tex.color_ramp).tobytes())
    h.update(np.array(obj.matrix_world, dtype=np.float64).tobytes())
    try:
        view, proj, w, hh = view_projection(context, obj)
        h.update(np.asarray(view).tobytes() + np.asarray(proj).tobytes() + bytes([w % 256, hh % 256]))
    except PreviewError as exc:
        h.update(str(exc).encode())
    return h.hexdigest()




# ---------------------------------------------------------------------- kept in the .blend
def is_preview_data(img) -> bool:
    """A float image that holds rendered data and no file of its own: a preview this module made
    (generated), or one packed by :func:`pack_preview` (an image the user picked from disk is
    never repacked)."""
    return (img is not None and img.is_float and not img.filepath_raw
            and (img.source == "GENERATED" or img.packed_file is not None))


def pack_preview(img) -> bool:
    """Pack a preview that changed since it was last packed into the .blend as a float OpenEXR
    (32-bit float: the pixels come back exactly). Returns True when it packed."""
    if not is_preview_data(img) or (img.source != "GENERATED" and not img.is_dirty):
        return False
    img.file_format = "OPEN_EXR"
    img.pack()
    return True


@persistent
def pack_previews(*_args):
    """``save_pre``: every volume's preview goes into the .blend being saved (a handler must not
    raise: a preview that cannot be packed is a console line, the file is saved anyway)."""
    for obj in bpy.data.objects:
        s = getattr(obj, "volsample_volume", None)
        if s is None or not s.is_volume or s.image is None:
            continue
        try:
            pack_preview(s.image)
        except RuntimeError as exc:
            print(f"VolSample: the preview {s.image.name!r} of {obj.name!r} was not packed: {exc}")


CLASSES = (VOLSAMPLE_OT_preview_render,)
HANDLERS = (("save_pre", pack_previews),)
