"""Ctrl+Z after the similarity operators in Edit Mode (issue 7: "undo restores the mesh exactly").

Why the other tests leave Edit Mode before undoing: an operator called from Python
(``bpy.ops.x.y(...)``) pushes no undo step unless it is called with the ``undo`` positional argument
(``bpy.ops.x.y("EXEC_DEFAULT", True, ...)``; bpy/ops.py defaults it to False and
``WM_operator_call_py`` then raises ``op_undo_depth`` "so Python never triggers undo"). A click or a
hotkey in the UI always pushes. ``ed.undo()`` loads the step before the last recorded one, and what a script did
after that step was never recorded: it is lost too. Right after entering Edit Mode (one recorded
step), a script's edits plus ``ed.undo()`` land in Object Mode, for Blender's own operators as
much as for ours (first test). Called the way the
UI calls them, the VolSample operators undo exactly one step in Edit Mode, and redo re-applies them.
Expectations are states captured before each operator (exact equality), not snapshots of its output.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
import bmesh  # noqa: E402

MESH = str(Path(__file__).resolve().parents[2] / "sample_data" / "bumpy-cube.obj")  # in the repo
UI = ("EXEC_DEFAULT", True)  # execution context, undo: what a button or hotkey does


def _obj():
    return bpy.data.objects.get("bumpy-cube")


def _positions(obj):
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    co = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def _select_tip(obj):
    """Select the highest vertex (a bump tip) alone, active, in Edit Mode; push the step as the
    UI's click-select would."""
    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    for seq in (bm.faces, bm.edges, bm.verts):
        for e in seq:
            e.select = False
    bm.select_history.clear()
    z = np.array([v.co.z for v in bm.verts])
    tip = bm.verts[int(np.argmax(z))]
    tip.select = True
    bm.select_history.add(tip)
    bmesh.update_edit_mesh(obj.data)
    bpy.ops.ed.undo_push(message="select tip")


@pytest.fixture(scope="module")
def cube_file(extension, tmp_path_factory):
    """bumpy-cube with its similarity space, saved once (the dual space goes to the sidecar)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.wm.obj_import(filepath=MESH) == {"FINISHED"}
    obj = _obj()
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    assert bpy.ops.volsample.similarity_build() == {"FINISHED"}
    path = tmp_path_factory.mktemp("undo") / "cube.blend"
    assert bpy.ops.wm.save_as_mainfile(filepath=str(path)) == {"FINISHED"}
    return path


@pytest.fixture
def cube(cube_file):
    """The saved cube reopened (a fresh undo history), one undo step in Object Mode, then Edit
    Mode entered as the UI does (a second step)."""
    assert bpy.ops.wm.open_mainfile(filepath=str(cube_file)) == {"FINISHED"}
    obj = _obj()
    bpy.context.view_layer.objects.active = obj
    bpy.ops.ed.undo_push(message="opened (object mode)")
    assert bpy.ops.object.mode_set(*UI, mode="EDIT") == {"FINISHED"}
    yield obj
    obj = _obj()
    if obj is not None and obj.mode == "EDIT":
        bpy.ops.object.mode_set(mode="OBJECT")


def test_python_calls_push_no_undo_step_blenders_own_operators_too(cube):
    """The behaviour seen in the other tests, with a built-in edit-mode operator."""
    imported = _positions(cube)
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.transform.translate(value=(1.0, 0.0, 0.0))  # undo=False: no step pushed
    bpy.ops.transform.translate(value=(0.0, 1.0, 0.0))
    bpy.ops.ed.undo()  # nothing recorded after "Toggle Edit Mode": back to the step before it
    obj = _obj()
    assert obj.mode == "OBJECT"
    np.testing.assert_array_equal(_positions(obj), imported)
    # the same, called as the UI calls it: one step back, still in Edit Mode
    bpy.ops.object.mode_set(*UI, mode="EDIT")
    bpy.ops.mesh.select_all(*UI, action="SELECT")
    bpy.ops.transform.translate(*UI, value=(1.0, 0.0, 0.0))
    first = _positions(_obj())
    bpy.ops.transform.translate(*UI, value=(0.0, 1.0, 0.0))
    bpy.ops.ed.undo()
    obj = _obj()
    assert obj.mode == "EDIT"
    np.testing.assert_array_equal(_positions(obj), first)


def test_crater_undo_and_redo_one_step_in_edit_mode(cube):
    _select_tip(cube)
    before = _positions(cube)
    assert bpy.ops.volsample.crater(*UI, depth=-0.3) == {"FINISHED"}
    cratered = _positions(_obj())
    assert not np.array_equal(cratered, before)
    bpy.ops.ed.undo()
    obj = _obj()
    assert obj.mode == "EDIT"
    np.testing.assert_array_equal(_positions(obj), before)
    bpy.ops.ed.redo()
    np.testing.assert_array_equal(_positions(_obj()), cratered)


def test_crater_shape_key_output_undone_in_edit_mode(cube):
    """The shape-key path leaves and re-enters Edit Mode inside the operator."""
    _select_tip(cube)
    before = _positions(cube)
    assert bpy.ops.volsample.crater(*UI, output="SHAPE_KEY") == {"FINISHED"}
    keys = _obj().data.shape_keys
    assert keys is not None and "VolSample Crater" in keys.key_blocks
    bpy.ops.ed.undo()
    obj = _obj()
    assert obj.mode == "EDIT" and obj.data.shape_keys is None
    np.testing.assert_array_equal(_positions(obj), before)


def test_show_similarity_in_edit_mode_is_shown_and_undone(cube):
    _select_tip(cube)
    assert bpy.ops.volsample.similarity_show(*UI) == {"FINISHED"}
    colours = _obj().data.color_attributes
    # the viewport's Attribute colouring shows the active colour attribute: it must be ours
    assert colours.active_color_name == "VolSample Similarity"
    bpy.ops.ed.undo()
    obj = _obj()
    assert obj.mode == "EDIT"
    assert "VolSample Similarity" not in obj.data.color_attributes


def test_propagate_uv_in_edit_mode_undone(cube):
    _select_tip(cube)
    assert bpy.ops.volsample.propagate_uv(*UI, source="MVC", target_map="Bumps") == {"FINISHED"}
    assert "Bumps" in _obj().data.uv_layers
    bpy.ops.ed.undo()
    obj = _obj()
    assert obj.mode == "EDIT" and "Bumps" not in obj.data.uv_layers


def test_propagate_edit_undo_keeps_the_artists_own_edit(cube):
    """Edit Begin, the artist's edit of the exemplar (proportional translate), Propagate Edit:
    the first Ctrl+Z undoes only the propagation, the second the artist's edit."""
    bpy.ops.object.mode_set(*UI, mode="OBJECT")
    assert bpy.ops.volsample.edit_begin(*UI) == {"FINISHED"}
    bpy.ops.object.mode_set(*UI, mode="EDIT")
    obj = _obj()
    _select_tip(obj)
    original = _positions(obj)
    bpy.ops.transform.translate(*UI, value=(0.0, 0.0, 0.4), use_proportional_edit=True,
                                proportional_edit_falloff="SMOOTH", proportional_size=0.6)
    edited = _positions(_obj())
    assert not np.array_equal(edited, original)
    assert bpy.ops.volsample.propagate_edit(*UI) == {"FINISHED"}
    propagated = _positions(_obj())
    assert np.count_nonzero(np.any(propagated != edited, axis=1)) > 0
    bpy.ops.ed.undo()
    np.testing.assert_array_equal(_positions(_obj()), edited)
    bpy.ops.ed.undo()
    obj = _obj()
    assert obj.mode == "EDIT"
    np.testing.assert_array_equal(_positions(obj), original)
