"""The volume part of ``make demo``: import the blunt fin (PLOT3D), frame it with a scene camera,
render its previews (volume, and volume + iso-surfaces) and save them with the .blend.

Called from the demo driver (tools/demo.py) inside Blender with the extension installed, through
the installed extension's operators and modules (``bl_ext.user_default.volsample``)::

    written = build_volume_demo("out", "sample_data")

Returns the paths written: ``volume_demo.blend`` and ``volume_preview_<name>.png`` per preview.
"""
from __future__ import annotations

import importlib
import os

import numpy as np

import bpy

EXT_MODULE = "bl_ext.user_default.volsample"


def _find(data_dirs, name):
    for d in data_dirs:
        p = os.path.join(d, name)
        if os.path.exists(p):
            return p
    raise FileNotFoundError(f"{name} not found in {', '.join(data_dirs)}")


def frame_camera(scene, bbox, *, direction=(1.0, -1.4, 0.8), lens=50.0, name="VolSample Camera"):
    """A perspective scene camera looking at the box centre from ``direction``, far enough for the
    box's bounding sphere to fit the vertical field of view."""
    from mathutils import Vector

    lo, hi = np.asarray(bbox, dtype=np.float64)
    centre = (lo + hi) / 2.0
    radius = float(np.linalg.norm(hi - lo)) / 2.0
    data = bpy.data.cameras.new(name)
    data.lens = lens
    obj = bpy.data.objects.new(name, data)
    scene.collection.objects.link(obj)
    half_fov = np.arctan(data.sensor_width / 2.0 / lens) * min(1.0, scene.render.resolution_y
                                                                / scene.render.resolution_x)
    dist = radius / np.sin(half_fov) * 1.02
    d = np.asarray(direction, dtype=np.float64)
    d /= np.linalg.norm(d)
    obj.location = Vector(centre + dist * d)
    obj.rotation_euler = (Vector(centre) - obj.location).to_track_quat("-Z", "Y").to_euler()
    data.clip_start = max(dist - radius * 1.5, dist * 1e-3)
    data.clip_end = dist + radius * 1.5
    scene.camera = obj
    bpy.context.view_layer.update()
    return obj


def build_volume_demo(out_dir: str, data_dir: str | None = None, *, resolution: int = 512,
                      ext_module: str = EXT_MODULE) -> list[str]:
    data_cache = importlib.import_module(f"{ext_module}.addon.volume.data_cache")
    preview = importlib.import_module(f"{ext_module}.addon.volume.preview")
    animation = importlib.import_module(f"{ext_module}.addon.volume.animation")

    out_dir = os.path.abspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    here = os.path.dirname(os.path.abspath(__file__))
    dirs = [d for d in (data_dir, os.path.join(here, "..", "sample_data")) if d]
    xyz = os.path.abspath(_find(dirs, "bluntfinxyz.bin"))

    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = resolution, resolution
    result = bpy.ops.volsample.volume_import(filepath=xyz)
    if result != {"FINISHED"}:
        raise RuntimeError(f"importing {xyz} failed: {result}")
    obj = bpy.context.view_layer.objects.active
    s = obj.volsample_volume
    s.resolution = resolution
    frame_camera(scene, data_cache.entry_for(obj).first.bbox)

    written = []

    def render(tag):
        img = preview.render_object(bpy.context, obj)
        path = os.path.join(out_dir, f"volume_preview_{tag}.png")
        animation.save_preview(img, path, "PNG")
        written.append(path)

    s.mode = "dvr"
    render("bluntfin_hapt")
    lo, hi = s.scalar_min, s.scalar_max
    s.iso_0.enabled, s.iso_0.value, s.iso_0.color = True, lo + 0.55 * (hi - lo), (1.0, 1.0, 1.0, 0.6)
    s.mode = "dvr+iso"
    render("bluntfin_hapt_iso")
    s.mode = "dvr"
    s.iso_0.enabled = False
    blend = os.path.join(out_dir, "volume_demo.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)  # the last preview is packed into it (float EXR)
    written.append(blend)
    return written


def run(out_dir, ext_module: str = EXT_MODULE) -> dict:
    """The demo driver's entry: the blunt fin scene and its previews in ``out_dir``."""
    written = build_volume_demo(str(out_dir), None, ext_module=ext_module)
    return {os.path.splitext(os.path.basename(p))[0]: p for p in written}
