"""The Similarity panel in the VolSample sidebar tab (build, status, the workflow's buttons)."""
from __future__ import annotations

import bpy

from . import cache


class VOLSAMPLE_PT_similarity(bpy.types.Panel):
    bl_idname = "VOLSAMPLE_PT_similarity"
    bl_label = "Similarity (SAMPLE)"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "VolSample"
    bl_parent_id = "VOLSAMPLE_PT_main"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            layout.label(text="Select a mesh", icon="INFO")
            return
        props = obj.volsample_similarity
        st = cache.status(obj)
        icons = {"none": "QUESTION", "ready": "CHECKMARK", "unchecked": "FILE_CACHE", "stale": "ERROR"}
        text = {"none": "No similarity space",
                "ready": f"Space ready ({props.n_vertices} vertices, {props.build_seconds:.1f} s)",
                "unchecked": "Space cached (checked on use)",
                "stale": "Stale: the mesh changed, rebuild"}[st]
        layout.label(text=text, icon=icons[st])
        if props.storage_error:  # the space could not be written to disk (kept in memory)
            box = layout.box()
            box.label(text="Not saved to disk (kept in memory):", icon="ERROR")
            box.label(text=props.storage_error)
        col = layout.column(align=True)
        op = col.operator("volsample.similarity_build", icon="PLAY")
        if props.mesh_hash:
            op.radius_percent, op.grid, op.order = 100 * props.radius, props.grid, props.order
        col = layout.column(align=True)
        col.enabled = st != "none"
        col.operator("volsample.similarity_show", icon="COLOR")
        col.operator("volsample.select_similar", icon="RESTRICT_SELECT_OFF")
        col.separator()
        col.operator("volsample.propagate_uv", icon="UV")
        col.operator("volsample.propagate_attribute", icon="GROUP_VCOL")
        col.separator()
        row = col.row(align=True)
        row.operator("volsample.edit_begin", icon="REC")
        row.operator("volsample.propagate_edit", icon="MOD_DISPLACE")
        col.operator("volsample.crater", icon="SPHERECURVE")


CLASSES = (VOLSAMPLE_PT_similarity,)

