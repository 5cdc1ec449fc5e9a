"""RPTINT in background Blender through the installed extension (issue 14): the Volume Preview
renders an imported regular grid as a grid (no tetrahedra built), equal to the core renderer with
the camera composed by hand; the clipping box and plane of the panel, live; Render Animation over
a time series of grids; a tetrahedral volume refused with a message, the old image kept."""
from __future__ import annotations

import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from test_volume import (PKG, SIZE, _Layout, _data, _expected_camera, _import, _look_at_camera,  # noqa: E402,F401
                         _render, _write_grid, scene, spx)


def _rptint():
    import importlib

    for sub in ("render.rptint", "volume.io", "volume.transfer_function"):
        importlib.import_module(f"{PKG}.core.{sub}")
    return importlib.import_module(f"{PKG}.core")


def _grid_object(scene, tmp_path):
    dims, spacing, origin = (9, 7, 5), np.array([0.5, 1.0, 2.0]), np.array([1.0, -2.0, 3.0])
    obj = _import(_write_grid(tmp_path, dims, tuple(spacing), tuple(origin)))
    s = obj.volsample_volume
    s.resolution = SIZE
    s.algorithm = "RPTINT"
    far = origin + spacing * (np.array(dims) - 1)
    _look_at_camera(scene, (origin + far) / 2, (far - origin).max() * np.array([1.3, -1.7, 1.1]), lens=35.0)
    return obj


def _expected(obj, **kw):
    core = _rptint()
    s = obj.volsample_volume
    grid = core.volume.io.load_volume(s.filepath, **s.options_dict()).normalized()
    cam = _expected_camera(bpy.context.scene, obj, grid)
    tf = core.volume.transfer_function.TransferFunction.preset("hapt")
    return core.render.rptint.render_rptint(grid, cam, tf, **kw)[0]


def test_rptint_previews_a_grid_without_tetrahedra(scene, tmp_path):
    from bl_ext.user_default.volsample.addon.volume import data_cache, renderers

    assert "RPTINT" in [i[0] for i in renderers.enum_items()]
    assert renderers.ALGORITHMS[-1].id == "RPTINT"  # appended: the saved numbers of the others hold
    obj = _grid_object(scene, tmp_path)
    got = _render(obj)
    assert got[..., 3].max() > 0.05
    np.testing.assert_allclose(got, _expected(obj), rtol=0, atol=1e-6)
    entry = data_cache.entry_for(obj)
    assert not entry._normalized  # no tetrahedra were built for it
    assert "rptint" in entry.session  # the scalar texture is kept for the next frame
    again = _render(obj)
    np.testing.assert_allclose(again, got, rtol=0, atol=0)


def test_clipping_box_and_plane_from_the_panel_live(scene, tmp_path):
    from bl_ext.user_default.volsample.addon import bridge
    from bl_ext.user_default.volsample.addon.volume import live, panels

    obj = _grid_object(scene, tmp_path)
    s = obj.volsample_volume
    log = []
    with bpy.context.temp_override(object=obj, active_object=obj):
        panels.draw_volume_panel(_Layout(log), bpy.context)
    props = {n for kind, n in log if kind == "prop"}
    assert {"clip_box", "clip_min", "clip_max", "clip_plane", "clip_normal", "clip_offset"} <= props
    assert "sort" not in props  # a grid is drawn in its own order
    whole = _render(obj)
    s.clip_box = True
    s.clip_max = (0.5, 1.0, 1.0)
    half = _render(obj)
    np.testing.assert_allclose(half, _expected(obj, clip_box=((0, 0, 0), (0.5, 1, 1))), rtol=0, atol=1e-6)
    assert (half[..., 3] > 0.01).sum() < (whole[..., 3] > 0.01).sum()
    s.clip_box = False
    s.live = True
    s.clip_plane = True
    s.clip_normal = (0.0, 0.0, 2.0)  # normalised by the add-on: removes z > 0.25 (normalised units)
    s.clip_offset = 0.25
    assert obj.name in live._pending
    live.live_step(bpy.context, now=live._pending[obj.name] + live.DEBOUNCE_S + 0.01)
    live = bridge.array_from_image(bpy.data.images[obj.name])
    np.testing.assert_allclose(live, _expected(obj, clip_plane=((0, 0, 1), 0.25)), rtol=0, atol=1e-6)
    assert np.abs(live - whole).max() > 0.05
    s.live = False


def _write_series(tmp_path, steps=3, dims=(8, 6, 7)):
    nx, ny, nz = dims
    z, y, x = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    files = []
    for k in range(steps):
        (tmp_path / f"wave_{k:03d}.raw").write_bytes(
            (100 + 80 * np.sin(0.6 * x + 0.9 * k) * np.cos(0.5 * y - 0.4 * z)).astype("<u1").tobytes())
        f = tmp_path / f"wave_{k:03d}.nhdr"
        f.write_text(f"NRRD0004\ntype: uchar\ndimension: 3\nsizes: {nx} {ny} {nz}\nencoding: raw\n"
                     f"data file: wave_{k:03d}.raw\n")
        files.append(f)
    return files


def test_render_animation_over_a_time_series_of_grids(scene, tmp_path):
    files = _write_series(tmp_path)
    obj = _import(files[0], use_sequence=True)
    s = obj.volsample_volume
    s.resolution, s.algorithm, s.follow_frame = SIZE, "RPTINT", False
    assert s.n_frames == 3
    core = _rptint()
    _look_at_camera(scene, (3.5, 2.5, 3.0), (9.0, -12.0, 7.0), lens=35.0)
    out = tmp_path / "anim" / "frame_"
    with bpy.context.temp_override(object=obj, active_object=obj):
        assert bpy.ops.volsample.preview_render_animation(filepath=str(out)) == {"FINISHED"}
    assert sorted(os.listdir(tmp_path / "anim")) == ["frame_0001.png", "frame_0002.png", "frame_0003.png"]
    # the last frame's image is time step 3, as core renders it with the series' global range
    from bl_ext.user_default.volsample.addon import bridge

    grids = [core.volume.io.load_volume(str(f)) for f in files]
    series = core.volume.model.TimeSeries(mesh=grids[0], scalars=[g.scalars for g in grids])
    grid = series.frame(2).normalized()
    cam = _expected_camera(scene, obj, grid)
    tf = core.volume.transfer_function.TransferFunction.preset("hapt")
    exp, _ = core.render.rptint.render_rptint(grid, cam, tf)
    # the add-on normalises the series itself (rounding-level scalar differences); RPTINT's unfiltered
    # TF (16384 samples) and psi (1024^2) lookups turn those into at most a table step at a pixel
    np.testing.assert_allclose(bridge.array_from_image(bpy.data.images[obj.name]), exp, rtol=0, atol=2e-4)


def test_a_tetrahedral_volume_is_refused_and_the_image_kept(spx):
    s = spx.volsample_volume
    first = _render(spx)
    s.algorithm = "RPTINT"
    with pytest.raises(RuntimeError, match="renders regular grids"):
        with bpy.context.temp_override(object=spx, active_object=spx):
            bpy.ops.volsample.preview_render()
    assert "renders regular grids" in s.last_error
    from bl_ext.user_default.volsample.addon import bridge

    np.testing.assert_allclose(bridge.array_from_image(bpy.data.images[spx.name]), first, rtol=0, atol=0)
