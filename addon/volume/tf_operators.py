"""Transfer-function operators: presets (``volsample.tf_preset``) and Make Single User
(``volsample.tf_single_user``) for a ramp a duplicated object shares (thesis 2.1: C(s), tau(s)).
The ramp itself is :mod:`.tf_ramp`."""
from __future__ import annotations

import bpy

from . import live, preview, tf_ramp

PRESET_ITEMS = [("hapt", "HAPT", "The original HAPT default (red-yellow-green-cyan-blue)"),
                ("grayscale", "Grayscale", "Black to white, opacity ramp"),
                ("cool-warm", "Cool-Warm", "Moreland's diverging map, opacity ramp")]


class VOLSAMPLE_OT_tf_preset(bpy.types.Operator):
    """Replace the active volume's transfer function by a preset"""

    bl_idname = "volsample.tf_preset"
    bl_label = "Transfer Function Preset"
    bl_options = {"REGISTER", "UNDO"}

    preset: bpy.props.EnumProperty(name="Preset", description="The transfer function put into "
                                   "the colour ramp", items=PRESET_ITEMS, default="hapt")

    @classmethod
    def poll(cls, context):
        return preview.poll_volume(cls, context, need_renderer=False)

    def execute(self, context):
        obj = context.object
        try:
            table = tf_ramp.preset_table(self.preset)
        except ValueError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        tex = tf_ramp.ensure_texture(obj, preset=None)
        tf_ramp.set_ramp_table(tex.color_ramp, table)
        tex.update_tag()
        live.request_live_render(obj)
        return {"FINISHED"}


class VOLSAMPLE_OT_tf_single_user(bpy.types.Operator):
    """Give the active volume its own copy of a transfer function it shares with other objects"""

    bl_idname = "volsample.tf_single_user"
    bl_label = "Make Transfer Function Single User"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not preview.poll_volume(cls, context, need_renderer=False):
            return False
        if not tf_ramp.objects_sharing(context.object):
            cls.poll_message_set("The transfer function is not shared with another object")
            return False
        return True

    def execute(self, context):
        tf_ramp.make_single_user(context.object)
        live.request_live_render(context.object)
        return {"FINISHED"}


CLASSES = (VOLSAMPLE_OT_tf_preset, VOLSAMPLE_OT_tf_single_user)
