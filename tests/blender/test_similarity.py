"""The artist's similarity workflow (issue 7) in background Blender with the installed extension.

Ground truth is geometric and independent of SAMPLE: bumpy-cube.obj carries one bump per cube face;
the bump tips are the strict local maxima of the distance from the centre along the dominant axis
(max |coordinate|) that rise clearly above the face (6 of them)."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
import bmesh  # noqa: E402

MESH = str(Path(__file__).resolve().parents[2] / "sample_data" / "bumpy-cube.obj")  # in the repo
EXPECTED_BUMPS = 6
PKG = "bl_ext.user_default.volsample.addon.similarity"


def _positions(mesh):
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64)


def _edges(mesh):
    ev = np.empty(len(mesh.edges) * 2, dtype=np.int32)
    mesh.edges.foreach_get("vertices", ev)
    return ev.reshape(-1, 2)


def bump_tips(mesh):
    """Strict local maxima of max|coord| clearly above the median surface level."""
    v = _positions(mesh)
    h = np.abs(v).max(axis=1)
    e = _edges(mesh)
    nb_max = np.full(len(v), -np.inf)
    np.maximum.at(nb_max, e[:, 0], h[e[:, 1]])
    np.maximum.at(nb_max, e[:, 1], h[e[:, 0]])
    level = np.median(h)
    return np.flatnonzero((h > nb_max) & (h > level + 0.5 * (h.max() - level)))


def _object():
    return bpy.data.objects["bumpy-cube"]


def _edit_select(obj, vertices, active=None):
    """Edit mode with exactly ``vertices`` selected (``active`` the selection history's active)."""
    bpy.context.view_layer.objects.active = obj
    if obj.mode != "EDIT":
        bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    for f in bm.faces:
        f.select = False
    for ed in bm.edges:
        ed.select = False
    for v in bm.verts:
        v.select = False
    bm.select_history.clear()
    for i in vertices:
        bm.verts[int(i)].select = True
    if active is not None:
        bm.select_history.add(bm.verts[int(active)])
    bmesh.update_edit_mesh(obj.data)


def _object_mode():
    if bpy.context.object is not None and bpy.context.object.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")


@pytest.fixture(scope="module")
def bumpy(extension, tmp_path_factory):
    """bumpy-cube imported and its similarity space built once (the operator's synchronous path)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    for coll in (bpy.data.objects, bpy.data.meshes, bpy.data.images):
        for item in list(coll):
            coll.remove(item)
    assert bpy.ops.wm.obj_import(filepath=MESH) == {"FINISHED"}
    obj = _object()
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    assert bpy.ops.volsample.similarity_build() == {"FINISHED"}
    tips = bump_tips(obj.data)
    assert len(tips) == EXPECTED_BUMPS
    # background Blender starts with undo disabled: the first push initialises the undo system
    bpy.ops.ed.undo_push(message="bumpy cube loaded")
    yield {"tips": tips, "positions": _positions(obj.data), "tmp": tmp_path_factory.mktemp("sim")}
    _object_mode()


def _refused(op, **kwargs):
    """The operator reports an error (bpy.ops raises it as RuntimeError) or returns CANCELLED."""
    try:
        return op(**kwargs) == {"CANCELLED"}
    except RuntimeError as exc:
        return "Error" in str(exc)


def _selected(obj):
    obj.update_from_editmode()
    sel = np.empty(len(obj.data.vertices), dtype=bool)
    obj.data.vertices.foreach_get("select", sel)
    return np.flatnonzero(sel)


def test_build_recorded_and_fresh(bumpy):
    import importlib

    cache = importlib.import_module(f"{PKG}.cache")
    obj = _object()
    props = obj.volsample_similarity
    assert props.mesh_hash and props.n_vertices == len(obj.data.vertices)
    assert cache.check(obj) == "ready"
    assert abs(props.radius - 0.025) < 1e-9 and props.grid == 16 and props.order == 8


def test_select_similar_finds_every_bump(bumpy):
    obj = _object()
    tips = bumpy["tips"]
    _edit_select(obj, [tips[0]], active=tips[0])
    assert bpy.ops.volsample.select_similar(match="THRESHOLD", select="CENTRES") == {"FINISHED"}
    sel = _selected(obj)
    pos = bumpy["positions"]
    eps = 0.025 * np.linalg.norm(pos.max(0) - pos.min(0))
    d = np.linalg.norm(pos[sel][:, None] - pos[tips][None], axis=2)
    assert len(sel) == EXPECTED_BUMPS  # the exemplar and the 5 other bumps, nothing else
    assert np.all(d.min(axis=1) < 0.25 * eps)  # each selected centre sits on a bump tip
    assert len(set(d.argmin(axis=1).tolist())) == EXPECTED_BUMPS  # one per bump
    # redo with k: the two most similar regions (plus the exemplar)
    _edit_select(obj, [tips[0]], active=tips[0])
    assert bpy.ops.volsample.select_similar(match="K", k=2, select="CENTRES") == {"FINISHED"}
    assert len(_selected(obj)) == 3
    # whole regions: every vertex near a bump tip, none far away
    _edit_select(obj, [tips[0]], active=tips[0])
    assert bpy.ops.volsample.select_similar(match="THRESHOLD", select="REGIONS") == {"FINISHED"}
    sel = _selected(obj)
    dmin = np.linalg.norm(pos[sel][:, None] - pos[tips][None], axis=2).min(axis=1)
    assert np.all(dmin <= eps * 1.0001) and len(sel) > 10 * EXPECTED_BUMPS


def test_show_similarity_colours_bumps_blue(bumpy):
    obj = _object()
    tips = bumpy["tips"]
    _edit_select(obj, [tips[0]], active=tips[0])
    assert bpy.ops.volsample.similarity_show() == {"FINISHED"}
    _object_mode()
    attr = obj.data.color_attributes.get("VolSample Similarity")
    assert attr is not None and attr.domain == "POINT"
    c = np.empty(len(obj.data.vertices) * 4, dtype=np.float32)
    attr.data.foreach_get("color", c)
    c = c.reshape(-1, 4)
    assert np.all(c[tips, 2] > 0.9) and np.all(c[tips, 0] < 0.1)  # most similar: blue
    assert np.mean(c[:, 0]) > 0.2  # the rest of the ramp is used


def test_propagate_uv_same_on_every_bump_up_to_rotation(bumpy):
    obj = _object()
    tips = bumpy["tips"]
    _edit_select(obj, [tips[0]], active=tips[0])
    layers_before = [l.name for l in obj.data.uv_layers]
    old = {}
    for name in layers_before:
        a = np.empty(len(obj.data.loops) * 2, np.float32)
        obj.data.uv_layers[name].data.foreach_get("uv", a)
        old[name] = a
    probe = obj.data.copy()  # what Blender puts in a new UV map of this mesh
    layer = probe.uv_layers.new(name="probe")
    initial = np.empty(len(probe.loops) * 2, np.float32)
    layer.data.foreach_get("uv", initial)
    initial = initial.reshape(-1, 2)
    bpy.data.meshes.remove(probe)
    assert bpy.ops.volsample.propagate_uv(source="MVC", target_map="Bumps") == {"FINISHED"}
    _object_mode()
    mesh = obj.data
    for name in layers_before:  # other maps untouched
        a = np.empty(len(mesh.loops) * 2, np.float32)
        mesh.uv_layers[name].data.foreach_get("uv", a)
        np.testing.assert_array_equal(a, old[name])
    uv = np.empty(len(mesh.loops) * 2, np.float32)
    mesh.uv_layers["Bumps"].data.foreach_get("uv", uv)
    uv = uv.reshape(-1, 2).astype(np.float64)
    lv = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", lv)
    per_vertex = np.full((len(mesh.vertices), 2), np.nan)
    per_vertex[lv] = uv
    pos = bumpy["positions"]
    eps = 0.025 * np.linalg.norm(pos.max(0) - pos.min(0))
    profiles = []
    for t in tips:
        axis = int(np.argmax(np.abs(pos[t])))
        plane = [a for a in range(3) if a != axis]
        near = np.flatnonzero(np.linalg.norm(pos - pos[t], axis=1) < 0.6 * eps)
        p2 = pos[near][:, plane] - pos[t, plane]
        q = per_vertex[near]
        assert np.all(np.isfinite(q)), "every bump got UVs"
        # UV at the tip: the centre of the disc, the same on every bump
        assert np.allclose(per_vertex[t], [0.5, 0.5], atol=0.03)
        # the map geometry -> UV is the same similarity transform up to rotation/reflection:
        # fit an affine map and compare its singular values (scale) and residual
        A = np.c_[p2, np.ones(len(p2))]
        coef, *_ = np.linalg.lstsq(A, q, rcond=None)
        resid = q - A @ coef
        profiles.append((np.linalg.svd(coef[:2], compute_uv=False), np.sqrt(np.mean(resid ** 2))))
    s0 = profiles[0][0]
    spread = np.ptp(per_vertex[np.isfinite(per_vertex[:, 0])], axis=0).max()
    for s, r in profiles[1:]:
        np.testing.assert_allclose(s, s0, rtol=0.05)
        assert r < 0.05 * spread
    # away from every bump the new map keeps the values Blender gives a new map of this mesh:
    # nothing was written there
    far = np.linalg.norm(pos[:, None] - pos[tips][None], axis=2).min(axis=1) > 1.5 * eps
    far_loops = far[lv]
    assert far_loops.any()
    np.testing.assert_array_equal(uv[far_loops], initial[far_loops])


def test_propagate_edit_moves_every_bump_and_undo_restores(bumpy):
    obj = _object()
    tips = bumpy["tips"]
    pos0 = _positions(obj.data)
    eps = 0.025 * np.linalg.norm(pos0.max(0) - pos0.min(0))
    _object_mode()
    assert bpy.ops.volsample.edit_begin() == {"FINISHED"}
    # the artist pulls the exemplar bump outwards (smooth falloff)
    axis = int(np.argmax(np.abs(pos0[tips[0]])))
    normal = np.zeros(3)
    normal[axis] = np.sign(pos0[tips[0], axis])
    lift = 0.2 * eps
    d = np.linalg.norm(pos0 - pos0[tips[0]], axis=1)
    w = np.clip(1 - (d / (0.7 * eps)) ** 2, 0, None) ** 2
    edited = (pos0 + w[:, None] * lift * normal).astype(np.float32)
    obj.data.vertices.foreach_set("co", edited.ravel())
    obj.data.update()
    edited = edited.astype(np.float64)
    bpy.ops.ed.undo_push(message="manual exemplar edit")
    _edit_select(obj, [tips[0]], active=tips[0])  # the exemplar tip selected and active
    _object_mode()  # (object mode: see the undo note in the report)
    bpy.ops.ed.undo_push(message="exemplar selected")
    assert bpy.ops.volsample.propagate_edit(output="DIRECT") == {"FINISHED"}
    obj.update_from_editmode()
    after = _positions(obj.data)
    for t in tips[1:]:
        ax = int(np.argmax(np.abs(pos0[t])))
        outward = np.sign(pos0[t, ax])
        moved = (after[t, ax] - pos0[t, ax]) * outward
        assert abs(moved - lift) < 0.1 * lift, (t, moved, lift)
    np.testing.assert_array_equal(after[tips[0]], edited[tips[0]])
    far = np.linalg.norm(pos0[:, None] - pos0[tips][None], axis=2).min(axis=1) > 1.01 * eps
    np.testing.assert_array_equal(after[far], pos0[far])
    # Ctrl+Z: back to the state before Propagate Edit, exactly
    assert bpy.ops.ed.undo() == {"FINISHED"}
    obj = _object()
    obj.update_from_editmode()
    np.testing.assert_array_equal(_positions(obj.data), edited)
    # put the cube back for the next tests (the manual edit is the test's, not an operator's)
    _object_mode()
    obj.data.vertices.foreach_set("co", pos0.astype(np.float32).ravel())
    obj.data.update()


def test_failures_leave_the_mesh_unchanged(bumpy):
    obj = _object()
    tips = bumpy["tips"]
    _object_mode()
    pos0 = _positions(obj.data)
    n_uv = len(obj.data.uv_layers)
    # empty selection: reported, nothing written
    _edit_select(obj, [])
    assert _refused(bpy.ops.volsample.propagate_uv, source="MVC", target_map="Nope")
    assert _refused(bpy.ops.volsample.crater)
    obj.update_from_editmode()
    assert len(obj.data.uv_layers) == n_uv and "Nope" not in obj.data.uv_layers
    np.testing.assert_array_equal(_positions(obj.data), pos0)
    # stale space: the mesh moved after the build
    _object_mode()
    moved = pos0.copy()
    moved[tips[1]] += 0.01
    moved = moved.astype(np.float32).astype(np.float64)
    obj.data.vertices.foreach_set("co", moved.astype(np.float32).ravel())
    obj.data.update()
    _edit_select(obj, [tips[0]], active=tips[0])
    assert _refused(bpy.ops.volsample.crater)
    assert _refused(bpy.ops.volsample.select_similar)
    obj.update_from_editmode()
    np.testing.assert_array_equal(_positions(obj.data), moved)
    # restoring the geometry makes the cached space valid again (the cache is keyed by hash)
    _object_mode()
    obj.data.vertices.foreach_set("co", pos0.astype(np.float32).ravel())
    obj.data.update()
    _edit_select(obj, [tips[0]], active=tips[0])
    assert bpy.ops.volsample.crater(depth=-0.3) == {"FINISHED"}
    obj.update_from_editmode()
    after = _positions(obj.data)
    for t in tips:  # every bump tip dug in along its inward normal
        ax = int(np.argmax(np.abs(pos0[t])))
        assert (after[t, ax] - pos0[t, ax]) * np.sign(pos0[t, ax]) < 0
    assert bpy.ops.ed.undo() == {"FINISHED"}
    _object().update_from_editmode()
    np.testing.assert_array_equal(_positions(_object().data), pos0)


def test_cancelled_build_leaves_no_partial_state(bumpy):
    import importlib
    import time

    build_op = importlib.import_module(f"{PKG}.build_op")
    cache = importlib.import_module(f"{PKG}.cache")
    _object_mode()
    obj = _object()
    before = {k: getattr(obj.volsample_similarity, k)
              for k in ("mesh_hash", "sidecar", "radius", "grid", "order", "n_vertices")}
    memory_before = dict(cache._memory)
    state = cache.MeshState(obj)
    # a different radius: a new space would have a new entry if anything were stored
    job = build_op.BuildJob(state.vertices, state.triangles, 0.03, 16, 8, name=obj.name).start()
    deadline = time.time() + 60
    while job.running and job.fraction < 0.1 and time.time() < deadline:
        time.sleep(0.01)
    job.cancel()
    assert job.wait(60) == "cancelled"
    messages = []
    assert build_op.finish(obj, job, lambda kind, msg: messages.append((kind, msg))) == {"CANCELLED"}
    assert messages and "WARNING" in messages[0][0]
    after = {k: getattr(obj.volsample_similarity, k) for k in before}
    assert after == before and dict(cache._memory) == memory_before and job.space is None


def test_cache_survives_save_and_reload(bumpy):
    import importlib

    cache = importlib.import_module(f"{PKG}.cache")
    _object_mode()
    blend = str(bumpy["tmp"] / "similarity.blend")
    assert bpy.ops.wm.save_as_mainfile(filepath=blend) == {"FINISHED"}
    sidecar = cache.sidecar_path(_object())
    assert sidecar and os.path.isfile(sidecar)
    cache.forget()
    assert bpy.ops.wm.open_mainfile(filepath=blend) == {"FINISHED"}
    obj = _object()
    assert obj.volsample_similarity.mesh_hash
    tips = bump_tips(obj.data)
    _edit_select(obj, [tips[0]], active=tips[0])
    assert bpy.ops.volsample.select_similar(match="THRESHOLD", select="CENTRES") == {"FINISHED"}
    assert len(_selected(obj)) == EXPECTED_BUMPS
    assert len(cache._memory) == 1  # loaded from the sidecar, not rebuilt


def test_cache_keeps_spaces_of_different_settings_apart(extension, tmp_path):
    """Two builds of one mesh with different region sizes are two spaces, in memory and in the
    sidecar: the object gets back the one its recorded settings describe."""
    from bl_ext.user_default.volsample.addon.similarity import cache
    from bl_ext.user_default.volsample.core.sample.dual_space import DualSpace

    import trimesh

    from bl_ext.user_default.volsample.addon import bridge

    sphere = trimesh.creation.icosphere(subdivisions=3)
    obj = bpy.data.objects.new("Icosphere", bridge.mesh_from_arrays("Icosphere", sphere.vertices, sphere.faces))
    bpy.context.scene.collection.objects.link(obj)
    state = cache.MeshState(obj)
    small = DualSpace.build(state.vertices, state.triangles, radius=0.05)
    large = DualSpace.build(state.vertices, state.triangles, radius=0.1)
    cache.store(obj, small)
    cache.store(obj, large)
    assert cache.lookup(obj, state.hash) is large
    obj.volsample_similarity.radius = 0.05
    assert cache.lookup(obj, state.hash) is small
    blend = str(tmp_path / "two.blend")  # spaces go into the cache folder (nothing is saved here)
    obj.volsample_similarity.radius = 0.1
    path_large = cache.write_space(obj, blend)
    obj.volsample_similarity.radius = 0.05
    path_small = cache.write_space(obj, blend)
    assert os.path.isfile(path_large) and os.path.isfile(path_small) and path_small != path_large
    cache.forget()
    obj.volsample_similarity.sidecar = path_small
    assert cache.lookup(obj, state.hash).radius == pytest.approx(0.05)
    obj.volsample_similarity.radius = 0.1
    # the recorded file is the small space's: the large one is found in the cache folder by key
    assert cache.lookup(obj, state.hash).radius == pytest.approx(0.1)
    obj.volsample_similarity.sidecar = path_large
    assert cache.lookup(obj, state.hash).radius == pytest.approx(0.1)
    cache.forget()
    mesh = obj.data
    del state
    bpy.data.objects.remove(obj)
    bpy.data.meshes.remove(mesh)


def test_build_sampling_choice(extension):
    """Build Similarity Space's Sampling: Surface Samples and Per Vertex build the space that way
    (the report says which); asking for the other sampling rebuilds instead of reusing the
    recorded space, Automatic reuses whichever is there."""
    from bl_ext.user_default.volsample.addon import bridge
    from bl_ext.user_default.volsample.addon.similarity import cache

    import trimesh

    _object_mode()
    sphere = trimesh.creation.icosphere(subdivisions=3)
    obj = bpy.data.objects.new("SamplingSphere", bridge.mesh_from_arrays("SamplingSphere", sphere.vertices,
                                                                      sphere.faces))
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    try:
        digest = cache.MeshState(obj).hash
        for sampling in ("SURFACE", "VERTEX", "SURFACE"):
            assert bpy.ops.volsample.similarity_build(radius_percent=8.0, sampling=sampling) == {"FINISHED"}
            space = cache.lookup(obj, digest)
            assert space.sampling == sampling.lower()
        assert bpy.ops.volsample.similarity_build(radius_percent=8.0, sampling="AUTO") == {"FINISHED"}
        assert cache.lookup(obj, digest) is space  # reused, not rebuilt
        assert cache.find(digest, 0.08, 16, 8, "vertex") is None
        assert cache.find(digest, 0.08, 16, 8, "surface") is space
    finally:
        cache.forget()
        mesh = obj.data
        bpy.data.objects.remove(obj)
        bpy.data.meshes.remove(mesh)
