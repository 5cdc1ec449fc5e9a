"""The artist's SAMPLE operators (thesis 4.1 "Propagating Mesh Processing", 4.2, 5.2).

Each operator gathers its inputs from the base mesh (edit-mode changes flushed with
``update_from_editmode``; modifiers are ignored: SAMPLE works on the base mesh), finds the cached dual
space for exactly this geometry (``cache.lookup``: a changed mesh is reported as stale, never used),
computes everything with ``core.sample`` and only then writes back, so a failure leaves the mesh as it
was.  In edit mode the operators stay in edit mode: they read and write a temporary copy of the
flushed edit mesh and load it into the edit BMesh at the end (``Work``), so Blender's edit-mesh undo
step after the operator holds the result and Ctrl+Z restores the state before it.

Exemplar: the active vertex (edit-mode selection history), else the selected vertex nearest the
centroid of the selection; its region is the ball of ``region scale`` x eps (the heightmap radius)
edge-connected to it (``core.sample.propagate.exemplar_region``).  Similar regions: the dual
neighbours with s < threshold x median s (eq 4.5) or the k nearest, with non-overlapping primal
regions (``core.sample.query.similar_regions``).
"""
from __future__ import annotations

import time
from contextlib import contextmanager

import numpy as np

import bpy
import bmesh

from .. import bridge
from ..utils import register_classes, unregister_classes
from . import cache
from ...core.sample.dual_space import DEFAULT_THRESHOLD_FRACTION

SIMILARITY_ATTRIBUTE = "VolSample Similarity"
BEFORE_ATTRIBUTE = "volsample_before"


class OperatorError(Exception):
    """A user-facing failure: reported, nothing changed."""


# ---------------------------------------------------------------------- inputs
def _active_vertex(obj) -> int:
    """The active vertex of the edit-mode selection history (-1 if none / not in edit mode)."""
    if obj.mode != "EDIT":
        return -1
    bm = bmesh.from_edit_mesh(obj.data)
    act = bm.select_history.active
    if isinstance(act, bmesh.types.BMVert) and act.is_valid:
        bm.verts.index_update()
        return int(act.index)
    return -1


def _poll_mesh(cls, context, need_space=True):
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
                                    "built, or its sidecar file is missing): rebuild it")
            raise OperatorError("No similarity space for this mesh: build it first")
        self.centre_caller = -1
        self.centre = -1
        if need_exemplar:
            self.centre_caller = self._exemplar_vertex()
            self.centre = int(self.space.vertex_map[self.centre_caller])
            if self.centre < 0:
                raise OperatorError("The exemplar vertex is not part of any face")

    def _exemplar_vertex(self, fallback=None) -> int:
        if self.active >= 0 and self.active < len(self.selection) and self.selection[self.active]:
            return self.active
        sel = np.flatnonzero(self.selection)
        if sel.shape[0] == 0:
            if fallback is not None:
                return int(fallback)
            raise OperatorError("Select the exemplar: a vertex at the centre of the region")
        p = self.state.vertices[sel]
        return int(sel[np.argmin(np.linalg.norm(p - p.mean(axis=0), axis=1))])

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
def _writing(work):
    """Mark the work mesh as written (``Work.commit`` then loads it into the edit mesh)."""
    yield
    work.dirty = True


class TargetOptions:
    """Redo-panel options shared by the operators that act on similar regions."""

    match: bpy.props.EnumProperty(
        name="Match", items=[("THRESHOLD", "Threshold", "Every region whose dual distance is below "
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


def _run(op, context, body):
    """Run ``body(active, work)`` (compute first, write last into ``work.mesh``, see ``Work``);
    OperatorError and core errors are reported, never raised, and leave the mesh unchanged."""
    obj = context.active_object
    work = None
    try:
        active = _active_vertex(obj) if obj is not None else -1
        work = Work(obj)
        result = body(active, work)
        work.commit(active)
        return result
    except OperatorError as exc:
        op.report({"ERROR"}, str(exc))
    except (ValueError, RuntimeError, MemoryError) as exc:
        op.report({"ERROR"}, f"{type(exc).__name__}: {exc}")
    finally:
        if work is not None:
            work.release()
    return {"CANCELLED"}


def _show_attribute_colours(context):
    """Switch the 3D views of the current screen to attribute colours (no viewport: nothing)."""
    screen = getattr(context, "screen", None)
    if screen is None:
        return 0
    n = 0
    for area in screen.areas:
        if area.type == "VIEW_3D":
            for space in area.spaces:
                if space.type == "VIEW_3D":
                    if space.shading.type not in {"SOLID", "WIREFRAME"}:
                        space.shading.type = "SOLID"
                    space.shading.color_type = "VERTEX"
                    n += 1
    return n


def _write_positions(context, work, positions, as_shape_key, key_name):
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
    with _writing(work):
        bridge.set_mesh_vertices(work.mesh, positions)
        if work.mesh.shape_keys is not None:
            bridge.set_shape_key_positions(work.mesh.shape_keys.reference_key, positions)
    return None


# ---------------------------------------------------------------------- show similarity
class VOLSAMPLE_OT_similarity_show(bpy.types.Operator):
    """Colour the mesh by dual distance to the active vertex: blue = most similar, red = least"""

    bl_idname = "volsample.similarity_show"
    bl_label = "Show Similarity"
    bl_options = {"REGISTER", "UNDO"}

    colour_mode: bpy.props.EnumProperty(
        name="Colouring", items=[("rank", "By Order", "Colour by the order of the dual distances "
                                  "(thesis 5.2)"),
                                 ("linear", "Linear", "Colour linearly from the smallest to the "
                                  "largest distance")], default="rank")

    @classmethod
    def poll(cls, context):
        return _poll_mesh(cls, context)

    def execute(self, context):
        def body(active, work):
            from ...core.sample.query import distance_colours, dual_distances

            t0 = time.perf_counter()
            g = Gathered(context, active, work)
            rgb = distance_colours(dual_distances(g.space, g.centre), mode=self.colour_mode)
            rgba = np.concatenate([g.to_caller(rgb, fill=0.5), np.ones((len(g.selection), 1))], axis=1)
            with _writing(work):
                bridge.set_point_colours(g.mesh, SIMILARITY_ATTRIBUTE, rgba)
            views = _show_attribute_colours(context)
            self.report({"INFO"}, f"Similarity to vertex {g.centre_caller} in attribute "
                                  f"{SIMILARITY_ATTRIBUTE!r} ({time.perf_counter() - t0:.2f} s"
                                  f"{'' if views else ', no 3D view to switch'})")
            return {"FINISHED"}
        return _run(self, context, body)


# ---------------------------------------------------------------------- select similar
class VOLSAMPLE_OT_select_similar(TargetOptions, bpy.types.Operator):
    """Select the regions similar to the active vertex's region (SAMPLE dual neighbours whose
    regions do not overlap)"""

    bl_idname = "volsample.select_similar"
    bl_label = "Select Similar Regions"
    bl_options = {"REGISTER", "UNDO"}

    select: bpy.props.EnumProperty(
        name="Select", items=[("CENTRES", "Centres", "Select the centre vertex of each region"),
                              ("REGIONS", "Regions", "Select every vertex of each region")],
        default="CENTRES")
    extend: bpy.props.BoolProperty(name="Extend", description="Keep the exemplar and the current "
                                   "selection", default=True)

    @classmethod
    def poll(cls, context):
        return _poll_mesh(cls, context)

    def draw(self, context):
        layout = self.layout
        self.draw_targets(layout)
        layout.prop(self, "select", expand=True)
        layout.prop(self, "extend")

    def execute(self, context):
        def body(active, work):
            from ...core.sample.propagate import exemplar_region, vertex_adjacency

            g = Gathered(context, active, work)
            found, radius = self.find_targets(g)
            centres = np.concatenate([[g.centre], found.centres])
            if self.select == "CENTRES":
                chosen = centres
            else:
                adjacency = vertex_adjacency(g.space.faces, len(g.space.vertices))
                chosen = np.concatenate([exemplar_region(g.space, c, radius=radius,
                                                         adjacency=adjacency).vertices
                                         for c in centres])
            sel = g.caller_mask(chosen)
            if self.extend:
                sel |= g.selection
            with _writing(work):
                bridge.set_vertex_selection(g.mesh, sel)
            self.report({"INFO"}, f"{len(found)} similar region{'s' if len(found) != 1 else ''} "
                                  f"found ({int(sel.sum())} vertices selected)")
            return {"FINISHED"}
        return _run(self, context, body)


# ---------------------------------------------------------------------- propagate UVs
class VOLSAMPLE_OT_propagate_uv(TargetOptions, bpy.types.Operator):
    """Copy the exemplar region's UVs (its UV map, or a mean-value / xatlas parameterization) to
    every similar region, so one texture covers all of them"""

    bl_idname = "volsample.propagate_uv"
    bl_label = "Propagate UVs"
    bl_options = {"REGISTER", "UNDO"}

    source: bpy.props.EnumProperty(
        name="Source", items=[("AUTO", "Existing or Computed", "The source UV map's exemplar UVs if "
                               "they cover it without seams, else the chosen method"),
                              ("MVC", "Mean Value", "Parameterize the exemplar onto a disc (Floater's "
                               "mean value coordinates)"),
                              ("XATLAS", "xatlas", "Parameterize the exemplar with xatlas")],
        default="AUTO")
    method: bpy.props.EnumProperty(
        name="Method", items=[("MVC", "Mean Value", "Mean value coordinates"),
                              ("XATLAS", "xatlas", "xatlas charts")], default="MVC")
    source_map: bpy.props.StringProperty(name="Source UV Map", description="UV map the exemplar's "
                                         "UVs are read from (empty: the active map)", default="")
    target_map: bpy.props.StringProperty(name="Target UV Map", description="UV map written (created "
                                         "if missing)", default="VolSample UV")

    @classmethod
    def poll(cls, context):
        return _poll_mesh(cls, context)

    def draw(self, context):
        layout = self.layout
        self.draw_targets(layout)
        layout.prop(self, "source")
        if self.source == "AUTO":
            layout.prop(self, "method")
            layout.prop(self, "source_map")
        layout.prop(self, "target_map")

    def _existing_uvs(self, g, exemplar):
        """Per-cleaned-vertex UVs of the exemplar from the source map, or None (no map, seams in
        the exemplar, or a degenerate layout)."""
        uv = bridge.uv_coordinates(g.mesh, self.source_map or None)
        if uv is None:
            return None
        cv = g.space.vertex_map[bridge.mesh_loop_vertices(g.mesh)]
        ok = cv >= 0
        cv, uvl = cv[ok], uv[ok].astype(np.float64)
        inside = np.zeros(len(g.space.vertices), dtype=bool)
        inside[exemplar.vertices] = True
        m = inside[cv]
        cv, uvl = cv[m], uvl[m]
        if cv.shape[0] == 0:
            return None
        lo = np.full((len(g.space.vertices), 2), np.inf)
        hi = np.full((len(g.space.vertices), 2), -np.inf)
        np.minimum.at(lo, cv, uvl)
        np.maximum.at(hi, cv, uvl)
        used = np.isfinite(lo[:, 0])
        if np.any(hi[used] - lo[used] > 1e-6):
            return None  # a seam inside the exemplar: one UV per vertex is not defined
        per_vertex = np.full((len(g.space.vertices), 2), np.nan)
        per_vertex[used] = lo[used]
        tri = per_vertex[exemplar.faces]
        if not np.all(np.isfinite(tri)):
            return None
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        if np.count_nonzero(area > 1e-12) < 0.9 * len(area):
            return None
        return per_vertex

    def execute(self, context):
        def body(active, work):
            from ...core.sample.parameterize import ParameterizationError, propagate_parameterization
            from ...core.sample.propagate import propagate_attribute

            g = Gathered(context, active, work)
            found, plan = self.plan(g)
            exemplar = plan.exemplar
            existing = self._existing_uvs(g, exemplar) if self.source == "AUTO" else None
            try:
                if existing is not None:
                    values = np.where(np.isfinite(existing), existing, 0.0)
                    tex, _ = propagate_attribute(g.space, exemplar, found.centres, values, plan=plan,
                                                 kind="scalar", blend=False)
                    covered = np.zeros(len(g.space.vertices), dtype=bool)
                    covered[exemplar.vertices] = np.isfinite(existing[exemplar.vertices, 0])
                    covered[plan.vertices] = True
                    tex[~covered] = np.nan
                    how = "the exemplar's UVs"
                else:
                    method = self.method if self.source == "AUTO" else self.source
                    disc, _ = propagate_parameterization(g.space, exemplar, found.centres,
                                                         method=method.lower(), plan=plan)
                    tex = (disc + 1.0) / 2.0
                    how = {"MVC": "mean value coordinates", "XATLAS": "xatlas"}[method]
            except ParameterizationError as exc:
                raise OperatorError(f"Exemplar cannot be parameterized: {exc}") from None
            per_vertex = g.to_caller(tex, fill=np.nan)
            lv = bridge.mesh_loop_vertices(g.mesh)
            starts = bridge.polygon_loop_starts(g.mesh)
            loop_ok = np.isfinite(per_vertex[lv, 0])
            face_ok = np.logical_and.reduceat(loop_ok, starts) if len(starts) else np.zeros(0, bool)
            sizes = np.diff(np.append(starts, len(lv)))
            write = np.repeat(face_ok, sizes)
            if not write.any():
                raise OperatorError("No face lies entirely inside the exemplar and similar regions")
            name = self.target_map.strip() or "VolSample UV"
            with _writing(work):
                layer = g.mesh.uv_layers.get(name) or g.mesh.uv_layers.new(name=name)
                if layer is None:
                    raise OperatorError("Blender refused a new UV map (limit reached?)")
                current = bridge.uv_coordinates(g.mesh, layer.name)
                current[write] = per_vertex[lv[write]]
                bridge.set_uv_coordinates(g.mesh, current, layer.name)
                g.mesh.uv_layers.active = layer
            self.report({"INFO"}, f"UVs from {how} propagated to {len(found)} similar regions "
                                  f"({int(face_ok.sum())} faces) in UV map {layer.name!r}")
            return {"FINISHED"}
        return _run(self, context, body)


# ---------------------------------------------------------------------- edits
class VOLSAMPLE_OT_edit_begin(bpy.types.Operator):
    """Remember the mesh before editing the exemplar (Propagate Edit applies the difference)"""

    bl_idname = "volsample.edit_begin"
    bl_label = "Edit Begin"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _poll_mesh(cls, context, need_space=False)

    def execute(self, context):
        def body(active, work):
            obj = work.object
            state = cache.MeshState(obj, work.mesh)
            fresh = cache.lookup(obj, state.hash) is not None
            with _writing(work):
                bridge.set_point_vectors(work.mesh, BEFORE_ATTRIBUTE, state.vertices)
            if fresh:
                self.report({"INFO"}, "Snapshot stored: edit the exemplar, then Propagate Edit")
            else:
                self.report({"WARNING"}, "Snapshot stored, but there is no up-to-date similarity "
                                         "space for this mesh: build it before editing")
            return {"FINISHED"}
        return _run(self, context, body)


class _PositionOutput:
    output: bpy.props.EnumProperty(
        name="Output", items=[("DIRECT", "Mesh", "Move the vertices of the base mesh"),
                              ("SHAPE_KEY", "Shape Key", "Put the result in a new shape key")],
        default="DIRECT")


class VOLSAMPLE_OT_propagate_edit(TargetOptions, _PositionOutput, bpy.types.Operator):
    """Apply the exemplar's edit (the difference from the Edit Begin snapshot or a shape key) to
    every similar region"""

    bl_idname = "volsample.propagate_edit"
    bl_label = "Propagate Edit"
    bl_options = {"REGISTER", "UNDO"}

    before: bpy.props.StringProperty(name="Before", description="Shape key holding the mesh before "
                                     "the edit (empty: the Edit Begin snapshot)", default="")
    blend: bpy.props.BoolProperty(name="Blend Borders", description="Fade the propagated edit out at "
                                  "each region's border", default=True)

    @classmethod
    def poll(cls, context):
        if not _poll_mesh(cls, context):
            return False
        mesh = context.active_object.data
        if BEFORE_ATTRIBUTE not in mesh.attributes and mesh.shape_keys is None:
            cls.poll_message_set("Run Edit Begin before editing the exemplar")
            return False
        return True

    def draw(self, context):
        layout = self.layout
        self.draw_targets(layout)
        layout.prop(self, "before")
        layout.prop(self, "blend")
        layout.prop(self, "output", expand=True)

    def execute(self, context):
        def body(active, work):
            from ...core.sample.detail import propagate_edit

            obj = work.object
            state = cache.MeshState(obj, work.mesh)
            if self.before:
                before = bridge.shape_key_positions(work.mesh, self.before)
                what = f"shape key {self.before!r}"
            else:
                before = bridge.point_vectors(work.mesh, BEFORE_ATTRIBUTE)
                what = "the Edit Begin snapshot"
            if before is None or before.shape != state.vertices.shape:
                raise OperatorError(f"No usable {what}: run Edit Begin (the vertex count must not "
                                    "change between Edit Begin and Propagate Edit)")
            moved = np.linalg.norm(state.vertices - before, axis=1) > 0
            if not moved.any():
                raise OperatorError("The mesh has not changed since the snapshot: edit the exemplar first")
            g = Gathered(context, active, work, positions_for_hash=before, need_exemplar=False)
            g.centre_caller = g._exemplar_vertex(fallback=int(np.argmax(
                np.linalg.norm(state.vertices - before, axis=1))))
            g.centre = int(g.space.vertex_map[g.centre_caller])
            found, plan = self.plan(g)
            edited = np.asarray(g.space.vertices, dtype=np.float64).copy()
            ok = g.space.vertex_map >= 0
            edited[g.space.vertex_map[ok]] = state.vertices[ok]
            _, field, _ = propagate_edit(g.space, plan.exemplar, found.centres, edited, plan=plan,
                                         blend=self.blend)
            targets = g.caller_mask(np.unique(plan.vertices))
            outside = moved & ~g.caller_mask(plan.exemplar.vertices)
            result = state.vertices.copy()
            result[targets] = before[targets] + g.to_caller(field, fill=0.0)[targets]
            key = _write_positions(context, work, result, self.output == "SHAPE_KEY", "VolSample Edit")
            msg = f"Edit propagated to {len(found)} similar regions"
            if key:
                msg += f" (shape key {key!r})"
            if outside.any():
                self.report({"WARNING"}, msg + f"; {int(outside.sum())} edited vertices lie outside "
                                               "the exemplar region and were not propagated")
            else:
                self.report({"INFO"}, msg)
            return {"FINISHED"}
        return _run(self, context, body)


class VOLSAMPLE_OT_crater(TargetOptions, _PositionOutput, bpy.types.Operator):
    """Gaussian extrusion (crater) on the exemplar region and every similar region (thesis 4.2)"""

    bl_idname = "volsample.crater"
    bl_label = "Crater"
    bl_options = {"REGISTER", "UNDO"}

    radius: bpy.props.FloatProperty(name="Radius", description="Crater radius, in units of the "
                                    "region radius", default=0.75, min=0.01, max=1.0)
    depth: bpy.props.FloatProperty(name="Depth", description="Extrusion along the normal, in units "
                                   "of the region radius (negative digs in)", default=-0.3,
                                   soft_min=-2.0, soft_max=2.0)

    @classmethod
    def poll(cls, context):
        return _poll_mesh(cls, context)

    def draw(self, context):
        layout = self.layout
        self.draw_targets(layout)
        layout.prop(self, "radius")
        layout.prop(self, "depth")
        layout.prop(self, "output", expand=True)

    def execute(self, context):
        def body(active, work):
            from ...core.sample.detail import propagate_crater

            g = Gathered(context, active, work)
            found, plan = self.plan(g)
            r = plan.exemplar.radius
            _, field, _ = propagate_crater(g.space, plan.exemplar, found.centres, radius=self.radius * r,
                                           depth=self.depth * r, plan=plan)
            result = g.state.vertices + g.to_caller(field, fill=0.0)
            key = _write_positions(context, work, result, self.output == "SHAPE_KEY",
                                   "VolSample Crater")
            self.report({"INFO"}, f"Crater on the exemplar and {len(found)} similar regions"
                                  + (f" (shape key {key!r})" if key else ""))
            return {"FINISHED"}
        return _run(self, context, body)


# ---------------------------------------------------------------------- colours / weights
#: The strings of the last dynamic enum items: Blender needs them to outlive the callback.
_ATTRIBUTE_ITEMS: list = []


def _attribute_items(self, context):
    obj = context.active_object if context else None
    items = _ATTRIBUTE_ITEMS
    items.clear()
    if obj is not None and obj.type == "MESH":
        for attr in obj.data.color_attributes:
            items.append((f"COLOR:{attr.name}", attr.name, "Colour attribute", "COLOR", len(items)))
        for vg in obj.vertex_groups:
            items.append((f"GROUP:{vg.name}", vg.name, "Vertex group weights", "GROUP_VERTEX", len(items)))
    if not items:
        items.append(("NONE", "(none)", "The mesh has no colour attribute or vertex group", "ERROR", 0))
    return items


class VOLSAMPLE_OT_propagate_attribute(TargetOptions, bpy.types.Operator):
    """Copy the exemplar region's vertex colours or vertex-group weights to every similar region"""

    bl_idname = "volsample.propagate_attribute"
    bl_label = "Propagate Colours / Weights"
    bl_options = {"REGISTER", "UNDO"}

    attribute: bpy.props.EnumProperty(name="Attribute", items=_attribute_items)
    blend: bpy.props.BoolProperty(name="Blend Borders", default=True)

    @classmethod
    def poll(cls, context):
        if not _poll_mesh(cls, context):
            return False
        obj = context.active_object
        if not obj.data.color_attributes and not obj.vertex_groups:
            cls.poll_message_set("The mesh has no colour attribute or vertex group to propagate")
            return False
        return True

    def draw(self, context):
        self.draw_targets(self.layout)
        self.layout.prop(self, "attribute")
        self.layout.prop(self, "blend")

    def execute(self, context):
        def body(active, work):
            from ...core.sample.propagate import propagate_attribute

            kind, _, name = self.attribute.partition(":")
            if kind not in {"COLOR", "GROUP"}:
                raise OperatorError("Choose a colour attribute or vertex group")
            g = Gathered(context, active, work)
            found, plan = self.plan(g)
            src = g.space.source_vertex
            region = np.unique(np.concatenate([plan.exemplar.vertices, plan.vertices]))
            if kind == "COLOR":
                attr = g.mesh.color_attributes.get(name)
                if attr is None:
                    raise OperatorError(f"No colour attribute {name!r}")
                ncomp = len(attr.data)
                data = np.empty(ncomp * 4, dtype=np.float32)
                attr.data.foreach_get("color", data)
                data = data.reshape(-1, 4).astype(np.float64)
                if attr.domain == "POINT":
                    per_vertex = data
                elif attr.domain == "CORNER":
                    per_vertex = np.zeros((len(g.selection), 4))
                    lv = bridge.mesh_loop_vertices(g.mesh)
                    per_vertex[lv[::-1]] = data[::-1]  # the first corner of each vertex
                else:
                    raise OperatorError(f"Colour attribute {name!r} is on the {attr.domain} domain; "
                                        "use a vertex or face-corner colour")
                values = per_vertex[src]
            else:
                vg = g.object.vertex_groups.get(name)
                if vg is None:
                    raise OperatorError(f"No vertex group {name!r}")
                ex_caller = g.space.caller_vertices(region)
                weights = np.zeros(len(g.selection))
                if work.edit:  # weights of a mesh in edit mode live in the BMesh deform layer
                    bm = bmesh.from_edit_mesh(g.object.data)
                    bm.verts.ensure_lookup_table()
                    layer = bm.verts.layers.deform.verify()
                    for i in ex_caller.tolist():  # only the affected regions, not the whole mesh
                        weights[i] = bm.verts[i][layer].get(vg.index, 0.0)
                else:
                    for i in ex_caller.tolist():
                        try:
                            weights[i] = vg.weight(i)
                        except RuntimeError:  # not in the group
                            weights[i] = 0.0
                values = weights[src]
            out, _ = propagate_attribute(g.space, plan.exemplar, found.centres, values, plan=plan,
                                         kind="scalar", blend=self.blend)
            changed = g.caller_mask(np.unique(plan.vertices))
            new_caller = g.to_caller(out, fill=0.0)
            if kind == "COLOR":
                with _writing(work):
                    attr = g.mesh.color_attributes.get(name)
                    if attr.domain == "POINT":
                        data[changed] = new_caller[changed]
                    else:
                        lv = bridge.mesh_loop_vertices(g.mesh)
                        m = changed[lv]
                        data[m] = new_caller[lv[m]]
                    attr.data.foreach_set("color", np.ascontiguousarray(data, np.float32).reshape(-1))
            if kind == "GROUP":
                vg = g.object.vertex_groups.get(name)
                if work.edit:
                    bm = bmesh.from_edit_mesh(g.object.data)
                    bm.verts.ensure_lookup_table()
                    layer = bm.verts.layers.deform.verify()
                    for i in np.flatnonzero(changed).tolist():
                        bm.verts[i][layer][vg.index] = float(new_caller[i])
                    bmesh.update_edit_mesh(g.object.data)
                else:
                    for i in np.flatnonzero(changed).tolist():
                        vg.add([i], float(new_caller[i]), "REPLACE")
            self.report({"INFO"}, f"{name!r} propagated to {len(found)} similar regions")
            return {"FINISHED"}
        return _run(self, context, body)


CLASSES = (
    VOLSAMPLE_OT_similarity_show,
    VOLSAMPLE_OT_select_similar,
    VOLSAMPLE_OT_propagate_uv,
    VOLSAMPLE_OT_edit_begin,
    VOLSAMPLE_OT_propagate_edit,
    VOLSAMPLE_OT_crater,
    VOLSAMPLE_OT_propagate_attribute,
)


def register():
    register_classes(CLASSES)


def unregister():
    unregister_classes(CLASSES)
