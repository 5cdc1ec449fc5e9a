"""File > Import > VolSample Volume (``volsample.volume_import``) and ``volsample.volume_reload``.

Formats (``core.volume.io``): HAPT .off, legacy VTK .vtk, .vtu, .vti/.vts/.vtr, PLOT3D xyz + q
(the q file derived from the xyz name unless given), .nrrd/.nhdr, raw (dims, dtype, endianness,
spacing in the file browser's sidebar), .npz. Dropping such a file on the 3D View imports it too
(:class:`VOLSAMPLE_FH_volume`, Blender 4.1+).

The new object's mesh is the volume's boundary surface in the data's coordinates (so the object
is placed and scaled like the data): outward triangles of a tetrahedral mesh, the 6 quads of a
regular grid's box (a grid is not tetrahedralized on import: a renderer that needs tetrahedra
builds them when it first renders). The object keeps the link to the data (path + options,
:mod:`.properties`) and the loaded volume sits in :mod:`.data_cache`. Several selected files, or
"Numbered Sequence", make one time-series object whose time step follows the scene frame.
Everything is computed before anything is written: a failed import reports the error and creates
nothing; what the readers warned about (reduced quadratic cells, masked values, ...) is reported
as warnings.
"""
from __future__ import annotations

import json
import os

import bpy
from bpy_extras.io_utils import ImportHelper

from ..utils import preferences
from . import data_cache, tf_ramp

RAW_DTYPES = ("uint8", "int8", "uint16", "int16", "uint32", "int32", "float32", "float64")
#: Their enum items: (type, type, "8-bit unsigned integers", ...).
RAW_DTYPE_ITEMS = [(t, t, f"{''.join(c for c in t if c.isdigit())}-bit "
                    + ("floats" if t.startswith("float") else
                       "unsigned integers" if t.startswith("u") else "signed integers"))
                   for t in RAW_DTYPES]
ISO_COLOURS = ((1.0, 1.0, 1.0, 1.0), (1.0, 0.6, 0.2, 1.0), (0.3, 0.7, 1.0, 1.0), (0.6, 1.0, 0.4, 1.0))
#: The extensions File > Import lists.
EXTENSIONS = (".off", ".vtk", ".vtu", ".vti", ".vts", ".vtr", ".xyz", ".bin", ".p3d", ".x", ".g", ".grd",
              ".q", ".nrrd", ".nhdr", ".raw", ".dat", ".npz")
#: The extensions a drop on the 3D View imports (not a PLOT3D q file, which is no grid, nor .dat).
DROP_EXTENSIONS = tuple(e for e in EXTENSIONS if e not in (".q", ".dat"))


def _sequence():
    from ...core.volume.io import sequence

    return sequence


def _report_exception(op, exc: BaseException, what: str) -> None:
    if isinstance(exc, MemoryError):
        op.report({"ERROR"}, f"Out of memory {what}: the volume is too large for this machine")
    elif isinstance(exc, load_errors()):
        op.report({"ERROR"}, f"{what.capitalize()} failed: {exc}")
    else:  # a reader bug rather than bad input: still a report, with the exception's type
        op.report({"ERROR"}, f"{what.capitalize()} failed ({type(exc).__name__}): {exc}")


def load_errors():
    """The exception types a failed load raises (reported, never a traceback)."""
    from ...core.volume.model import VolumeError

    return (VolumeError, ValueError, OSError, MemoryError)


def _int32(n: int) -> int:
    """Blender's IntProperty is 32-bit: a grid of more than 2^31 tetrahedra shows the limit."""
    return min(int(n), 2**31 - 1)


def _store_summary(s, entry) -> None:
    """Counts, field and scalar range of the loaded data into the object's settings."""
    first = entry.first
    s.n_vertices, s.n_tets, s.n_frames = first.n_vertices, _int32(first.n_tets), entry.n_frames
    s.field_name = first.field_name or ""
    lo, hi = entry.scalar_range
    s.scalar_min, s.scalar_max = float(lo), float(hi)


def create_volume_object(context, entry, files, options, *, name=None, frame_start=None):
    """Write side of the import: mesh + object + link + settings + TF texture. Returns the object."""
    first = entry.first
    verts, faces = first.boundary_surface()
    from ..bridge import mesh_from_arrays

    name = name or _sequence().series_name(files)
    mesh = mesh_from_arrays(name, verts, faces)
    obj = bpy.data.objects.new(name, mesh)
    try:
        s = obj.volsample_volume
        s.is_volume = True
        s.filepath = files[0]
        s.sequence = json.dumps(list(files)) if len(files) > 1 else ""
        data_cache.discard(s)  # the data under the old options (field), unless shared
        s.load_options = json.dumps(options, sort_keys=True)
        _store_summary(s, entry)
        s.frame_start = context.scene.frame_start if frame_start is None else int(frame_start)
        try:
            s.resolution = preferences().render_resolution
        except (KeyError, AttributeError):
            pass
        for i, slot in enumerate(s.iso_slots()):
            slot.value = float(s.scalar_min + (s.scalar_max - s.scalar_min) * (i + 1) / (len(ISO_COLOURS) + 1))
            slot.color = ISO_COLOURS[i]
        tf_ramp.ensure_texture(obj, "hapt")
        data_cache.put(s, entry)
        (context.collection or context.scene.collection).objects.link(obj)
    except Exception:
        tex = obj.volsample_volume.tf_texture
        bpy.data.objects.remove(obj)
        bpy.data.meshes.remove(mesh)
        if tex is not None and tex.users == 0:
            bpy.data.textures.remove(tex)
        raise
    for other in context.view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj
    return obj


class VOLSAMPLE_OT_volume_import(bpy.types.Operator, ImportHelper):
    """Import a volume (tetrahedral mesh, grid, PLOT3D, NRRD, raw) as an object linked to its data"""

    bl_idname = "volsample.volume_import"
    bl_label = "Import VolSample Volume"
    bl_options = {"REGISTER", "UNDO", "PRESET"}

    # SKIP_SAVE: a path is "set" only when the caller gives one (a drop on the 3D View, a script)
    filepath: bpy.props.StringProperty(name="File Path", description="The volume file to import",
                                       subtype="FILE_PATH", options={"HIDDEN", "SKIP_SAVE"})
    filter_glob: bpy.props.StringProperty(default=";".join("*" + e for e in EXTENSIONS), options={"HIDDEN"})
    files: bpy.props.CollectionProperty(type=bpy.types.OperatorFileListElement, options={"HIDDEN", "SKIP_SAVE"})
    directory: bpy.props.StringProperty(subtype="DIR_PATH", options={"HIDDEN", "SKIP_SAVE"})

    field: bpy.props.StringProperty(
        name="Field", description="Data array to use as the scalar: a name or index (empty: the "
        "first scalar array; PLOT3D: density, momentum-x/y/z, energy, velocity-magnitude, "
        "pressure or 0-4)", default="")
    use_sequence: bpy.props.BoolProperty(
        name="Numbered Sequence", description="Load every numbered file beside the selected one "
        "(name_000, name_001, ...) as one time series", default=False)
    q_path: bpy.props.StringProperty(
        name="PLOT3D Q File", description="The q (solution) file of a PLOT3D xyz grid (empty: the "
        "xyz file name with 'xyz' replaced by 'q')", default="", subtype="FILE_PATH")
    raw_dims: bpy.props.IntVectorProperty(
        name="Dimensions", description="Raw files: grid points along x, y, z (x fastest)",
        size=3, default=(0, 0, 0), min=0)
    raw_dtype: bpy.props.EnumProperty(
        name="Type", description="Raw files: value type",
        items=RAW_DTYPE_ITEMS, default="uint8")
    raw_endian: bpy.props.EnumProperty(
        name="Byte Order", description="Raw files: byte order",
        items=[("little", "Little Endian", "Least significant byte first (files from x86 and ARM "
                "machines)"), ("big", "Big Endian", "Most significant byte first")], default="little")
    raw_spacing: bpy.props.FloatVectorProperty(
        name="Spacing", description="Raw files: grid spacing along x, y, z", size=3,
        default=(1.0, 1.0, 1.0), min=1e-9)
    raw_header_bytes: bpy.props.IntProperty(
        name="Header Bytes", description="Raw files: bytes to skip at the start", default=0, min=0)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(self, "field")
        layout.prop(self, "use_sequence")
        box = layout.box()
        box.label(text="PLOT3D", icon="MESH_GRID")
        box.prop(self, "q_path")
        box = layout.box()
        box.label(text="Raw Grid", icon="FILE_BLANK")
        box.prop(self, "raw_dims")
        box.prop(self, "raw_dtype")
        box.prop(self, "raw_endian")
        box.prop(self, "raw_spacing")
        box.prop(self, "raw_header_bytes")

    # ------------------------------------------------------------------ inputs
    def selected_files(self) -> list[str]:
        if self.directory and len(self.files) > 1:
            names = sorted((f.name for f in self.files if f.name), key=_sequence().natural_key)
            return [os.path.join(self.directory, n) for n in names]
        path = self.filepath
        if self.directory and len(self.files) == 1 and self.files[0].name:
            path = os.path.join(self.directory, self.files[0].name)
        if self.use_sequence:
            return _sequence().numbered_sequence(path)
        return [path]

    def load_options(self, path: str) -> dict:
        opts: dict = {}
        if self.field.strip():
            opts["field"] = self.field.strip()
        if self.q_path.strip():
            opts["q"] = bpy.path.abspath(self.q_path.strip())
        if path.lower().endswith(".raw") or any(self.raw_dims):
            if any(self.raw_dims):
                opts["dims"] = [int(x) for x in self.raw_dims]
            opts["dtype"] = self.raw_dtype
            opts["endian"] = self.raw_endian
            opts["spacing"] = [float(x) for x in self.raw_spacing]
            if self.raw_header_bytes:
                opts["header_bytes"] = int(self.raw_header_bytes)
        return opts

    def execute(self, context):
        files = self.selected_files()
        if not files or not files[0]:
            self.report({"ERROR"}, "No file selected")
            return {"CANCELLED"}
        options = self.load_options(files[0])
        try:
            entry = data_cache.load(files, options)  # compute first ...
        except Exception as exc:  # reported, never a traceback; nothing was created
            _report_exception(self, exc, f"loading {os.path.basename(files[0])}")
            return {"CANCELLED"}
        try:
            obj = create_volume_object(context, entry, files, options)  # ... write last
        except Exception as exc:  # create_volume_object removed what it had made
            _report_exception(self, exc, "creating the volume object")
            return {"CANCELLED"}
        for note in entry.warnings[:5]:
            self.report({"WARNING"}, note)
        self.report({"INFO"}, import_summary(obj.name, entry))
        return {"FINISHED"}

    def invoke(self, context, event):
        if self.properties.is_property_set("filepath"):  # a file dropped on the 3D View
            popup = getattr(ImportHelper, "invoke_popup", None)  # the options, then OK (4.2+)
            return popup(self, context) if popup is not None else self.execute(context)
        return ImportHelper.invoke(self, context, event)


def import_summary(name: str, entry) -> str:
    """'Imported ct: 120x120x130 grid, 1,872,000 points' / '... 2,896 vertices, 12,936
    tetrahedra, 3 time steps; 12 tetra10 cells reduced to their corner vertices (...)'."""
    v = entry.first
    if hasattr(v, "tets"):
        what = f"{v.n_vertices:,} vertices, {v.n_tets:,} tetrahedra"
    else:
        what = f"{'x'.join(map(str, v.dims))} grid, {v.n_vertices:,} points"
    steps = f", {entry.n_frames} time steps" if entry.n_frames > 1 else ""
    note = v.reduction_note() if hasattr(v, "reduction_note") else ""
    return f"Imported {name}: {what}{steps}" + (f"; {note}" if note else "")


class VOLSAMPLE_OT_volume_reload(bpy.types.Operator):
    """Reload the active volume's data from its file (optionally with another field)"""

    bl_idname = "volsample.volume_reload"
    bl_label = "Reload Volume Data"
    bl_options = {"REGISTER", "UNDO"}

    field: bpy.props.StringProperty(name="Field", description="Data array to use (empty: keep)",
                                    default="")

    @classmethod
    def poll(cls, context):
        obj = context.object
        if obj is None or not obj.volsample_volume.is_volume:
            cls.poll_message_set("The active object is not a VolSample volume")
            return False
        return True

    def invoke(self, context, event):
        self.field = context.object.volsample_volume.options_dict().get("field", "") or ""
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        obj = context.object
        s = obj.volsample_volume
        options = s.options_dict()
        if self.field.strip():
            options["field"] = self.field.strip()
        else:
            options.pop("field", None)
        try:
            entry = data_cache.load(s.files(), options)
        except Exception as exc:  # reported; the object and its data are unchanged
            _report_exception(self, exc, f"reloading {os.path.basename(s.filepath)}")
            return {"CANCELLED"}
        first = entry.first
        if first.n_vertices != s.n_vertices or _int32(first.n_tets) != s.n_tets:
            verts, faces = first.boundary_surface()
            from ..bridge import mesh_from_arrays

            old = obj.data
            obj.data = mesh_from_arrays(old.name, verts, faces)
            if old.users == 0:
                bpy.data.meshes.remove(old)
        data_cache.discard(s)  # the data under the old options (field), unless shared
        s.load_options = json.dumps(options, sort_keys=True)
        _store_summary(s, entry)
        data_cache.put(s, entry)
        self.report({"INFO"}, f"Reloaded {obj.name} (field {s.field_name or 'default'})")
        return {"FINISHED"}


def menu_import(self, context):
    self.layout.operator(VOLSAMPLE_OT_volume_import.bl_idname, text="VolSample Volume")


def _file_handler_class():
    """Drag and drop of volume files on the 3D View (``bpy.types.FileHandler``, Blender 4.1+;
    glTF-Blender-IO does the same for .glb): the drop calls :class:`VOLSAMPLE_OT_volume_import`
    with the file's path, which imports it without opening the file browser."""
    if not hasattr(bpy.types, "FileHandler"):
        return None

    class VOLSAMPLE_FH_volume(bpy.types.FileHandler):
        bl_idname = "VOLSAMPLE_FH_volume"
        bl_label = "VolSample Volume"
        bl_import_operator = VOLSAMPLE_OT_volume_import.bl_idname
        bl_file_extensions = ";".join(DROP_EXTENSIONS)

        @classmethod
        def poll_drop(cls, context):
            return context.area is not None and context.area.type == "VIEW_3D"

    return VOLSAMPLE_FH_volume


VOLSAMPLE_FH_volume = _file_handler_class()
CLASSES = (VOLSAMPLE_OT_volume_import, VOLSAMPLE_OT_volume_reload) + (
    (VOLSAMPLE_FH_volume,) if VOLSAMPLE_FH_volume is not None else ())
MENUS = ((bpy.types.TOPBAR_MT_file_import, menu_import),)
