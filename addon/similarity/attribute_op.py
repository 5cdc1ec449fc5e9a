"""Propagate Colours / Weights: any per-vertex attribute of the exemplar carried to every similar
region (thesis 4.1, "Propagating Mesh Processing": the same mechanism as UVs and displacements).

Colour attributes (vertex or face-corner domain) and vertex-group weights, blended at each region's
border (``core.sample.propagate.propagate_attribute``).
"""
from __future__ import annotations

import bmesh
import numpy as np

import bpy

from .. import bridge
from .common import (Gathered, OperatorError, TargetOptions, poll_mesh, run, writing)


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

    attribute: bpy.props.EnumProperty(name="Attribute", description="The colour attribute or vertex "
                                      "group whose exemplar values are propagated", items=_attribute_items)
    blend: bpy.props.BoolProperty(name="Blend Borders", description="Fade the propagated values into "
                                  "the existing ones at each region's border", default=True)

    @classmethod
    def poll(cls, context):
        if not poll_mesh(cls, context):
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
                    from ...core.sample.corners import first_corner_values

                    per_vertex = first_corner_values(data, bridge.mesh_loop_vertices(g.mesh),
                                                     len(g.selection))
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
                with writing(work):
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
        return run(self, context, body)


CLASSES = (VOLSAMPLE_OT_propagate_attribute,)

