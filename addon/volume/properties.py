"""Per-object volume settings: ``Object.volsample_volume`` (a PropertyGroup).

Two halves:

* the **link to the data** -- ``filepath`` (the original path as imported), ``sequence`` (the
  numbered files of a time series, JSON list), ``load_options`` (JSON dict given to
  ``core.volume.io.load_tet_volume``: field, dims, dtype, endian, spacing, q_path...). They are
  saved in the .blend as the object's ID properties, so :mod:`.data_cache` can reload the volume
  lazily after the file is reopened;
* the **preview settings** -- algorithm, resolution, transfer function (a colour ramp kept in a
  hidden BLEND texture, ``tf_texture``: a ColorRamp must live in an ID), opacity scale, unit
  distance, up to four iso-values with colours, sort and integration modes, camera source, the
  Live flag, and the result (``image``, ``last_frame_ms``, ``last_error``).

Every preview setting has an update callback that asks :mod:`.live` for a (debounced) live
re-render when Live is on.
"""
from __future__ import annotations

import json

import bpy

from . import live, renderers

MAX_ISO = 4


def _live_update(self, context):
    """Property update: ask for a debounced re-render of the owning object (if Live)."""
    obj = self.id_data
    if isinstance(obj, bpy.types.Object):
        live.request_live_render(obj)


def _algorithm_items(self, context):
    return renderers.enum_items()  # only what this machine's OpenGL context can run


class VOLSAMPLE_PG_iso_value(bpy.types.PropertyGroup):
    """One iso-surface: value in the data's units, RGBA colour (alpha = opacity)."""

    enabled: bpy.props.BoolProperty(name="Enabled", description="Show this iso-surface",
                                    default=False, update=_live_update)
    value: bpy.props.FloatProperty(name="Value", description="Iso-value in the data's units",
                                   default=0.0, precision=4, update=_live_update)
    color: bpy.props.FloatVectorProperty(name="Colour", description="Colour of the iso-surface "
                                         "(alpha: its opacity)", subtype="COLOR", size=4, min=0.0, max=1.0,
                                         default=(1.0, 1.0, 1.0, 1.0), update=_live_update)


class VOLSAMPLE_PG_volume(bpy.types.PropertyGroup):
    # ---------------------------------------------------------------- link to the data
    is_volume: bpy.props.BoolProperty(name="Is Volume", default=False, options={"HIDDEN"})
    filepath: bpy.props.StringProperty(name="File", description="The volume file as imported "
                                       "(first file of a time series)", default="", subtype="FILE_PATH")
    sequence: bpy.props.StringProperty(name="Sequence", description="JSON list of the time "
                                       "series' files, in frame order (empty: one file)", default="")
    load_options: bpy.props.StringProperty(name="Load Options", description="JSON options given "
                                           "to the volume reader", default="{}")
    frame_start: bpy.props.IntProperty(name="Start Frame", description="Scene frame showing the "
                                       "first time step", default=1, update=_live_update)
    n_vertices: bpy.props.IntProperty(name="Vertices", description="Vertices (grid points) of the "
                                      "loaded volume", default=0)
    n_tets: bpy.props.IntProperty(name="Tetrahedra", description="Tetrahedra of the loaded volume "
                                  "(a grid: those its 5-per-cell split gives)", default=0)
    n_frames: bpy.props.IntProperty(name="Time Steps", description="Time steps of the loaded data "
                                    "(1: a single volume)", default=1)
    field_name: bpy.props.StringProperty(name="Field", description="The data array shown as the "
                                         "scalar", default="")
    scalar_min: bpy.props.FloatProperty(name="Scalar Min", description="Smallest scalar of the data "
                                        "(the transfer function's left end)", default=0.0)
    scalar_max: bpy.props.FloatProperty(name="Scalar Max", description="Largest scalar of the data "
                                        "(the transfer function's right end)", default=1.0)

    # ---------------------------------------------------------------- preview settings
    algorithm: bpy.props.EnumProperty(name="Algorithm", description="Volume rendering algorithm",
                                      items=_algorithm_items, update=_live_update)
    mode: bpy.props.EnumProperty(
        name="Show", description="What is rendered",
        items=[("dvr", "Volume", "Direct volume rendering"),
               ("iso", "Iso-Surfaces", "The enabled iso-surfaces only"),
               ("dvr+iso", "Volume + Iso", "The volume with the enabled iso-surfaces inside")],
        default="dvr", update=_live_update)
    resolution: bpy.props.IntProperty(
        name="Resolution", description="Preview size in pixels along the longer side (the "
        "aspect follows the scene's render size or the viewport)", default=512, min=16, max=8192,
        subtype="PIXEL", update=_live_update)
    tf_texture: bpy.props.PointerProperty(
        name="Transfer Function", type=bpy.types.Texture,
        description="Hidden BLEND texture whose colour ramp is the transfer function "
                    "(colour = emission colour, alpha = opacity per unit distance)")
    opacity_scale: bpy.props.FloatProperty(
        name="Opacity Scale", description="Multiplies the attenuation of the transfer function",
        default=1.0, min=0.0, soft_max=10.0, update=_live_update)
    unit_distance: bpy.props.FloatProperty(
        name="Unit Distance", description="Thickness (in the normalised [-1, 1] volume) of a slab "
        "whose opacity is the ramp's alpha (VTK's scalar opacity unit distance)",
        default=0.5, min=1e-4, soft_max=4.0, update=_live_update)
    iso_0: bpy.props.PointerProperty(type=VOLSAMPLE_PG_iso_value, name="Iso-Surface 1",
                                     description="First iso-surface slot")
    iso_1: bpy.props.PointerProperty(type=VOLSAMPLE_PG_iso_value, name="Iso-Surface 2",
                                     description="Second iso-surface slot")
    iso_2: bpy.props.PointerProperty(type=VOLSAMPLE_PG_iso_value, name="Iso-Surface 3",
                                     description="Third iso-surface slot")
    iso_3: bpy.props.PointerProperty(type=VOLSAMPLE_PG_iso_value, name="Iso-Surface 4",
                                     description="Fourth iso-surface slot")
    sort: bpy.props.EnumProperty(
        name="Sort", description="Visibility ordering of the cells",
        items=[("centroid", "Centroid", "Sort cells by centroid depth (fast, approximate)"),
               ("exact", "Exact (MPVONC)", "Meshed polyhedra visibility ordering (exact for "
                "convex meshes)")],
        default="centroid", update=_live_update)
    integration: bpy.props.EnumProperty(
        name="Integration", description="Ray integral of a cell",
        items=[("psi", "Partial Pre-Integration", "Moreland & Angel's psi table (thesis 2.1.1)"),
               ("average", "Average", "Averaged colour and attenuation (original PT)")],
        default="psi", update=_live_update)
    ray_termination: bpy.props.FloatProperty(
        name="Ray Termination", description="VF-Ray: a ray stops once its opacity reaches this "
        "(early ray termination; 1: off, every ray crosses the whole volume)",
        default=0.995, min=0.5, max=1.0, soft_min=0.9, precision=3, step=0.1, update=_live_update)
    camera_source: bpy.props.EnumProperty(
        name="Camera", description="View to render from",
        items=[("SCENE", "Scene Camera", "The scene's active camera (perspective or orthographic)"),
               ("VIEWPORT", "Viewport", "The current 3D viewport view")],
        default="SCENE", update=_live_update)
    live: bpy.props.BoolProperty(
        name="Live", description="Re-render shortly after the transfer function, iso-values, "
        "settings or camera change", default=False, update=_live_update)
    # clipping (the thesis's clipping tool, 3.2; renderers with Algorithm.options "clip_box")
    clip_box: bpy.props.BoolProperty(
        name="Clipping Box", description="Keep only a box of the grid, given as fractions of its "
        "extent along its own axes", default=False, update=_live_update)
    clip_min: bpy.props.FloatVectorProperty(
        name="From", description="Lower corner of the kept box (fractions of the grid's extent)",
        size=3, min=0.0, max=1.0, default=(0.0, 0.0, 0.0), subtype="XYZ", update=_live_update)
    clip_max: bpy.props.FloatVectorProperty(
        name="To", description="Upper corner of the kept box (fractions of the grid's extent)",
        size=3, min=0.0, max=1.0, default=(1.0, 1.0, 1.0), subtype="XYZ", update=_live_update)
    clip_plane: bpy.props.BoolProperty(
        name="Clipping Plane", description="Cut the volume by a plane; the side the normal points "
        "to is removed", default=False, update=_live_update)
    clip_normal: bpy.props.FloatVectorProperty(
        name="Normal", description="Normal of the clipping plane in the object's local axes (it "
        "points to the removed side)", size=3, default=(1.0, 0.0, 0.0), subtype="DIRECTION",
        update=_live_update)
    clip_offset: bpy.props.FloatProperty(
        name="Offset", description="Distance of the plane from the volume's centre along the "
        "normal, in halves of the volume's largest extent", default=0.0, soft_min=-1.8,
        soft_max=1.8, update=_live_update)
    follow_frame: bpy.props.BoolProperty(
        name="Render on Frame Change", description="Time series: render the current time step "
        "when the scene frame changes", default=True)

    # ---------------------------------------------------------------- result
    image: bpy.props.PointerProperty(name="Preview", type=bpy.types.Image,
                                     description="The last rendered preview")
    last_frame_ms: bpy.props.FloatProperty(name="Frame Time", description="Milliseconds the last "
                                           "preview took to render", default=0.0, unit="NONE")
    last_error: bpy.props.StringProperty(name="Last Error", description="Why the last render "
                                         "failed (empty: it succeeded)", default="", options={"SKIP_SAVE"})

    # ---------------------------------------------------------------- helpers
    def iso_slots(self):
        return [getattr(self, f"iso_{i}") for i in range(MAX_ISO)]

    def iso_list(self):
        """Enabled iso-values as ``[(value in data units, (r, g, b, a)), ...]`` (the core's form)."""
        return [(float(s.value), tuple(float(c) for c in s.color)) for s in self.iso_slots() if s.enabled]

    def clip_options(self) -> dict:
        """The clipping settings in the core's form (``clip_box``, ``clip_plane``; None when off):
        the box as per-axis fractions, the plane as (unit normal, offset) in the normalised
        volume's coordinates, whose axes are the object's local axes."""
        normal = tuple(float(c) for c in self.clip_normal)
        length = sum(c * c for c in normal) ** 0.5
        plane = None
        if self.clip_plane and length > 0:
            plane = (tuple(c / length for c in normal), float(self.clip_offset))
        box = (tuple(self.clip_min), tuple(self.clip_max)) if self.clip_box else None
        return {"clip_box": box, "clip_plane": plane}

    def options_dict(self) -> dict:
        try:
            d = json.loads(self.load_options or "{}")
        except json.JSONDecodeError:
            d = {}
        return d if isinstance(d, dict) else {}

    def files(self) -> list[str]:
        """The data's files (one, or the time series' in frame order)."""
        if self.sequence:
            try:
                seq = json.loads(self.sequence)
            except json.JSONDecodeError:
                seq = []
            if isinstance(seq, list) and seq:
                return [str(p) for p in seq]
        return [self.filepath] if self.filepath else []


CLASSES = (VOLSAMPLE_PG_iso_value, VOLSAMPLE_PG_volume)
PROPERTIES = ((bpy.types.Object, "volsample_volume", bpy.props.PointerProperty(
    type=VOLSAMPLE_PG_volume, name="VolSample Volume",
    description="The object's link to its volume data and its Volume Preview settings")),)
