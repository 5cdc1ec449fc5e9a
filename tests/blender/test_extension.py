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


def _ours(fn, package: str) -> bool:
    return (getattr(fn, "__module__", "") or "").startswith(package)


def _footprint(package: str) -> dict:
    """Everything of the add-on that Blender holds outside its classes: handler functions per
    bpy.app.handlers list, draw functions appended to menus, keymap items in the add-on keyconfig,
    the live timer, registered FileHandlers, and properties put on Blender's types."""
    from bl_ext.user_default.volsample.addon import MODULES
    from bl_ext.user_default.volsample.addon.volume import live

    handlers = {}
    for name in dir(bpy.app.handlers):
        lst = getattr(bpy.app.handlers, name)
        if isinstance(lst, list):
            handlers[name] = sorted(f.__name__ for f in lst if _ours(f, package))
    menus = {}
    for name in dir(bpy.types):
        cls = getattr(bpy.types, name, None)
        if isinstance(cls, type) and issubclass(cls, bpy.types.Menu):
            funcs = getattr(getattr(cls, "draw", None), "_draw_funcs", None) or ()  # Menu.append
            ours = sorted(f.__name__ for f in funcs if _ours(f, package))
            if ours:
                menus[name] = ours
    keymap_items = []
    kc = bpy.context.window_manager.keyconfigs.addon
    for km in (kc.keymaps if kc is not None else ()):
        for kmi in km.keymap_items:
            if kmi.idname.startswith("volsample.") or (
                    kmi.idname == "wm.call_menu" and kmi.properties.name.startswith("VOLSAMPLE_")):
                keymap_items.append((km.name, kmi.idname))
    file_handlers = sorted(n for n in dir(bpy.types) if n.startswith("VOLSAMPLE_FH_"))
    props = sorted(f"{owner.__name__}.{attr}" for owner, attr, _p in MODULES.declared("PROPERTIES")
                   if attr in owner.bl_rna.properties.keys())
    return {"handlers": handlers, "menus": menus, "keymap_items": sorted(keymap_items),
            "timer": bpy.app.timers.is_registered(live._live_timer), "file_handlers": file_handlers,
            "properties": props}


def _nothing(footprint: dict) -> bool:
    return (not any(footprint["handlers"].values()) and not footprint["menus"]
            and not footprint["keymap_items"] and not footprint["timer"]
            and not footprint["file_handlers"] and not footprint["properties"])


def test_register_unregister_twice_without_leaks(extension):
    """Unregister removes every class, handler, menu entry, keymap item, timer, FileHandler and
    property the add-on put into Blender; register puts back exactly what was there (no
    duplicates), twice in a row."""
    from bl_ext.user_default.volsample import addon
    from bl_ext.user_default.volsample.addon.volume import live

    package = extension.__name__
    live._pending["x"] = 0.0  # a live re-render is pending: its timer runs
    if not bpy.app.timers.is_registered(live._live_timer):  # an earlier test's may still wait
        bpy.app.timers.register(live._live_timer, first_interval=60.0)
    before = _footprint(package)
    assert before["timer"] and before["properties"] and before["menus"]
    assert before["handlers"]["save_pre"] and before["handlers"]["load_post"]
    assert before["handlers"]["frame_change_post"] and before["handlers"]["depsgraph_update_post"]
    if hasattr(bpy.types, "FileHandler"):
        assert before["file_handlers"] == ["VOLSAMPLE_FH_volume"]
    if bpy.context.window_manager.keyconfigs.addon is not None:
        assert len(before["keymap_items"]) == 2
    wm_props_before = set(bpy.types.WindowManager.bl_rna.properties.keys())
    before["timer"] = False  # register starts no timer of its own
    for _ in range(2):
        extension.unregister()
        assert not any(_registered_ids().values())
        left = _footprint(package)
        assert _nothing(left), left
        assert "volsample_gl_status" not in bpy.types.WindowManager.bl_rna.properties.keys()
        extension.register()
        assert all(_registered_ids().values())
        assert _footprint(package) == before
    assert set(bpy.types.WindowManager.bl_rna.properties.keys()) == wm_props_before
    assert addon.MODULE_NAMES  # the module list drives both directions


def _visible_properties():
    """(where, identifier, RNA property) of every property a user can see: those the add-on's
    classes declare (their annotations, mixins included) and those it puts on Blender's types;
    HIDDEN ones are not shown anywhere and are left out."""
    from bl_ext.user_default.volsample.addon import MODULES

    out = []
    for cls in MODULES.classes():
        declared = set()
        for base in cls.__mro__:
            declared |= set(getattr(base, "__annotations__", {}))
        rna = cls.bl_rna
        if issubclass(cls, bpy.types.Operator):  # an operator's properties: its operator type's
            mod, _, op = cls.bl_idname.partition(".")
            rna = getattr(getattr(bpy.ops, mod), op).get_rna_type()
        for ident in sorted(declared):
            prop = rna.properties.get(ident)
            if prop is not None and not prop.is_hidden:
                out.append((cls.__name__, ident, prop))
    for owner, attr, _p in MODULES.declared("PROPERTIES"):
        out.append((owner.__name__, attr, owner.bl_rna.properties[attr]))
    return out


def test_every_visible_property_has_a_description(extension):
    """Tooltips: every visible property (and every item of a fixed enum) says what it does, in
    more than its own name."""
    found = _visible_properties()
    assert len(found) > 60, len(found)
    bad = []
    for where, ident, prop in found:
        text = prop.description.strip()
        if not text or text.rstrip(".").lower() == prop.name.lower():
            bad.append(f"{where}.{ident}")
        if prop.type == "ENUM" and not prop.is_enum_flag:
            bad += [f"{where}.{ident}[{item.identifier}]" for item in prop.enum_items
                    if not item.description.strip()]
    assert not bad, bad


def test_cache_directory_in_scratch(extension):
    from bl_ext.user_default.volsample.addon.preferences import cache_directory
    import os

    path = cache_directory()
    assert os.path.isdir(path)
    assert path.startswith(os.environ["BLENDER_USER_RESOURCES"])


def test_preferences_draw_creates_no_folder(extension, tmp_path, monkeypatch):
    """Drawing the preferences (every redraw) names the cache folder in use but creates nothing."""
    import types

    from bl_ext.user_default.volsample.addon.preferences import VOLSAMPLE_AddonPreferences

    class Layout:
        use_property_split = False

        def __init__(self):
            self.labels = []

        def prop(self, data, name, **kw):
            assert name in VOLSAMPLE_AddonPreferences.bl_rna.properties

        def label(self, text="", **kw):
            self.labels.append(text)

    prefs = bpy.context.preferences.addons[extension.__name__].preferences
    asked = []
    real = bpy.utils.extension_path_user
    monkeypatch.setattr(bpy.utils, "extension_path_user",
                        lambda *a, **k: asked.append(k.get("create")) or real(*a, **{**k, "create": False}))
    folder = tmp_path / "not" / "there"
    try:
        for value in (str(folder), ""):
            prefs.cache_directory = value
            layout = Layout()
            VOLSAMPLE_AddonPreferences.draw(types.SimpleNamespace(layout=layout), bpy.context)
            assert any("In use:" in t for t in layout.labels)
    finally:
        prefs.cache_directory = ""
    assert not (tmp_path / "not").exists()
    assert asked and not any(asked)  # the default folder is only named, never created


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
