"""VF-Ray in the Volume Preview panel, through the installed extension (issue 13): Render Preview,
Live and Render Animation give what the installed core renders for the same camera and transfer
function (composed independently by the helpers of test_volume.py), and a context without
compute shaders is refused with the reason."""
from __future__ import annotations

import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from test_volume import (SIZE, _core, _data, _expected_camera, _import, _look_at_camera,  # noqa: E402,F401
                         _render, _series, scene, spx)


def _vfray_image(obj, tf=None, volume=None, max_opacity=0.995):
    import importlib

    core = _core()
    vfray = importlib.import_module(f"{core.__name__}.render.vfray")
    s = obj.volsample_volume
    vol = volume or core.volume.io.load_tet_volume(s.filepath, **s.options_dict()).normalized()
    cam = _expected_camera(bpy.context.scene, obj, vol)
    if tf is None:
        tf = core.volume.transfer_function.TransferFunction.preset("hapt")
    img, _ = vfray.render_vfray(vol, cam, tf, max_opacity=max_opacity)
    return img


def test_vfray_render_preview_equals_core(spx):
    from bl_ext.user_default.volsample.addon.volume import renderers

    assert "VFRAY" in renderers.BY_ID
    spx.volsample_volume.algorithm = "VFRAY"
    got = _render(spx)
    exp = _vfray_image(spx)
    assert exp[..., 3].max() > 0.2
    np.testing.assert_allclose(got, exp, rtol=0, atol=1e-6)
    assert spx.volsample_volume.last_frame_ms > 0
    # volume only: iso-surfaces are refused with the algorithms that show them
    spx.volsample_volume.mode = "iso"
    spx.volsample_volume.iso_0.enabled = True
    with pytest.raises(RuntimeError, match="VF-Ray cannot show"):
        with bpy.context.temp_override(object=spx, active_object=spx):
            bpy.ops.volsample.preview_render()
    spx.volsample_volume.mode = "dvr"


def test_vfray_ray_termination_setting_reaches_core(spx):
    """The panel's Ray Termination is VF-Ray's max_opacity: an opaque volume rendered with it at
    0.9 and at 1 (off) equals core's render with the same threshold, and the two differ."""
    from bl_ext.user_default.volsample.addon.volume import panels
    from test_volume import _Layout

    s = spx.volsample_volume
    s.algorithm = "VFRAY"
    assert abs(s.ray_termination - 0.995) < 1e-6
    log = []
    with bpy.context.temp_override(object=spx, active_object=spx):
        panels.draw_volume_panel(_Layout(log), bpy.context)
    assert ("prop", "ray_termination") in log, log
    s.opacity_scale = 6.0
    tf = _core().volume.transfer_function.TransferFunction.preset("hapt", opacity_scale=6.0)
    images = {}
    for threshold in (0.9, 1.0):
        s.ray_termination = threshold
        images[threshold] = _render(spx)
        np.testing.assert_allclose(images[threshold], _vfray_image(spx, tf, max_opacity=threshold),
                                   rtol=0, atol=1e-6)
    assert np.abs(images[0.9] - images[1.0]).max() > 0.01
    s.algorithm = "HAPT"  # the others have no such setting
    log = []
    with bpy.context.temp_override(object=spx, active_object=spx):
        panels.draw_volume_panel(_Layout(log), bpy.context)
    assert ("prop", "ray_termination") not in log


def test_vfray_live_rerender(spx):
    from bl_ext.user_default.volsample.addon.volume import live

    s = spx.volsample_volume
    s.algorithm = "VFRAY"
    first = _render(spx)
    s.live = True
    s.opacity_scale = 2.5
    t = live._pending[spx.name]
    live.live_step(bpy.context, now=t + live.DEBOUNCE_S + 0.01)
    from bl_ext.user_default.volsample.addon import bridge

    again = bridge.array_from_image(bpy.data.images[spx.name])
    assert np.abs(again - first).max() > 0.05
    tf = _core().volume.transfer_function.TransferFunction.preset("hapt", opacity_scale=2.5)
    np.testing.assert_allclose(again, _vfray_image(spx, tf), rtol=0, atol=1e-6)
    s.live = False


def test_vfray_animation_of_a_time_series(scene, tmp_path):
    core = _core()
    files = _series(tmp_path)
    obj = _import(files[0], use_sequence=True)
    s = obj.volsample_volume
    s.algorithm = "VFRAY"
    s.resolution = SIZE
    _look_at_camera(scene, (0, 0, 0), (9.0, -12.0, 7.0), lens=35.0)
    vols = [core.volume.io.load_tet_volume(str(f)) for f in files]
    series = core.volume.model.TimeSeries(mesh=vols[0], scalars=[v.scalars for v in vols])
    from bl_ext.user_default.volsample.addon import bridge

    for frame in (1, 2, 3):  # the frame handler renders each time step with the kept renderer
        scene.frame_set(frame)
        got = bridge.array_from_image(bpy.data.images[obj.name])
        # rounding-level differences of the series' normalisation become at most one step of
        # VF-Ray's unfiltered psi table (1024^2) at a pixel
        np.testing.assert_allclose(got, _vfray_image(obj, volume=series.frame(frame - 1).normalized()),
                                   rtol=0, atol=2e-4)
    out = tmp_path / "anim" / "vf_"
    with bpy.context.temp_override(object=obj, active_object=obj):
        assert bpy.ops.volsample.preview_render_animation(filepath=str(out)) == {"FINISHED"}
    assert sorted(os.listdir(tmp_path / "anim")) == ["vf_0001.png", "vf_0002.png", "vf_0003.png"]


def test_vfray_without_compute_says_why(spx, monkeypatch):
    """On a context like macOS's core profile (GL 4.1: no compute, no storage buffers) VF-Ray is
    left out of the menu, the panel lists it with the reason, rendering with it fails with that
    reason and the image is left as it was; the 4.1 renderers stay."""
    from bl_ext.user_default.volsample.addon.volume import panels, renderers
    from bl_ext.user_default.volsample.core.gpu import GLCapabilities
    from test_volume import _Layout

    spx.volsample_volume.algorithm = "VFRAY"
    first = _render(spx)
    mac = GLCapabilities(version=410, glsl_version=410, backend="test", renderer="Apple M2",
                         vendor="test", version_string="4.1", max_texture_size=16384,
                         max_geometry_output_vertices=256)
    items = [i[0] for i in renderers.enum_items(mac)]
    assert "VFRAY" not in items and {"HAPT", "PTINT", "REFERENCE"} <= set(items)
    why = dict((a.id, r) for a, r in renderers.availability(mac))["VFRAY"]
    assert why.startswith("needs OpenGL 4.3 (compute shaders") and "4.1" in why and "Apple M2" in why
    monkeypatch.setattr(renderers, "_CONTEXT_STATE", [(mac, None)])
    log = []
    with bpy.context.temp_override(object=spx, active_object=spx):
        panels.draw_volume_panel(_Layout(log), bpy.context)
    labels = [n for kind, n in log if kind == "label"]
    assert any(t.startswith("VF-Ray: needs OpenGL 4.3") for t in labels), labels
    assert any("saved algorithm (VF-Ray) cannot run here" in t for t in labels), labels
    with pytest.raises(ValueError, match="VF-Ray cannot run here: it needs OpenGL 4.3"):
        renderers.render("VFRAY", None, None, None)
    with pytest.raises(RuntimeError, match="VF-Ray cannot run here: it needs OpenGL 4.3"):
        with bpy.context.temp_override(object=spx, active_object=spx):
            bpy.ops.volsample.preview_render()
    assert "VF-Ray cannot run here" in spx.volsample_volume.last_error
    from bl_ext.user_default.volsample.addon import bridge

    np.testing.assert_array_equal(bridge.array_from_image(bpy.data.images[spx.name]), first)
