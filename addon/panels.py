"""The "VolSample" tab in the 3D View sidebar. Feature panels register themselves as children
(``bl_parent_id = "VOLSAMPLE_PT_main"``) from their own modules."""
from __future__ import annotations

import bpy



class VOLSAMPLE_PT_main(bpy.types.Panel):
    bl_idname = "VOLSAMPLE_PT_main"
    bl_label = "VolSample"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "VolSample"

    def draw(self, context):
        layout = self.layout
        status = context.window_manager.volsample_gl_status
        row = layout.row(align=True)
        row.label(text=status or "OpenGL not checked yet", icon="CHECKMARK" if status else "QUESTION")
        row.operator("volsample.gl_check", text="", icon="FILE_REFRESH")


CLASSES = (VOLSAMPLE_PT_main,)

