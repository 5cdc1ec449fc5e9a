"""Render Animation (``volsample.preview_render_animation``): the preview of every frame of the
scene range (or a given range) written as numbered PNG or OpenEXR files (issue 8).

Interactive use runs modal: a window timer renders one frame per tick, the window manager's
progress bar follows, Esc cancels. Scripts and background Blender run ``execute``, every frame at
once. One :class:`AnimationRun` holds the state of a run (frames, files written, timer, progress
bar); :meth:`AnimationRun.end` is the only way out -- finished, failed, cancelled by Esc, or
aborted by Blender (``cancel()``: a file loaded, the window closed, the add-on disabled) -- and
it removes the timer, ends the progress bar and puts the scene back on the frame it was on.
"""
from __future__ import annotations

import os

import bpy

from . import live, preview

#: Runs in progress (the add-on's unregister ends them: no timer or progress bar is left behind).
_RUNS: set = set()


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


class AnimationRun:
    """One Render Animation: the frames to render, the files written so far, and what it holds in
    Blender (a window timer, the progress bar, the scene's frame before it started)."""

    def __init__(self, context, obj_name: str, frames, base: str, file_format: str):
        self.obj_name, self.frames, self.file_format = obj_name, list(frames), file_format
        self.base = base
        if self.base.endswith(("/", "\\")):
            self.base += obj_name + "_"
        self.index = 0
        self.frame_before = context.scene.frame_current
        self.written: list[str] = []
        self.timer = None
        self.window_manager = None
        self.ended = False

    def start(self, context, timer_window=None) -> "AnimationRun":
        """Begin the progress bar (and a timer ticking in ``timer_window``, for a modal run)."""
        wm = self.window_manager = context.window_manager
        if wm is not None:
            wm.progress_begin(0, len(self.frames))
            if timer_window is not None:
                self.timer = wm.event_timer_add(0.01, window=timer_window)
        _RUNS.add(self)
        return self

    @property
    def done(self) -> bool:
        return self.index >= len(self.frames)

    def step(self, context) -> bool:
        """Render and save the next frame; False when there is none left."""
        if self.done:
            return False
        frame = self.frames[self.index]
        obj = bpy.data.objects[self.obj_name]
        live.state["in_animation"] = True
        try:
            context.scene.frame_set(frame)
        finally:
            live.state["in_animation"] = False
        img = preview.render_object(context, obj)
        path = frame_path(self.base, frame, self.file_format)
        save_preview(img, path, self.file_format)
        self.written.append(path)
        self.index += 1
        if self.window_manager is not None:
            self.window_manager.progress_update(self.index)
        return True

    def end(self, context=None) -> None:
        """Remove the timer, end the progress bar, restore the scene's frame (once)."""
        if self.ended:
            return
        self.ended = True
        _RUNS.discard(self)
        wm = self.window_manager
        if wm is not None:
            if self.timer is not None:
                wm.event_timer_remove(self.timer)
            wm.progress_end()
        self.timer = None
        scene = getattr(context, "scene", None) if context is not None else None
        if scene is not None:  # a time series' preview shows that frame's step again
            scene.frame_set(self.frame_before)

    def summary(self) -> str:
        where = os.path.dirname(self.written[0]) if self.written else "-"
        return f"Wrote {len(self.written)} frames to {where}"


class VOLSAMPLE_OT_preview_render_animation(bpy.types.Operator):
    """Render the active volume's preview for every frame of the scene range into image files"""

    bl_idname = "volsample.preview_render_animation"
    bl_label = "Render Preview Animation"
    bl_options = {"REGISTER"}

    filepath: bpy.props.StringProperty(
        name="Output", description="Path prefix of the frames (frame number and extension are "
        "appended); empty: the scene's output path", default="", subtype="FILE_PATH")
    file_format: bpy.props.EnumProperty(
        name="Format", description="File format of the frames",
        items=[("PNG", "PNG", "8-bit RGBA"), ("OPEN_EXR", "OpenEXR", "Float RGBA")],
        default="PNG")
    frame_start: bpy.props.IntProperty(
        name="Start", default=-1, description="First frame to render (-1: the scene's start frame)")
    frame_end: bpy.props.IntProperty(
        name="End", default=-1, description="Last frame to render (-1: the scene's end frame)")

    _run = None

    @classmethod
    def poll(cls, context):
        return preview.poll_volume(cls, context)

    def _new_run(self, context) -> AnimationRun | None:
        scene = context.scene
        start = scene.frame_start if self.frame_start < 0 else self.frame_start
        end = scene.frame_end if self.frame_end < 0 else self.frame_end
        frames = range(start, end + 1)
        if not frames:
            self.report({"ERROR"}, "The frame range is empty")
            return None
        return AnimationRun(context, context.object.name, frames,
                            self.filepath or scene.render.filepath or "//", self.file_format)

    def _end(self, context, exc: BaseException | None = None) -> set:
        run, self._run = self._run, None
        run.end(context)
        if exc is not None:
            self.report({"ERROR"}, preview.friendly_error(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, run.summary())
        return {"FINISHED"}

    def execute(self, context):
        """Synchronous: every frame now (scripts, background mode)."""
        self._run = self._new_run(context)
        if self._run is None:
            return {"CANCELLED"}
        self._run.start(context)
        try:
            while self._run.step(context):
                pass
        except Exception as exc:  # reported, never a traceback
            return self._end(context, exc)
        return self._end(context)

    def invoke(self, context, event):
        self._run = self._new_run(context)
        if self._run is None:
            return {"CANCELLED"}
        self._run.start(context, timer_window=context.window)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            run, self._run = self._run, None
            run.end(context)
            self.report({"WARNING"}, f"Cancelled after {len(run.written)} frames")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            self._run.step(context)
        except Exception as exc:  # reported, never a traceback
            return self._end(context, exc)
        return {"RUNNING_MODAL"} if not self._run.done else self._end(context)

    def cancel(self, context):
        """Blender aborts the modal run (a file is loaded, the window closes): clean up."""
        if self._run is not None:
            self._run.end(context)
            self._run = None


CLASSES = (VOLSAMPLE_OT_preview_render_animation,)


def on_unregister():
    for run in list(_RUNS):  # the add-on goes while a modal run is going on
        run.end()
