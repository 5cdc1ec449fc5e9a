"""What the SAMPLE operators share: inputs, the work mesh, the shared redo options, the run wrapper.

Each operator gathers its inputs from the base mesh (edit-mode changes flushed with
``update_from_editmode``; modifiers are ignored: SAMPLE works on the base mesh), finds the cached dual
space for exactly this geometry (``cache.lookup``: a changed mesh is reported as stale, never used),
computes everything with ``core.sample`` and only then writes back, so a failure leaves the mesh as it
was (``run``).  In edit mode the operators stay in edit mode: they read and write a temporary copy of
the flushed edit mesh and load it into the edit BMesh at the end (``Work``), so Blender's edit-mesh
undo step after the operator holds the result and Ctrl+Z restores the state before it.

Exemplar: the active vertex (edit-mode selection history), else the selected vertex nearest the
centroid of the selection; its region is the ball of ``region scale`` x eps (the heightmap radius)
edge-connected to it (``core.sample.exemplar.exemplar_region``).  Similar regions: the dual
neighbours with s < threshold x median s (eq 4.5) or the k nearest, with non-overlapping primal
regions (``core.sample.query.similar_regions``).
"""
from __future__ import annotations

import traceback
from contextlib import contextmanager

import numpy as np

import bpy
import bmesh

from .. import bridge
from . import cache
from ...core.sample.dual_space import DEFAULT_THRESHOLD_FRACTION

SIMILARITY_ATTRIBUTE = "VolSample Similarity"
BEFORE_ATTRIBUTE = "volsample_before"


class OperatorError(Exception):
    """A user-facing failure: reported, nothing changed."""


# ---------------------------------------------------------------------- inputs
def active_vertex(obj) -> int:
    """The active vertex of the edit-mode selection history (-1 if none / not in edit mode)."""
    if obj.mode != "EDIT":
        return -1
    bm = bmesh.from_edit_mesh(obj.data)
    act = bm.select_history.active
    if isinstance(act, bmesh.types.BMVert) and act.is_valid:
        bm.verts.index_update()
        return int(act.index)
    return -1


def poll_mesh(cls, context, need_space=True):
    obj = context.active_object
    if obj is None or obj.type != "MESH":
        cls.poll_message_set("The active object must be a mesh")
        return False
    if need_space and not obj.volsample_similarity.mesh_hash:
        cls.poll_message_set("Build the similarity space first (VolSample > Similarity > Build)")
        return False
    return True


class Gathered:
    """Inputs of one operator run: object, base mesh arrays, dual space, exemplar centre."""

    def __init__(self, context, active, work, positions_for_hash=None, need_exemplar=True):
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            raise OperatorError("The active object must be a mesh")
        self.object = obj
        self.work = work
        self.active = int(active)  # read from the edit-mode selection history by _run
        self.state = cache.MeshState(obj, work.mesh)
        self.mesh = work.mesh
        self.selection = bridge.vertex_selection(self.mesh)
        digest = self.state.hash if positions_for_hash is None else self.state.hash_with(positions_for_hash)
        try:
            self.space = cache.lookup(obj, digest)
        except (ValueError, OSError) as exc:
            raise OperatorError(f"Could not read the cached similarity space: {exc}") from None
        if positions_for_hash is None:
            obj.volsample_similarity.checked_hash = digest
        if self.space is None:
            if obj.volsample_similarity.mesh_hash:
                raise OperatorError("The similarity space is stale (the mesh changed since it was "
                                    "built, or its file on disk is missing): rebuild it")
            raise OperatorError("No similarity space for this mesh: build it first")
        self.centre_caller = -1
        self.centre = -1
        if need_exemplar:
            self.centre_caller = self._exemplar_vertex()
            self.centre = int(self.space.vertex_map[self.centre_caller])
            if self.centre < 0:
                raise OperatorError("The exemplar vertex is not part of any face")

    def _exemplar_vertex(self, fallback: int = -1) -> int:
        from ...core.sample.exemplar import exemplar_vertex

        vertex = exemplar_vertex(self.state.vertices, self.selection, self.active, fallback)
        if vertex < 0:
            raise OperatorError("Select the exemplar: a vertex at the centre of the region")
        return vertex

    def to_caller(self, cleaned_values, fill=np.nan):
        return self.space.to_caller(cleaned_values, fill=fill)

    def caller_mask(self, cleaned_vertices) -> np.ndarray:
        m = np.zeros(len(self.space.vertex_map), dtype=bool)
        m[self.space.caller_vertices(cleaned_vertices)] = True
        return m


@contextmanager
def object_mode(context, obj):
    """Write mesh data in object mode; go back to edit mode afterwards (undo-safe round trip)."""
    was_edit = obj is not None and obj.mode == "EDIT"
    if was_edit:
        with context.temp_override(active_object=obj, object=obj):
            bpy.ops.object.mode_set(mode="OBJECT")
    try:
        yield
    finally:
        if was_edit:
            with context.temp_override(active_object=obj, object=obj):
                bpy.ops.object.mode_set(mode="EDIT")


@contextmanager
def writing(work):
    """Mark the work mesh as written (``Work.commit`` then loads it into the edit mesh)."""
    yield
    work.dirty = True


class TargetOptions:
    """Redo-panel options shared by the operators that act on similar regions."""

    match: bpy.props.EnumProperty(
        name="Match", description="How the similar regions are chosen", items=[("THRESHOLD", "Threshold", "Every region whose dual distance is below "
                              "the threshold"),
                             ("K", "Nearest", "The k most similar regions")], default="THRESHOLD")
    threshold: bpy.props.FloatProperty(
        name="Threshold", description="Dual-distance threshold, as a fraction of the median dual "
        "distance from the exemplar to every vertex", default=DEFAULT_THRESHOLD_FRACTION, min=0.0,
        soft_max=1.0)
    k: bpy.props.IntProperty(name="Count", description="Number of similar regions", default=5,
                             min=1, soft_max=100)
    region_scale: bpy.props.FloatProperty(
        name="Region Scale", description="Region radius in units of the descriptor radius eps",
        default=1.0, min=0.1, soft_max=4.0)

    def draw_targets(self, layout):
        layout.prop(self, "match", expand=True)
        layout.prop(self, "threshold" if self.match == "THRESHOLD" else "k")
        layout.prop(self, "region_scale")

    def find_targets(self, g: Gathered):
        from ...core.sample.query import QueryError, similar_regions

        radius = g.space.eps * self.region_scale
        try:
            if self.match == "THRESHOLD":
                tau = g.space.default_threshold(g.centre, self.threshold)
                found = similar_regions(g.space, g.centre, threshold=tau, region_radius=radius)
            else:
                found = similar_regions(g.space, g.centre, k=self.k, region_radius=radius)
        except QueryError as exc:
            raise OperatorError(str(exc)) from None
        return found, radius

    def plan(self, g: Gathered):
        from ...core.sample.propagate import PropagationError, exemplar_region, plan_propagation

        found, radius = self.find_targets(g)
        if len(found) == 0:
            raise OperatorError("No similar region found: raise the threshold or use Nearest")
        try:
            exemplar = exemplar_region(g.space, g.centre, radius=radius)
            plan = plan_propagation(g.space, exemplar, found.centres)
        except PropagationError as exc:
            raise OperatorError(str(exc)) from None
        return found, plan


class Work:
    """The mesh an operator reads and writes.  In object mode: the object's mesh.  In edit mode: a
    temporary copy of the flushed edit mesh (attribute, UV and colour data of a mesh in edit mode
    cannot be read or written with foreach_get/foreach_set); when the operator succeeded and wrote
    into it (``dirty``) it is loaded into the edit BMesh (``bm.from_mesh``), so the operator stays
    in edit mode and Blender's edit-mesh undo step after it holds the result (Ctrl+Z restores the
    state before it, including the artist's own edit-mode changes)."""

    def __init__(self, obj):
        self.object = obj
        self.edit = obj.mode == "EDIT"
        if self.edit:
            obj.update_from_editmode()
            self.mesh = obj.data.copy()
        else:
            self.mesh = obj.data
        self.dirty = False

    def commit(self, active=-1):
        if self.edit and self.dirty:
            me = self.object.data
            bm = bmesh.from_edit_mesh(me)
            bm.clear()
            bm.from_mesh(self.mesh)
            if 0 <= active < len(bm.verts):  # keep the exemplar active for the next operator
                bm.verts.ensure_lookup_table()
                bm.select_history.clear()
                bm.select_history.add(bm.verts[active])
            bmesh.update_edit_mesh(me, loop_triangles=True, destructive=True)
            # the active/render colour attribute is a Mesh setting, not BMesh data: from_mesh
            # does not carry it over (Show Similarity would colour nothing in the viewport)
            colours = self.mesh.color_attributes
            for key in ("active_color_name", "default_color_name"):
                name = getattr(colours, key)
                if name and me.color_attributes.get(name) is not None:
                    setattr(me.color_attributes, key, name)
        elif self.dirty:
            self.mesh.update()

    def release(self):
        if self.edit and self.mesh is not None:
            bpy.data.meshes.remove(self.mesh)
            self.mesh = None


def run(op, context, body):
    """Run ``body(active, work)`` (compute first, write last into ``work.mesh``, see ``Work``).

    Every failure becomes a report and a cancelled operator with the mesh as it was: an
    ``OperatorError`` (the user's to fix) and the errors core raises for bad input as their
    message; any other exception -- a bug, an unexpected error from core or a dependency -- as
    "unexpected <type>: <message>" with the traceback on the console, never a traceback in the
    user's face.  Nothing is written before core has returned (``writing`` blocks come last), and
    in edit mode the work mesh is a copy that is only loaded when the body succeeded."""
    obj = context.active_object
    work = None
    try:
        active = active_vertex(obj) if obj is not None else -1
        work = Work(obj)
        result = body(active, work)
        work.commit(active)
        return result
    except OperatorError as exc:
        op.report({"ERROR"}, str(exc))
    except (ValueError, RuntimeError, MemoryError) as exc:
        op.report({"ERROR"}, f"{type(exc).__name__}: {exc}")
    except Exception as exc:  # noqa: BLE001 -- the user's session must survive any failure
        traceback.print_exc()
        op.report({"ERROR"}, f"Unexpected {type(exc).__name__} in {op.bl_label}: {exc} "
                             "(nothing was changed; the console has the details)")
    finally:
        if work is not None:
            work.release()
    return {"CANCELLED"}


def write_positions(context, work, positions, as_shape_key, key_name):
    """Write caller-vertex positions directly (base mesh and its reference key) or as a new shape
    key (in object mode on the object's own mesh: a new key block cannot go through the edit
    BMesh).  Returns the new key's name or None."""
    if as_shape_key:
        obj = work.object
        with object_mode(context, obj):
            mesh = obj.data
            if mesh.shape_keys is None:
                obj.shape_key_add(name="Basis", from_mix=False)
            block = obj.shape_key_add(name=key_name, from_mix=False)
            bridge.set_shape_key_positions(block, positions)
            block.value = 1.0
            obj.active_shape_key_index = len(mesh.shape_keys.key_blocks) - 1
            mesh.update()
            return block.name
    with writing(work):
        bridge.set_mesh_vertices(work.mesh, positions)
        if work.mesh.shape_keys is not None:
            bridge.set_shape_key_positions(work.mesh.shape_keys.reference_key, positions)
    return None




def refresh_space(g: Gathered, work, reporter) -> None:
    """After the add-on's own edit of the base mesh (Crater, Propagate Edit to the mesh): the dual
    space updated for the new positions (``core.sample.space_update.updated_space``: only what
    the edit can change is recomputed) is recorded for the object, so the next operator finds an
    up-to-date space without a rebuild (edits in a row).  A foreign edit afterwards changes the
    hash again and still makes the space stale.  Kept in memory now, written to disk when the
    .blend is next saved (``cache._on_save_pre``, where the preference "Similarity Spaces" says)."""
    from ...core.sample.dual_space import StaleDualSpaceError
    from ...core.sample.space_update import updated_space

    state = cache.MeshState(g.object, work.mesh)
    try:
        space = updated_space(g.space, state.vertices, state.triangles, name=g.object.name)
    except StaleDualSpaceError as exc:
        reporter({"WARNING"}, str(exc))
        return
    cache.store(g.object, space, g.object.volsample_similarity.build_seconds, write=False)
