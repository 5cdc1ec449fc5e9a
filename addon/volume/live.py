"""Live re-render and the frame-change handler for time series (issue 8).

Live: property updates (:mod:`.properties`) and a ``depsgraph_update_post`` handler ask for a
re-render (:func:`request_live_render`); a ``bpy.app.timers`` timer renders after a debounce of
:data:`DEBOUNCE_S` seconds without further requests, and only when the inputs' signature
(:func:`.preview.signature`: settings, colour ramp, camera and object matrices, time step) changed;
viewport-camera objects are polled by the same timer (view changes do not reach the depsgraph).
Rendering runs on Blender's main thread (the GL context belongs to it), so a slow volume blocks the
UI for one frame time; the debounce keeps edits from queueing frames.

Time series: a ``frame_change_post`` handler renders the current time step of every volume that
follows the frame (not while Render Animation sets the frames itself: :data:`state`).
"""
from __future__ import annotations

import time

import bpy
from bpy.app.handlers import persistent

from . import preview

#: Seconds without a new request before a live re-render.
DEBOUNCE_S = 0.3
#: Seconds between polls of the viewport view for live viewport previews.
VIEWPORT_POLL_S = 0.5

_pending: dict[str, float] = {}
#: ``in_animation``: Render Animation is setting the frames (the frame handler stays out of it)
state = {"in_animation": False}


def request_live_render(obj) -> None:
    """Ask for a debounced re-render of ``obj`` (ignored unless its Live option is on)."""
    if not preview.is_volume(obj) or not obj.volsample_volume.live:
        return
    _pending[obj.name] = time.monotonic()
    if not bpy.app.timers.is_registered(_live_timer):
        bpy.app.timers.register(_live_timer, first_interval=DEBOUNCE_S)


def _live_objects(scene):
    return [o for o in scene.objects if preview.is_volume(o) and o.volsample_volume.live]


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
        if not preview.is_volume(obj) or not obj.volsample_volume.live:
            continue
        try:
            if preview.signature(context, obj) != preview.last_signature.get(name):
                preview.render_object(context, obj)
        except Exception as exc:  # shown in the panel; a timer must not raise
            obj.volsample_volume.last_error = preview.friendly_error(exc)
            preview.last_signature[name] = preview.signature(context, obj)
    if _pending:
        return max(0.02, DEBOUNCE_S - (now - max(_pending.values())))
    scene = getattr(context, "scene", None)
    viewport = [o for o in _live_objects(scene)] if scene is not None else []
    viewport = [o for o in viewport if o.volsample_volume.camera_source == "VIEWPORT"]
    for o in viewport:
        try:
            changed = preview.signature(context, o) != preview.last_signature.get(o.name)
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
    if state["in_animation"]:
        return
    context = bpy.context
    for obj in scene.objects:
        if not preview.is_volume(obj):
            continue
        s = obj.volsample_volume
        if s.n_frames > 1 and s.follow_frame:
            try:
                preview.render_object(context, obj)
            except Exception as exc:  # a handler must not raise
                s.last_error = preview.friendly_error(exc)
        elif s.live:
            request_live_render(obj)


@persistent
def _on_load_post(*_args):
    _pending.clear()
    preview.last_signature.clear()


HANDLERS = (("depsgraph_update_post", _on_depsgraph_update), ("frame_change_post", _on_frame_change),
            ("load_post", _on_load_post))


def on_unregister():
    while bpy.app.timers.is_registered(_live_timer):  # registered by someone else too: all go
        bpy.app.timers.unregister(_live_timer)
    _pending.clear()
    preview.last_signature.clear()
