"""The similarity add-on never takes Blender down, and a failure leaves the user's data as it was
(issue 11 section 1, issue 15 "Blender edges").

Scenarios that could crash Blender run in a child process (tests/blender/blender_child.py, which
enables the extension this session installed): hostile meshes through Build Similarity Space (the
operator reports and cancels or succeeds, the mesh is bit-identical afterwards, Blender is still
running), Select Similar in Object Mode on meshes made by ``from_pydata`` (it segfaulted), by a
primitive and by the OBJ importer, and dual-space folders that cannot be written.  The rest runs
in this process: an unexpected exception from core, the memory cache on unregister, edits in a
row, the build's undo step, the preferences' cache folder.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = Path(__file__).resolve().parents[2]
CHILD = Path(__file__).with_name("blender_child.py")
PKG = "bl_ext.user_default.volsample"


def _child(extension, *args, timeout=600):
    """Run a child scenario; returns {stage: result} (asserts a normal exit and 'alive')."""
    res = subprocess.run([sys.executable, str(CHILD), *map(str, args)], cwd=ROOT,
                         capture_output=True, text=True, timeout=timeout, env=dict(os.environ))
    results = {}
    for line in res.stdout.splitlines():
        if line.startswith("RESULT "):
            item = json.loads(line[7:])
            results[item.pop("stage")] = item
    assert res.returncode == 0, f"child exited {res.returncode}\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    assert results.get("alive", {}).get("ok") or "import" in results, (res.stdout[-3000:], res.stderr[-3000:])
    results["console"] = res.stdout.splitlines()
    return results


# ------------------------------------------------------------------------ hostile meshes
#: A representative part of tests/core/hostile_meshes.py (each case costs a Blender start):
#: Blender's importers for the files, from_pydata for what no file format brings into Blender.
HOSTILE = ["sheet_j50_bumps", "sheet_fold", "sheet_flat_z0", "components_1e-3_1_30", "duplicates",
           "zero_area_faces", "non_manifold_edges", "scale_1e-30", "scale_1e30", "moved_1e8",
           "single_triangle", "quads_ngons", "point_cloud_obj", "stl_count_too_large",
           "ply_tristrips", "pydata:nan"]


@pytest.fixture(scope="module")
def hostile_builds(extension, tmp_path_factory):
    """Every HOSTILE case in its own child, two at a time: {source: results or the exception}."""
    from concurrent.futures import ThreadPoolExecutor

    folder = tmp_path_factory.mktemp("hostile-blender")

    def one(source):
        work = folder / source.replace(":", "_")
        work.mkdir()
        try:
            return source, _child(extension, "build", source, work)
        except AssertionError as exc:  # reported by the case's own test
            return source, exc

    with ThreadPoolExecutor(2) as pool:
        out = dict(pool.map(one, HOSTILE))
    for source, r in out.items():  # the table of the report (pytest -s shows it)
        b = r.get("build", r.get("import")) if isinstance(r, dict) else r
        print(f"hostile {source}: {b}")
    return out


@pytest.mark.parametrize("source", HOSTILE)
def test_hostile_mesh_build_in_blender(hostile_builds, source):
    r = hostile_builds[source]
    if isinstance(r, AssertionError):
        raise r
    if "import" in r:  # Blender's own importer refused the file: nothing of ours ran
        assert not r["import"]["ok"]
        return
    b = r["build"]
    assert b["identical"], b  # the mesh is bit-identical after the build, whatever happened
    if b["result"] == ["FINISHED"]:
        assert b["hash_set"]
    else:
        assert b["result"] in (["CANCELLED"], ["ERROR"]) and not b["hash_set"], b
        assert b["message"], b  # it says why
    if source in ("sheet_j50_bumps", "sheet_fold", "scale_1e-30", "scale_1e30", "duplicates",
                  "quads_ngons"):
        assert b["result"] == ["FINISHED"], b
    if source == "moved_1e8" and b["result"] != ["FINISHED"]:  # float32 in Blender: collapsed
        assert "from the origin" in b["message"], b
    if source == "pydata:nan":
        assert b["result"] != ["FINISHED"] and "non-finite" in b["message"], b


def test_select_similar_object_mode_on_every_kind_of_mesh(extension, tmp_path):
    r = _child(extension, "select", tmp_path)["select"]
    for kind in ("pydata", "primitive", "import"):
        s = r[kind]
        assert s["result"] == ["FINISHED"], (kind, s)
        assert s["exemplar"] and s["selected"] == 4, (kind, s)  # the exemplar and 3 regions
        assert s["edges_consistent"] and s["edit_mode_same"], (kind, s)


@pytest.mark.parametrize("kind", ["file-sidecar", "file-cache", "refused-sidecar", "refused-cache"])
def test_unwritable_space_folder(extension, tmp_path, kind):
    """Issue 15: the build raised an uncaught PermissionError and background Blender segfaulted,
    while the space was stored and the hash set.  Now: the build succeeds with a warning, the
    space is usable from memory, the panel's storage_error says why, saving twice works (one
    console line), and Blender keeps running."""
    r = _child(extension, "storage", kind, tmp_path)
    s = r["storage"]
    said = [line for line in r["console"] if line.startswith("VolSample: ")]
    assert len(said) == 1 and "kept in memory" in said[0], said  # two saves, one line
    assert s["result"] == ["FINISHED"] and s["hash_set"] and s["usable"], s
    assert s["select"] == ["FINISHED"], s
    assert "cannot write the similarity space" in s["build_error"], s
    assert s["save_error"] and s["saves"] == [["FINISHED"], ["FINISHED"]], s
    if kind.startswith("file"):
        assert "a file is in the way" in s["build_error"], s
    else:
        assert "Permission denied" in s["build_error"], s


# ------------------------------------------------------------------------ in this process
def _sphere_object(name="Robust", subdivisions=3):
    import trimesh

    from bl_ext.user_default.volsample.addon import bridge

    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    obj = bpy.data.objects.new(name, bridge.mesh_from_arrays(name, s.vertices, s.faces))
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    return obj


def _positions(obj):
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def _select_only(obj, index):
    from bl_ext.user_default.volsample.addon import bridge

    sel = np.zeros(len(obj.data.vertices), bool)
    sel[index] = True
    bridge.set_vertex_selection(obj.data, sel)


def _refused(op, **kwargs):
    try:
        return op(**kwargs) == {"CANCELLED"}
    except RuntimeError as exc:
        return "Error" in str(exc)


def test_unexpected_core_error_is_a_report_and_leaves_the_mesh(clean_scene, monkeypatch):
    """Any exception type from core (here one no handler names) becomes a report and a cancelled
    operator; positions, selection, UV maps and attributes are bit-identical afterwards."""
    import importlib

    from bl_ext.user_default.volsample.core.sample import detail, query

    obj = _sphere_object()
    assert bpy.ops.volsample.similarity_build(radius_percent=8.0) == {"FINISHED"}
    _select_only(obj, 0)
    obj.data.uv_layers.new(name="UVMap")
    before = {a.name: len(a.data) for a in obj.data.attributes}
    pos = _positions(obj).copy()

    class Surprise(Exception):
        pass

    def boom(*args, **kwargs):
        raise Surprise("injected")

    monkeypatch.setattr(query, "similar_regions", boom)
    monkeypatch.setattr(detail, "propagate_crater", boom)
    calls = [(bpy.ops.volsample.select_similar, {}), (bpy.ops.volsample.crater, {}),
             (bpy.ops.volsample.propagate_uv, dict(source="MVC", target_map="New")),
             (bpy.ops.volsample.similarity_show, {})]
    monkeypatch.setattr(query, "dual_distances", boom)
    for op, kwargs in calls:
        with pytest.raises(RuntimeError, match="Unexpected Surprise"):
            op(**kwargs)
        np.testing.assert_array_equal(_positions(obj), pos)
        assert {a.name: len(a.data) for a in obj.data.attributes} == before
        assert [l.name for l in obj.data.uv_layers] == ["UVMap"]
    # in edit mode too: the operator stays in edit mode, nothing written
    bpy.ops.object.mode_set(mode="EDIT")
    with pytest.raises(RuntimeError, match="Unexpected Surprise"):
        bpy.ops.volsample.crater()
    assert obj.mode == "EDIT"
    np.testing.assert_array_equal(_positions(obj), pos)
    bpy.ops.object.mode_set(mode="OBJECT")
    importlib.import_module(f"{PKG}.addon.similarity.cache").forget()


def test_memory_cache_released_on_unregister(clean_scene, extension):
    from bl_ext.user_default.volsample.addon.similarity import cache

    _sphere_object()
    assert bpy.ops.volsample.similarity_build(radius_percent=8.0) == {"FINISHED"}
    assert len(cache._memory) >= 1
    extension.unregister()
    try:
        assert len(cache._memory) == 0
    finally:
        extension.register()


def test_edits_in_a_row_without_a_rebuild(clean_scene):
    """Crater, Edit Begin, the artist's edit, Propagate Edit, Crater again: no rebuild and no
    'no up-to-date space'; a foreign edit afterwards still makes the space stale."""
    from bl_ext.user_default.volsample.addon.similarity import cache

    obj = _sphere_object(subdivisions=4)
    assert bpy.ops.volsample.similarity_build(radius_percent=5.0) == {"FINISHED"}
    built = obj.volsample_similarity.mesh_hash
    _select_only(obj, 0)
    p0 = _positions(obj).copy()
    assert bpy.ops.volsample.crater(k=3, depth=-0.3) == {"FINISHED"}
    p1 = _positions(obj).copy()
    assert not np.array_equal(p1, p0)
    props = obj.volsample_similarity
    assert props.mesh_hash != built and cache.check(obj) == "ready"
    # Edit Begin finds an up-to-date space (INFO, not the 'build it before editing' warning)
    assert bpy.ops.volsample.edit_begin() == {"FINISHED"}
    assert cache.lookup(obj, cache.MeshState(obj).hash) is not None
    # the artist's edit of the exemplar (vertex 0 pulled out), then Propagate Edit
    p2 = p1.copy()
    p2[0] *= 1.05
    obj.data.vertices.foreach_set("co", p2.ravel())
    obj.data.update()
    _select_only(obj, 0)
    assert bpy.ops.volsample.propagate_edit(k=3) == {"FINISHED"}
    p3 = _positions(obj).copy()
    assert np.count_nonzero(np.any(p3 != p2, axis=1)) >= 3  # the targets followed
    # a second crater straight away
    _select_only(obj, 0)
    assert bpy.ops.volsample.crater(k=3, depth=0.1) == {"FINISHED"}
    assert cache.check(obj) == "ready"
    # a foreign edit: stale, refused, nothing written
    p4 = _positions(obj).copy()
    p4[100] += 0.01
    obj.data.vertices.foreach_set("co", p4.ravel())
    obj.data.update()
    _select_only(obj, 0)
    assert _refused(bpy.ops.volsample.crater)
    np.testing.assert_array_equal(_positions(obj), p4)
    assert cache.check(obj) == "stale"
    cache.forget()


def test_build_is_one_undo_step(clean_scene):
    obj = _sphere_object()
    bpy.ops.ed.undo_push(message="sphere made")
    pos = _positions(obj).copy()
    assert bpy.ops.volsample.similarity_build("EXEC_DEFAULT", True, radius_percent=8.0) == {"FINISHED"}
    assert bpy.data.objects["Robust"].volsample_similarity.mesh_hash
    assert bpy.ops.ed.undo() == {"FINISHED"}
    obj = bpy.data.objects["Robust"]
    assert obj.volsample_similarity.mesh_hash == ""
    np.testing.assert_array_equal(_positions(obj), pos)
    assert bpy.ops.ed.redo() == {"FINISHED"}
    assert bpy.data.objects["Robust"].volsample_similarity.mesh_hash


def test_spaces_in_the_cache_folder_and_preferences_draw_creates_nothing(clean_scene, tmp_path):
    """Default storage: the cache folder (written at build time, unsaved .blend, found again by
    the geometry); the preference's draw shows the folder without creating it."""
    from bl_ext.user_default.volsample.addon import preferences
    from bl_ext.user_default.volsample.addon.similarity import cache

    bpy.ops.wm.read_homefile(use_empty=True)  # an unsaved file, whatever ran before
    cache.forget()
    prefs = bpy.context.preferences.addons[PKG].preferences
    assert prefs.similarity_storage == "CACHE"
    folder = tmp_path / "not-yet"
    prefs.cache_directory = str(folder)
    try:
        class Layout:
            use_property_split = False

            def prop(self, *args, **kwargs):
                pass

            def label(self, **kwargs):
                self.text = kwargs.get("text")

        fake = type("Prefs", (), {"layout": Layout()})()
        preferences.VOLSAMPLE_AddonPreferences.draw(fake, bpy.context)
        assert str(folder) in fake.layout.text and not folder.exists()  # drawn, not created
        obj = _sphere_object()
        assert bpy.data.filepath == ""
        assert bpy.ops.volsample.similarity_build(radius_percent=8.0) == {"FINISHED"}
        files = list((folder / "similarity").glob("*.npz"))
        assert len(files) == 1 and obj.volsample_similarity.sidecar == str(files[0])
        # a new object with the same geometry finds it on disk (memory emptied)
        cache.forget()
        other = _sphere_object("Other")
        assert bpy.ops.volsample.similarity_build(radius_percent=8.0) == {"FINISHED"}
        assert len(cache._memory) == 1 and other.volsample_similarity.sidecar == str(files[0])
    finally:
        prefs.cache_directory = ""
        cache.forget()


def test_sidecar_mode_writes_beside_the_saved_blend(clean_scene, tmp_path):
    from bl_ext.user_default.volsample.addon.similarity import cache

    bpy.ops.wm.read_homefile(use_empty=True)  # an unsaved file, whatever ran before
    cache.forget()
    prefs = bpy.context.preferences.addons[PKG].preferences
    prefs.similarity_storage = "SIDECAR"
    try:
        obj = _sphere_object()
        assert bpy.ops.volsample.similarity_build(radius_percent=8.0) == {"FINISHED"}
        assert obj.volsample_similarity.sidecar == ""  # unsaved .blend: on the first save
        blend = tmp_path / "scene.blend"
        assert bpy.ops.wm.save_as_mainfile(filepath=str(blend)) == {"FINISHED"}
        files = list((tmp_path / "scene.volsample").glob("*.npz"))
        assert len(files) == 1
        assert cache.sidecar_path(bpy.data.objects["Robust"]) == str(files[0])
        cache.forget()
        assert bpy.ops.wm.open_mainfile(filepath=str(blend)) == {"FINISHED"}
        obj = bpy.data.objects["Robust"]
        assert cache.lookup(obj, cache.MeshState(obj).hash) is not None
    finally:
        prefs.similarity_storage = "CACHE"
        cache.forget()
        bpy.ops.wm.read_homefile(use_empty=True)  # leave no saved file open for later tests
