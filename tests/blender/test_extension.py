"""The installed extension: registration, preferences, the bpy<->numpy bridge, GL + image bridge."""
from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")


def _registered_ids():
    """Registration state of every class the add-on defines (each module's CLASSES)."""
    import importlib

    from bl_ext.user_default.volsample import addon

    state = {}
    for name in addon.MODULE_NAMES:
        mod = importlib.import_module(f"{addon.__name__}.{name}")
        for cls in getattr(mod, "CLASSES", ()):
            state[cls.__name__] = bool(cls.is_registered)
    assert state, "the add-on defines no classes"
    return state


def test_installed_and_enabled(extension):
    assert extension.__name__ == "bl_ext.user_default.volsample"
    assert all(_registered_ids().values())
    prefs = bpy.context.preferences.addons[extension.__name__].preferences
    assert prefs.render_resolution == 512


def test_register_unregister_twice_without_leaks(extension):
    from bl_ext.user_default.volsample import addon

    wm_props_before = set(bpy.types.WindowManager.bl_rna.properties.keys())
    for _ in range(2):
        extension.unregister()
        assert not any(_registered_ids().values())
        assert "volsample_gl_status" not in bpy.types.WindowManager.bl_rna.properties.keys()
        extension.register()
        assert all(_registered_ids().values())
    assert set(bpy.types.WindowManager.bl_rna.properties.keys()) == wm_props_before
    assert addon.MODULE_NAMES  # the module list drives both directions


def test_cache_directory_in_scratch(extension):
    from bl_ext.user_default.volsample.addon.preferences import cache_directory
    import os

    path = cache_directory()
    assert os.path.isdir(path)
    assert path.startswith(os.environ["BLENDER_USER_RESOURCES"])


def _grid_mesh(bridge, n=12):
    rng = np.random.default_rng(0)
    xs, ys = np.meshgrid(np.arange(n), np.arange(n))
    verts = np.stack([xs.ravel(), ys.ravel(), rng.normal(size=n * n)], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    quads = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], axis=-1).reshape(-1, 4)
    return verts, quads, bridge.mesh_from_arrays("bridge_test", verts, quads)


def test_bridge_round_trips_exactly(clean_scene):
    from bl_ext.user_default.volsample.addon import bridge

    verts, quads, mesh = _grid_mesh(bridge)
    got = bridge.mesh_vertices(mesh)
    np.testing.assert_array_equal(got, verts.astype(np.float32).astype(np.float64))
    tris = bridge.mesh_triangles(mesh)
    assert tris.shape == (2 * len(quads), 3)
    assert set(np.unique(tris)) == set(np.unique(quads))

    new = got + np.float32(0.25)
    bridge.set_mesh_vertices(mesh, new)
    np.testing.assert_array_equal(bridge.mesh_vertices(mesh), new.astype(np.float32))

    sel = np.zeros(len(verts), bool)
    sel[::3] = True
    bridge.set_vertex_selection(mesh, sel)
    np.testing.assert_array_equal(bridge.vertex_selection(mesh), sel)

    rng = np.random.default_rng(1)
    uv = rng.random((len(mesh.loops), 2)).astype(np.float32)
    bridge.set_uv_coordinates(mesh, uv, "test_uv")
    np.testing.assert_array_equal(bridge.uv_coordinates(mesh, "test_uv"), uv)

    col = rng.random((len(verts), 4)).astype(np.float32)
    bridge.set_point_colours(mesh, "test_col", col)
    np.testing.assert_array_equal(bridge.point_colours(mesh, "test_col"), col)
    w = rng.random(len(verts)).astype(np.float32)
    bridge.set_point_floats(mesh, "test_w", w)
    np.testing.assert_array_equal(bridge.point_floats(mesh, "test_w"), w)
    with pytest.raises(ValueError):
        bridge.set_mesh_vertices(mesh, new[:-1])


def test_image_bridge_exact_and_in_place(clean_scene):
    from bl_ext.user_default.volsample.addon import bridge

    rng = np.random.default_rng(2)
    a = rng.random((24, 40, 4)).astype(np.float32) * 3.0  # float data beyond [0, 1] survives
    img = bridge.image_from_array("vs_test", a)
    assert img.colorspace_settings.name == "Non-Color" and img.is_float
    np.testing.assert_array_equal(bridge.array_from_image(img), a)
    b = rng.random((10, 12, 4)).astype(np.float32)
    img2 = bridge.image_from_array("vs_test", b)
    assert img2 == img and tuple(img.size) == (12, 10)
    np.testing.assert_array_equal(bridge.array_from_image(img), b)


def test_gl_triangle_into_image(clean_scene):
    """A known triangle rendered into the float target; pixels match an analytic coverage test,
    and the image bridge puts exactly those pixels into a datablock."""
    from bl_ext.user_default.volsample.core.gpu import RenderTarget, get_context

    ctx = get_context()
    prog = ctx.program(
        vertex_shader="#version 430\nin vec2 p; void main(){ gl_Position = vec4(p, 0, 1); }",
        fragment_shader="#version 430\nout vec4 c; void main(){ c = vec4(0.25, 0.5, 1.5, 1.0); }",
    )
    tri = np.array([[-0.5, -0.5], [0.5, -0.5], [-0.5, 0.5]], dtype="f4")
    vbo = ctx.buffer(tri.tobytes())
    vao = ctx.vertex_array(prog, [(vbo, "2f", "p")])
    w, h = 32, 16
    with RenderTarget(w, h) as target:
        target.use()
        target.clear()
        vao.render()
        px = target.read()
    x = (np.arange(w) + 0.5) / w * 2 - 1
    y = (np.arange(h) + 0.5) / h * 2 - 1
    X, Y = np.meshgrid(x, y)  # row 0 = bottom
    inside = (X > -0.5) & (Y > -0.5) & (X + Y < 0.0)
    edge = np.isclose(X + Y, 0.0, atol=1e-6) | np.isclose(X, -0.5) | np.isclose(Y, -0.5)
    expected = np.where(inside[..., None], np.array([0.25, 0.5, 1.5, 1.0], np.float32), 0.0)
    ok = ~edge
    np.testing.assert_array_equal(px[ok], expected[ok])
    assert px[inside].size > 0

    from bl_ext.user_default.volsample.addon import bridge

    img = bridge.image_from_array("gl_triangle", px)
    np.testing.assert_array_equal(bridge.array_from_image(img), px)
    vao.release(); vbo.release(); prog.release()


def test_gl_check_operator(extension):
    from bl_ext.user_default.volsample.core.gpu import gl_info

    assert bpy.ops.volsample.gl_check() == {"FINISHED"}
    info = gl_info()
    assert bpy.context.window_manager.volsample_gl_status == f"{info['gl_renderer']} | {info['gl_version']}"
