"""Diagnostics: check that a headless OpenGL context can be made (the renderers need one)."""
from __future__ import annotations

import bpy



class VOLSAMPLE_OT_gl_check(bpy.types.Operator):
    """Create VolSample's headless OpenGL context and report the GL renderer and version"""

    bl_idname = "volsample.gl_check"
    bl_label = "Check OpenGL"
    bl_options = {"REGISTER"}

    def execute(self, context):
        from ..core.gpu import GLContextError, gl_info

        try:
            info = gl_info()
        except GLContextError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        context.window_manager.volsample_gl_status = f"{info['gl_renderer']} | {info['gl_version']}"
        self.report({"INFO"}, f"OpenGL: {info['gl_renderer']} ({info['gl_version']})")
        return {"FINISHED"}


CLASSES = (VOLSAMPLE_OT_gl_check,)
PROPERTIES = ((bpy.types.WindowManager, "volsample_gl_status", bpy.props.StringProperty(
    name="OpenGL", description="The OpenGL renderer and version of VolSample's headless context, "
    "after Check OpenGL", default="", options={"SKIP_SAVE"})),)
