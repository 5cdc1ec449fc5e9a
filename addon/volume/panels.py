"""The Volume Preview panel: in the 3D View sidebar tab "VolSample" (a child of
``VOLSAMPLE_PT_main``) and in the Object properties, drawn by one function.

Fields: data (file, time steps, field + reload), algorithm (only the renderers of core that the
OpenGL context can run; the others are listed with the reason they are missing), what to show (volume / iso-surfaces / both), resolution, camera source, transfer function
(colour ramp + preset + opacity scale + unit distance), up to four iso-values with colours, sort
and integration modes, the clipping box and plane (renderers that clip: RPTINT), Render Preview /
Render Animation, Live, the last frame time and error,
and the preview image (``template_ID`` + a large thumbnail).
"""
from __future__ import annotations

import os

import bpy

from . import renderers, tf_ramp


def _volume_object(context):
    obj = context.object
    return obj if obj is not None and obj.volsample_volume.is_volume else None


def draw_volume_panel(layout, context):
    obj = _volume_object(context)
    if obj is None:
        layout.label(text="Select a volume, or import one:", icon="INFO")
        layout.operator("volsample.volume_import", icon="IMPORT")
        return
    s = obj.volsample_volume

    box = layout.box()
    col = box.column(align=True)
    col.label(text=os.path.basename(s.filepath) or "(no file)", icon="FILE_VOLUME")
    col.label(text=f"{s.n_vertices:,} vertices, {s.n_tets:,} tetrahedra")
    col.label(text=f"Scalars {s.scalar_min:.4g} .. {s.scalar_max:.4g}")
    row = box.row(align=True)
    row.label(text=f"Field: {s.field_name or 'default'}")
    row.operator("volsample.volume_reload", text="", icon="FILE_REFRESH")
    if s.n_frames > 1:
        row = box.row(align=True)
        row.label(text=f"{s.n_frames} time steps", icon="TIME")
        row.prop(s, "frame_start")
        box.prop(s, "follow_frame")

    col = layout.column()
    col.use_property_split = True
    col.use_property_decorate = False
    col.prop(s, "algorithm")
    col.prop(s, "mode")
    col.prop(s, "resolution")
    col.prop(s, "camera_source")
    algo = renderers.BY_ID.get(s.algorithm)
    if algo is None or not algo.grids:  # a grid is drawn in its own order, without sorting
        col.prop(s, "sort")
    if algo is not None and algo.integrations:
        col.prop(s, "integration")
    if algo is not None and algo.early_termination:
        col.prop(s, "ray_termination")
    if algo is not None and s.mode not in algo.modes:
        col.label(text=f"{algo.label} cannot show this: choose another algorithm", icon="ERROR")
    missing = [(a, reason) for a, reason in renderers.availability() if reason is not None]
    if algo is None:
        saved = renderers.BY_ID.get(renderers.chosen(s))
        name = f" ({saved.label})" if saved is not None else ""
        col.label(text=f"The saved algorithm{name} cannot run here: choose one", icon="ERROR")
    if missing:
        sub = layout.column(align=True)
        sub.label(text="Not available with this OpenGL:", icon="INFO")
        for a, reason in missing:
            sub.label(text=f"{a.label}: {reason}")

    box = layout.box()
    row = box.row(align=True)
    row.label(text="Transfer Function", icon="COLOR")
    row.operator_menu_enum("volsample.tf_preset", "preset", text="Preset")
    if s.tf_texture is not None and s.tf_texture.use_color_ramp:
        shared = tf_ramp.objects_sharing(obj)
        if shared:
            row = box.row()
            row.label(text=f"Shared with {len(shared)} other object(s)", icon="LINKED")
            row.operator("volsample.tf_single_user", text="Make Single User")
        box.template_color_ramp(s.tf_texture, "color_ramp", expand=True)
    else:
        box.label(text="No colour ramp: choose a preset", icon="ERROR")
    col = box.column(align=True)
    col.prop(s, "opacity_scale")
    col.prop(s, "unit_distance")

    box = layout.box()
    box.label(text="Iso-Surfaces", icon="SURFACE_DATA")
    for slot in s.iso_slots():
        row = box.row(align=True)
        row.prop(slot, "enabled", text="")
        sub = row.row(align=True)
        sub.active = slot.enabled
        sub.prop(slot, "value", text="")
        sub.prop(slot, "color", text="")

    if algo is not None and "clip_box" in algo.options:
        _draw_clipping(layout, s)

    row = layout.row(align=True)
    row.scale_y = 1.3
    row.operator("volsample.preview_render", icon="RENDER_STILL")
    row.operator("volsample.preview_render_animation", text="", icon="RENDER_ANIMATION")
    row = layout.row(align=True)
    row.prop(s, "live", toggle=True, icon="PLAY")
    if s.last_frame_ms > 0:
        row.label(text=f"Last frame {s.last_frame_ms:.0f} ms")
    if s.last_error:
        layout.label(text=s.last_error, icon="ERROR")
    if not renderers.ALGORITHMS:
        layout.label(text="No renderer available in this installation", icon="ERROR")

    layout.template_ID(s, "image")
    if s.image is not None:
        layout.template_icon(icon_value=layout.icon(s.image), scale=10.0)


def _draw_clipping(layout, s):
    """The clipping tool (thesis 3.2): a box in fractions of the grid and a plane; with Live on,
    every change re-renders."""
    box = layout.box()
    box.label(text="Clipping", icon="MOD_BOOLEAN")
    box.prop(s, "clip_box")
    col = box.column(align=True)
    col.active = s.clip_box
    col.prop(s, "clip_min")
    col.prop(s, "clip_max")
    box.prop(s, "clip_plane")
    col = box.column(align=True)
    col.active = s.clip_plane
    col.prop(s, "clip_normal", text="")
    col.prop(s, "clip_offset")


class VOLSAMPLE_PT_volume_preview(bpy.types.Panel):
    bl_idname = "VOLSAMPLE_PT_volume_preview"
    bl_label = "Volume Preview"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "VolSample"
    bl_parent_id = "VOLSAMPLE_PT_main"

    def draw(self, context):
        draw_volume_panel(self.layout, context)


class VOLSAMPLE_PT_volume_preview_object(bpy.types.Panel):
    bl_idname = "VOLSAMPLE_PT_volume_preview_object"
    bl_label = "VolSample Volume Preview"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "object"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return _volume_object(context) is not None

    def draw(self, context):
        draw_volume_panel(self.layout, context)


CLASSES = (VOLSAMPLE_PT_volume_preview, VOLSAMPLE_PT_volume_preview_object)

