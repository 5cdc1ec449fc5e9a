"""Edit Begin, Propagate Edit and Crater: detail transfer to every similar region (thesis 4.2, second
application, figure 4.8).

Edit Begin stores the mesh before the artist edits the exemplar (a point attribute); Propagate Edit
carries the difference (or the difference from a shape key) to every similar region in local frames;
Crater applies the thesis's Gaussian extrusion to the exemplar and its similar regions.  The result
goes to the base mesh or a new shape key.  After an edit of the base mesh the dual space is updated
for the new positions (``common.refresh_space``), so edits can follow each other without a rebuild.
"""
from __future__ import annotations

import bpy

from .. import bridge
from . import cache
from .common import (BEFORE_ATTRIBUTE, Gathered, OperatorError, TargetOptions, poll_mesh,
                     refresh_space, run, write_positions, writing)


# ---------------------------------------------------------------------- edits
class VOLSAMPLE_OT_edit_begin(bpy.types.Operator):
    """Remember the mesh before editing the exemplar (Propagate Edit applies the difference)"""

    bl_idname = "volsample.edit_begin"
    bl_label = "Edit Begin"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return poll_mesh(cls, context, need_space=False)

    def execute(self, context):
        def body(active, work):
            obj = work.object
            state = cache.MeshState(obj, work.mesh)
            fresh = cache.lookup(obj, state.hash) is not None
            with writing(work):
                bridge.set_point_vectors(work.mesh, BEFORE_ATTRIBUTE, state.vertices)
            if fresh:
                self.report({"INFO"}, "Snapshot stored: edit the exemplar, then Propagate Edit")
            else:
                self.report({"WARNING"}, "Snapshot stored, but there is no up-to-date similarity "
                                         "space for this mesh: build it before editing")
            return {"FINISHED"}
        return run(self, context, body)


class _PositionOutput:
    output: bpy.props.EnumProperty(
        name="Output", description="Where the result goes", items=[("DIRECT", "Mesh", "Move the vertices of the base mesh"),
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
        if not poll_mesh(cls, context):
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
            from ...core.sample.detail import most_moved_vertex, propagate_caller_edit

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
            most_moved = most_moved_vertex(before, state.vertices)
            if most_moved < 0:
                raise OperatorError("The mesh has not changed since the snapshot: edit the exemplar first")
            g = Gathered(context, active, work, positions_for_hash=before, need_exemplar=False)
            g.centre_caller = g._exemplar_vertex(fallback=most_moved)
            g.centre = int(g.space.vertex_map[g.centre_caller])
            found, plan = self.plan(g)
            result, outside = propagate_caller_edit(g.space, plan, found.centres, before,
                                                    state.vertices, blend=self.blend)
            key = write_positions(context, work, result, self.output == "SHAPE_KEY", "VolSample Edit")
            if key is None:  # the base mesh moved: keep the space for the next edit
                refresh_space(g, work, self.report)
            msg = f"Edit propagated to {len(found)} similar regions"
            if key:
                msg += f" (shape key {key!r})"
            if outside.any():
                self.report({"WARNING"}, msg + f"; {int(outside.sum())} edited vertices lie outside "
                                               "the exemplar region and were not propagated")
            else:
                self.report({"INFO"}, msg)
            return {"FINISHED"}
        return run(self, context, body)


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
        return poll_mesh(cls, context)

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
            key = write_positions(context, work, result, self.output == "SHAPE_KEY",
                                  "VolSample Crater")
            if key is None:  # the base mesh moved: keep the space for the next edit
                refresh_space(g, work, self.report)
            self.report({"INFO"}, f"Crater on the exemplar and {len(found)} similar regions"
                                  + (f" (shape key {key!r})" if key else ""))
            return {"FINISHED"}
        return run(self, context, body)


CLASSES = (VOLSAMPLE_OT_edit_begin, VOLSAMPLE_OT_propagate_edit, VOLSAMPLE_OT_crater)

