"""Scenarios that could crash Blender, run in a child process (tests/blender/test_similarity_robust.py).

The child imports bpy, enables the extension the test session installed (its files are in the
sandboxed user folder both processes share), runs one scenario and prints one JSON line per
result.  A native crash ends the child, not the test run; the parent asserts the child exited
normally.

    python tests/blender/blender_child.py SCENARIO [ARGS...]

Scenarios:
* ``build MESH_FILE|generated:NAME``: the mesh imported with Blender's own importer (or made
  with ``Mesh.from_pydata`` from tests/core/hostile_meshes.py), then Build Similarity Space; prints
  the operator's result and message, and whether the mesh is bit-identical afterwards;
* ``select``: Select Similar Regions in Object Mode on meshes made by ``from_pydata``, by a
  primitive operator and by the OBJ importer; prints the selection;
* ``storage KIND FOLDER``: a build and a save where the dual space cannot be written (a file
  where the folder should be, or writes refused), in both storage modes.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import bpy  # noqa: E402  (first: before anything that loads native libraries)
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
MODULE = "bl_ext.user_default.volsample"
sys.path.insert(0, str(ROOT / "tests" / "core"))


def emit(**kw):
    print("RESULT " + json.dumps(kw), flush=True)


def enable():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.preferences.addon_enable(module=MODULE)
    assert MODULE in bpy.context.preferences.addons.keys()


def snapshot(mesh):
    """Every attribute of the mesh as bytes (positions, topology, selection, UVs, colours...)."""
    out = {}
    for attr in mesh.attributes:
        n = len(attr.data)
        if attr.data_type in ("FLOAT_VECTOR",):
            a = np.empty(n * 3, np.float32)
            attr.data.foreach_get("vector", a)
        elif attr.data_type in ("FLOAT2",):
            a = np.empty(n * 2, np.float32)
            attr.data.foreach_get("vector", a)
        elif attr.data_type in ("FLOAT_COLOR", "BYTE_COLOR"):
            a = np.empty(n * 4, np.float32)
            attr.data.foreach_get("color", a)
        elif attr.data_type == "INT32_2D":
            a = np.empty(n * 2, np.int32)
            attr.data.foreach_get("value", a)
        elif attr.data_type in ("FLOAT", "INT", "BOOLEAN", "INT8"):
            a = np.empty(n, {"FLOAT": np.float32, "INT": np.int32, "BOOLEAN": bool,
                             "INT8": np.int8}[attr.data_type])
            attr.data.foreach_get("value", a)
        else:
            continue
        out[(attr.name, attr.domain, attr.data_type)] = a.tobytes()
    out["counts"] = (len(mesh.vertices), len(mesh.edges), len(mesh.polygons), len(mesh.loops))
    return out


def _generated(name):
    from hostile_meshes import corpus

    for case, ext, _, write in corpus():
        if case == name:
            return case, ext, write
    raise KeyError(name)


def make_object(source, folder):
    """Import a mesh file with Blender's importer, or make a generated case with from_pydata."""
    if source.startswith("pydata:"):
        from hostile_meshes import sheet, icosphere

        kind = source.split(":", 1)[1]
        if kind == "nan":
            v, f = icosphere(3)
            v = v.copy()
            v[7] = np.nan
        elif kind == "sheet":
            v, f = sheet(48, jitter=0.5, bumps=True, seed=1)
        else:
            v, f = icosphere(3)
        mesh = bpy.data.meshes.new(kind)
        mesh.from_pydata(v.tolist(), [], f.tolist())
        mesh.update()
        obj = bpy.data.objects.new(kind, mesh)
        bpy.context.scene.collection.objects.link(obj)
    else:
        if source == "file:sphere":  # an ordinary mesh through the OBJ importer
            from hostile_meshes import icosphere, write_obj

            ext, path = ".obj", os.path.join(folder, "sphere.obj")
            write_obj(path, *icosphere(3))
        else:
            name, ext, write = _generated(source)
            path = os.path.join(folder, name + ext)
            write(path)
        before = set(bpy.data.objects)
        importer = {".obj": bpy.ops.wm.obj_import, ".ply": bpy.ops.wm.ply_import,
                    ".stl": bpy.ops.wm.stl_import}[ext]
        try:
            importer(filepath=path)
        except RuntimeError as exc:
            emit(stage="import", ok=False, message=str(exc).strip().splitlines()[-1][:300])
            return None
        new = [o for o in bpy.data.objects if o not in before and o.type == "MESH"]
        if not new:
            emit(stage="import", ok=False, message="the importer made no mesh object")
            return None
        obj = new[0]
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    return obj


def scenario_build(source, folder):
    enable()
    obj = make_object(source, folder)
    if obj is None:
        return
    before = snapshot(obj.data)
    try:
        result = sorted(bpy.ops.volsample.similarity_build())
        message = ""
    except RuntimeError as exc:  # an ERROR report, or poll() refused (e.g. no faces)
        result, message = ["ERROR"], str(exc).strip().splitlines()[-1][:300]
    props = obj.volsample_similarity
    emit(stage="build", result=result, message=message, hash_set=bool(props.mesh_hash),
         vertices=len(obj.data.vertices), identical=snapshot(obj.data) == before)
    emit(stage="alive", ok=True)


def scenario_select(folder):
    enable()
    from bl_ext.user_default.volsample.addon import bridge

    out = {}
    for kind in ("pydata", "primitive", "import"):
        for o in list(bpy.data.objects):
            bpy.data.objects.remove(o)
        if kind == "pydata":
            obj = make_object("pydata:sphere", folder)
        elif kind == "primitive":
            bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3)
            obj = bpy.context.active_object
        else:
            obj = make_object("file:sphere", folder)
        assert bpy.ops.volsample.similarity_build(radius_percent=8.0) == {"FINISHED"}
        mesh = obj.data
        sel = np.zeros(len(mesh.vertices), bool)
        sel[0] = True
        bridge.set_vertex_selection(mesh, sel)  # the exemplar, in Object Mode
        res = sorted(bpy.ops.volsample.select_similar(match="K", k=3, select="CENTRES", extend=True))
        got = bridge.vertex_selection(mesh)
        ev = np.empty(len(mesh.edges) * 2, np.int32)
        mesh.edges.foreach_get("vertices", ev)
        edge_sel = np.empty(len(mesh.edges), bool)
        mesh.edges.foreach_get("select", edge_sel)
        expected_edges = got[ev.reshape(-1, 2)].all(axis=1)
        # Edit Mode sees the same selection
        bpy.ops.object.mode_set(mode="EDIT")
        import bmesh

        bm = bmesh.from_edit_mesh(mesh)
        edit_sel = np.array([v.select for v in bm.verts])
        bpy.ops.object.mode_set(mode="OBJECT")
        out[kind] = dict(result=res, selected=int(got.sum()), exemplar=bool(got[0]),
                         edges_consistent=bool(np.array_equal(edge_sel, expected_edges)),
                         edit_mode_same=bool(np.array_equal(edit_sel, got)))
    emit(stage="select", **out)
    emit(stage="alive", ok=True)


def scenario_storage(kind, folder):
    """kind: file-sidecar | file-cache | refused-sidecar | refused-cache."""
    enable()
    how, mode = kind.split("-")
    prefs = bpy.context.preferences.addons[MODULE].preferences
    prefs.similarity_storage = "SIDECAR" if mode == "sidecar" else "CACHE"
    cache_dir = os.path.join(folder, "cache")
    prefs.cache_directory = cache_dir
    blend = os.path.join(folder, "project", "scene.blend")
    os.makedirs(os.path.dirname(blend), exist_ok=True)
    assert bpy.ops.wm.save_as_mainfile(filepath=blend) == {"FINISHED"}
    in_the_way = (os.path.join(os.path.dirname(blend), "scene.volsample") if mode == "sidecar"
                  else os.path.join(cache_dir, "similarity"))
    if how == "file":
        os.makedirs(os.path.dirname(in_the_way), exist_ok=True)
        with open(in_the_way, "w") as fh:
            fh.write("not a folder")
    else:  # writes refused (a read-only folder; the tests run as root, where chmod does not bite)
        from bl_ext.user_default.volsample.core.sample import dual_space

        def refuse(self, path):
            raise PermissionError(13, "Permission denied", str(path))

        dual_space.DualSpace.save = refuse
    obj = make_object("pydata:sphere", folder)
    messages = []
    try:
        result = sorted(bpy.ops.volsample.similarity_build())
    except RuntimeError as exc:
        result = ["ERROR"]
        messages.append(str(exc))
    props = obj.volsample_similarity
    from bl_ext.user_default.volsample.addon.similarity import cache

    usable = cache.lookup(obj, cache.MeshState(obj).hash) is not None
    bridge_sel = np.zeros(len(obj.data.vertices), bool)
    bridge_sel[0] = True
    from bl_ext.user_default.volsample.addon import bridge

    bridge.set_vertex_selection(obj.data, bridge_sel)
    select = sorted(bpy.ops.volsample.select_similar(match="K", k=2))
    build_error = props.storage_error
    saves = []
    for _ in range(2):
        saves.append(sorted(bpy.ops.wm.save_mainfile()))
    emit(stage="storage", result=result, hash_set=bool(props.mesh_hash), usable=usable,
         select=select, build_error=build_error, save_error=props.storage_error, saves=saves,
         messages=messages)
    emit(stage="alive", ok=True)


if __name__ == "__main__":
    scenario, *args = sys.argv[1:]
    if scenario == "build":
        scenario_build(args[0], args[1])
    elif scenario == "select":
        scenario_select(args[0])
    elif scenario == "storage":
        scenario_storage(args[0], args[1])
    else:
        raise SystemExit(f"unknown scenario {scenario}")
