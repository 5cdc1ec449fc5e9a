"""Volume preview: Render Preview, Render Animation, transfer-function presets, Live re-render and
the frame-change handler for time series (issue 8; the renderers of thesis 3.1-3.4).

Camera (:func:`preview_camera`). The renderers draw the *normalised* volume (thesis 3.4: centred
and scaled into [-1, 1], ``p_data = p * scale + center``) so that the opacity unit distance is in
normalised units. With ``A = object.matrix_world @ translate(center) @ scale(scale)`` and the
Blender view / projection matrices ``V`` (world -> view, looking down -Z) and ``P`` (view ->
clip): the model-view ``V @ A`` has a uniform scale ``k = |det(A_3x3)|^(1/3)`` (the object's
scale times the normalisation scale; the geometric mean for a non-uniform object scale), which is
moved into the projection: ``view = diag(1/k, 1/k, 1/k, 1) @ V @ A``,
``projection = P @ diag(k, k, k, 1) / c`` with ``c`` restoring the standard last row (``c = k``
for a perspective camera, whose ``w`` must stay ``-z_view``; ``c = 1`` orthographic). The product
is ``P @ V @ A`` up to a positive factor (same NDC, same clipping: the image is unchanged) and
view-space lengths are normalised lengths, which is where HAPT measures the thickness of a cell.

* Scene camera: ``V = camera.matrix_world^-1``, ``P = camera.calc_matrix_camera(depsgraph, x=w,
  y=h)``; the preview's aspect is the scene's render aspect, ``resolution`` its longer side.
* Viewport: ``V = region_3d.view_matrix``, ``P = region_3d.window_matrix``, aspect of the region.

Live: property updates and a ``depsgraph_update_post`` handler ask for a re-render; a
``bpy.app.timers`` timer renders after a debounce of :data:`DEBOUNCE_S` seconds without further
requests, and only when the inputs' signature (settings, colour ramp, camera and object matrices,
time step) changed; viewport-camera objects are polled by the same timer (view changes do not
reach the depsgraph). Rendering runs on Blender's main thread (the GL context belongs to it), so a
slow volume blocks the UI for one frame time; the debounce keeps edits from queueing frames.
"""
from __future__ import annotations

import hashlib
import os
import time

import numpy as np

import bpy
from bpy.app.handlers import persistent

from ..utils import register_classes, unregister_classes
from . import data_cache, renderers, tf_ramp

#: Seconds without a new request before a live re-render.
DEBOUNCE_S = 0.3
#: Seconds between polls of the viewport view for live viewport previews.
VIEWPORT_POLL_S = 0.5

_pending: dict[str, float] = {}
_last_signature: dict[str, str] = {}
_state = {"in_animation": False}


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


def _size(resolution: int, aspect: float) -> tuple[int, int]:
    """(width, height) with the longer side ``resolution`` and width / height = ``aspect``."""
    if aspect >= 1.0:
        return int(resolution), max(1, int(round(resolution / aspect)))
    return max(1, int(round(resolution * aspect))), int(resolution)


def view_projection(context, obj):
    """Blender's (view 4x4, projection 4x4, width, height) for the object's camera source."""
    s = obj.volsample_volume
    scene = context.scene
    if s.camera_source == "SCENE":
        cam = scene.camera
        if cam is None:
            raise PreviewError("The scene has no active camera: add one, or set the preview's "
                               "camera to Viewport")
        r = scene.render
        aspect = (r.resolution_x * r.pixel_aspect_x) / max(r.resolution_y * r.pixel_aspect_y, 1e-9)
        w, h = _size(s.resolution, aspect)
        depsgraph = context.evaluated_depsgraph_get()
        proj = np.array(cam.calc_matrix_camera(depsgraph, x=w, y=h, scale_x=1.0, scale_y=1.0))
        view = np.linalg.inv(np.array(cam.matrix_world, dtype=np.float64))
        return view, proj, w, h
    r3d, region = _find_region_3d(context)
    if r3d is None:
        raise PreviewError("No 3D viewport to render from: open one, or set the preview's camera "
                           "to Scene Camera")
    w, h = _size(s.resolution, region.width / max(region.height, 1))
    return np.array(r3d.view_matrix), np.array(r3d.window_matrix), w, h


def compose_camera(view, projection, width, height, object_matrix, center, scale):
    """The core Camera for the normalised volume (see the module docstring)."""
    from ...core.volume.camera import Camera

    norm = np.eye(4)
    norm[:3, :3] *= float(scale)
    norm[:3, 3] = np.asarray(center, dtype=np.float64)
    model = np.asarray(object_matrix, dtype=np.float64) @ norm
    k = abs(np.linalg.det(model[:3, :3])) ** (1.0 / 3.0)
    if not k > 0:
        raise PreviewError("The object's scale is zero: cannot render its volume")
    d = np.diag([k, k, k, 1.0])
    d_inv = np.diag([1.0 / k, 1.0 / k, 1.0 / k, 1.0])
    proj = np.asarray(projection, dtype=np.float64)
    scaled = proj @ d
    # keep the projection in standard form (perspective: w = -z_view; orthographic: w = 1), which
    # the renderers assume; a positive factor on the whole matrix leaves NDC and clipping unchanged
    scaled *= np.linalg.norm(proj[3]) / np.linalg.norm(scaled[3])
    return Camera.from_matrices(d_inv @ np.asarray(view, dtype=np.float64) @ model, scaled,
                                width, height)


def preview_camera(context, obj, volume):
    view, proj, w, h = view_projection(context, obj)
    return compose_camera(view, proj, w, h, np.array(obj.matrix_world), volume.center, volume.scale)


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
    algo = renderers.BY_ID.get(s.algorithm)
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
    image, timings = renderers.render(s.algorithm, volume, camera, tf, mode=mode, iso=iso,
                                      integration=s.integration, sort=s.sort, session=entry.session,
                                      **s.clip_options())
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
    _last_signature[obj.name] = signature(context, obj)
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


def _is_volume(obj) -> bool:
    return obj is not None and obj.type == "MESH" and obj.volsample_volume.is_volume


def _poll_volume(cls, context) -> bool:
    if not _is_volume(context.object):
        cls.poll_message_set("The active object is not a VolSample volume (File > Import > "
                             "VolSample Volume)")
        return False
    if not renderers.ALGORITHMS:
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
        return _poll_volume(cls, context)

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


# ---------------------------------------------------------------------- presets
PRESET_ITEMS = [("hapt", "HAPT", "The original HAPT default (red-yellow-green-cyan-blue)"),
                ("grayscale", "Grayscale", "Black to white, opacity ramp"),
                ("cool-warm", "Cool-Warm", "Moreland's diverging map, opacity ramp")]


class VOLSAMPLE_OT_tf_preset(bpy.types.Operator):
    """Replace the active volume's transfer function by a preset"""

    bl_idname = "volsample.tf_preset"
    bl_label = "Transfer Function Preset"
    bl_options = {"REGISTER", "UNDO"}

    preset: bpy.props.EnumProperty(name="Preset", items=PRESET_ITEMS, default="hapt")

    @classmethod
    def poll(cls, context):
        if not _is_volume(context.object):
            cls.poll_message_set("The active object is not a VolSample volume")
            return False
        return True

    def execute(self, context):
        obj = context.object
        try:
            table = tf_ramp.preset_table(self.preset)
        except ValueError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        tex = tf_ramp.ensure_texture(obj, preset=None)
        tf_ramp.set_ramp_table(tex.color_ramp, table)
        tex.update_tag()
        request_live_render(obj)
        return {"FINISHED"}


class VOLSAMPLE_OT_tf_single_user(bpy.types.Operator):
    """Give the active volume its own copy of a transfer function it shares with other objects"""

    bl_idname = "volsample.tf_single_user"
    bl_label = "Make Transfer Function Single User"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not _is_volume(context.object):
            cls.poll_message_set("The active object is not a VolSample volume")
            return False
        if not tf_ramp.objects_sharing(context.object):
            cls.poll_message_set("The transfer function is not shared with another object")
            return False
        return True

    def execute(self, context):
        tf_ramp.make_single_user(context.object)
        request_live_render(context.object)
        return {"FINISHED"}


# ---------------------------------------------------------------------- animation
def frame_path(base: str, frame: int, file_format: str) -> str:
    ext = ".exr" if file_format == "OPEN_EXR" else ".png"
    return f"{bpy.path.abspath(base)}{frame:04d}{ext}"


def save_preview(img, path: str, file_format: str) -> None:
    """Write the preview image to ``path`` (PNG 8-bit RGBA, or float OpenEXR)."""
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    img.file_format = file_format
    if bpy.app.version >= (4, 3, 0):
        img.save(filepath=path, save_copy=True)
    else:  # Blender 4.2 has no save_copy: save a temporary copy (saving turns an image into a
        # FILE image, which would make the next preview a new datablock; Image.copy() of a
        # generated image does not keep its pixels)
        from ..bridge import array_from_image, image_from_array

        tmp = image_from_array(".VolSample save " + img.name, array_from_image(img),
                               colorspace=img.colorspace_settings.name, alpha_mode=img.alpha_mode)
        try:
            tmp.filepath_raw = path
            tmp.file_format = file_format
            tmp.save()
        finally:
            bpy.data.images.remove(tmp)
    if not os.path.exists(path):
        raise OSError(f"{path}: the image could not be written")


class VOLSAMPLE_OT_preview_render_animation(bpy.types.Operator):
    """Render the active volume's preview for every frame of the scene range into image files"""

    bl_idname = "volsample.preview_render_animation"
    bl_label = "Render Preview Animation"
    bl_options = {"REGISTER"}

    filepath: bpy.props.StringProperty(
        name="Output", description="Path prefix of the frames (frame number and extension are "
        "appended); empty: the scene's output path", default="", subtype="FILE_PATH")
    file_format: bpy.props.EnumProperty(
        name="Format", items=[("PNG", "PNG", "8-bit RGBA"), ("OPEN_EXR", "OpenEXR", "Float RGBA")],
        default="PNG")
    frame_start: bpy.props.IntProperty(name="Start", default=-1, description="-1: the scene's")
    frame_end: bpy.props.IntProperty(name="End", default=-1, description="-1: the scene's")

    _timer = None

    @classmethod
    def poll(cls, context):
        return _poll_volume(cls, context)

    # shared by execute and modal: one frame per call
    def _setup(self, context):
        scene = context.scene
        self._obj_name = context.object.name
        self._frames = list(range(scene.frame_start if self.frame_start < 0 else self.frame_start,
                                  (scene.frame_end if self.frame_end < 0 else self.frame_end) + 1))
        self._base = self.filepath or scene.render.filepath or "//"
        if self._base.endswith(("/", "\\")):
            self._base += self._obj_name + "_"
        self._index = 0
        self._frame_before = scene.frame_current
        self.written = []

    def _step(self, context) -> bool:
        """Render and save the next frame; False when done."""
        if self._index >= len(self._frames):
            return False
        frame = self._frames[self._index]
        obj = bpy.data.objects[self._obj_name]
        _state["in_animation"] = True
        try:
            context.scene.frame_set(frame)
        finally:
            _state["in_animation"] = False
        img = render_object(context, obj)
        path = frame_path(self._base, frame, self.file_format)
        save_preview(img, path, self.file_format)
        self.written.append(path)
        self._index += 1
        return True

    def _finish(self, context, ok: bool, message: str = ""):
        context.scene.frame_set(self._frame_before)
        wm = context.window_manager
        wm.progress_end()
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        if ok:
            self.report({"INFO"}, f"Wrote {len(self.written)} frames to {os.path.dirname(self.written[0]) if self.written else '-'}")
        else:
            self.report({"ERROR"}, message)

    def execute(self, context):
        """Synchronous: every frame now (scripts, background mode)."""
        self._setup(context)
        if not self._frames:
            self.report({"ERROR"}, "The frame range is empty")
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0, len(self._frames))
        try:
            while self._step(context):
                wm.progress_update(self._index)
        except Exception as exc:
            self._finish(context, False, friendly_error(exc))
            return {"CANCELLED"}
        self._finish(context, True)
        return {"FINISHED"}

    def invoke(self, context, event):
        self._setup(context)
        if not self._frames:
            self.report({"ERROR"}, "The frame range is empty")
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0, len(self._frames))
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self._finish(context, False, f"Cancelled after {len(self.written)} frames")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            more = self._step(context)
        except Exception as exc:
            self._finish(context, False, friendly_error(exc))
            return {"CANCELLED"}
        context.window_manager.progress_update(self._index)
        if more and self._index < len(self._frames):
            return {"RUNNING_MODAL"}
        self._finish(context, True)
        return {"FINISHED"}


# ---------------------------------------------------------------------- live
def signature(context, obj) -> str:
    """A hash of everything a preview depends on (settings, ramp, camera, object, time step)."""
    s = obj.volsample_volume
    h = hashlib.sha1()
    parts = [s.algorithm, s.mode, s.resolution, s.opacity_scale, s.unit_distance, s.sort,
             s.integration, s.camera_source, s.load_options, s.filepath, s.sequence,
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


def request_live_render(obj) -> None:
    """Ask for a debounced re-render of ``obj`` (ignored unless its Live option is on)."""
    if not _is_volume(obj) or not obj.volsample_volume.live:
        return
    _pending[obj.name] = time.monotonic()
    if not bpy.app.timers.is_registered(_live_timer):
        bpy.app.timers.register(_live_timer, first_interval=DEBOUNCE_S)


def _live_objects(scene):
    return [o for o in scene.objects if _is_volume(o) and o.volsample_volume.live]


def live_step(context=None, now: float | None = None):
    """One tick of the live timer: render the due objects whose inputs changed. Returns the
    seconds until the next tick, or None to stop (the timer-free step used by the tests)."""
    context = context or bpy.context
    now = time.monotonic() if now is None else now
    for name, t in list(_pending.items()):
        if now - t < DEBOUNCE_S:
            continue
        _pending.pop(name, None)
        obj = bpy.data.objects.get(name)
        if not _is_volume(obj) or not obj.volsample_volume.live:
            continue
        try:
            if signature(context, obj) != _last_signature.get(name):
                render_object(context, obj)
        except Exception as exc:  # shown in the panel; a timer must not raise
            obj.volsample_volume.last_error = friendly_error(exc)
            _last_signature[name] = signature(context, obj)
    if _pending:
        return max(0.02, DEBOUNCE_S - (now - max(_pending.values())))
    scene = getattr(context, "scene", None)
    viewport = [o for o in _live_objects(scene)] if scene is not None else []
    viewport = [o for o in viewport if o.volsample_volume.camera_source == "VIEWPORT"]
    for o in viewport:
        try:
            changed = signature(context, o) != _last_signature.get(o.name)
        except Exception:
            changed = False
        if changed:
            _pending[o.name] = now
    return VIEWPORT_POLL_S if (viewport or _pending) else None


def _live_timer():
    return live_step(bpy.context)


@persistent
def _on_depsgraph_update(scene, depsgraph):
    live = _live_objects(scene)
    if not live:
        return
    relevant = False
    for update in depsgraph.updates:
        if isinstance(update.id, (bpy.types.Object, bpy.types.Texture, bpy.types.Camera,
                                  bpy.types.Scene)):
            relevant = True
            break
    if relevant:
        for obj in live:
            request_live_render(obj)


@persistent
def _on_frame_change(scene, depsgraph=None):
    """Time series: render the current time step of every volume that follows the frame."""
    if _state["in_animation"]:
        return
    context = bpy.context
    for obj in scene.objects:
        if not _is_volume(obj):
            continue
        s = obj.volsample_volume
        if s.n_frames > 1 and s.follow_frame:
            try:
                render_object(context, obj)
            except Exception as exc:  # a handler must not raise
                s.last_error = friendly_error(exc)
        elif s.live:
            request_live_render(obj)


@persistent
def _on_load_post(*_args):
    _pending.clear()
    _last_signature.clear()


_HANDLERS = (("depsgraph_update_post", _on_depsgraph_update), ("frame_change_post", _on_frame_change),
             ("load_post", _on_load_post))

CLASSES = (VOLSAMPLE_OT_preview_render, VOLSAMPLE_OT_tf_preset, VOLSAMPLE_OT_tf_single_user,
           VOLSAMPLE_OT_preview_render_animation)


def register():
    register_classes(CLASSES)
    for name, fn in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        if fn not in handlers:
            handlers.append(fn)


def unregister():
    for name, fn in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        if fn in handlers:
            handlers.remove(fn)
    if bpy.app.timers.is_registered(_live_timer):
        bpy.app.timers.unregister(_live_timer)
    _pending.clear()
    _last_signature.clear()
    unregister_classes(CLASSES)
