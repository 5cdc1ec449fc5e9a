"""bpy <-> numpy: meshes, selections, UV maps, colour attributes and images.

Every transfer is one ``foreach_get`` / ``foreach_set`` call (no per-vertex Python loop).
Shapes: vertices (N, 3), loop triangles (T, 3), per-loop UVs (L, 2), per-point colours (N, 4),
images (H, W, 4) float32 with row 0 the bottom row (Blender's and OpenGL's order).
"""
from __future__ import annotations

import numpy as np

import bpy


# ---------------------------------------------------------------------- mesh geometry
def mesh_vertices(mesh: bpy.types.Mesh) -> np.ndarray:
    """(N, 3) float64 vertex positions (object space)."""
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64)


def set_mesh_vertices(mesh: bpy.types.Mesh, positions) -> None:
    """Write (N, 3) positions back (N must match) and tag the mesh for redraw."""
    p = np.ascontiguousarray(positions, dtype=np.float32).reshape(-1)
    if p.size != len(mesh.vertices) * 3:
        raise ValueError(f"expected {len(mesh.vertices)} positions, got {p.size // 3}")
    mesh.vertices.foreach_set("co", p)
    mesh.update()


def mesh_triangles(mesh: bpy.types.Mesh) -> np.ndarray:
    """(T, 3) int64 vertex indices of the mesh's loop triangles (n-gons triangulated)."""
    mesh.calc_loop_triangles()
    tri = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", tri)
    return tri.reshape(-1, 3).astype(np.int64)


def mesh_loop_vertices(mesh: bpy.types.Mesh) -> np.ndarray:
    """(L,) int64: the vertex of each face corner (loop)."""
    lv = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", lv)
    return lv.astype(np.int64)


def mesh_from_arrays(name: str, vertices, faces) -> bpy.types.Mesh:
    """A new mesh datablock from (N, 3) vertices and (F, k) faces of equal size k."""
    v = np.ascontiguousarray(vertices, dtype=np.float32)
    f = np.ascontiguousarray(faces, dtype=np.int32)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(v))
    mesh.vertices.foreach_set("co", v.reshape(-1))
    k = f.shape[1]
    mesh.loops.add(f.size)
    mesh.loops.foreach_set("vertex_index", f.reshape(-1))
    mesh.polygons.add(len(f))
    mesh.polygons.foreach_set("loop_start", np.arange(0, f.size, k, dtype=np.int32))
    mesh.update(calc_edges=True)
    # bpy 5.0: the selection attributes that update() creates here are broken (foreach_set on
    # them crashes); drop them, Blender re-creates them on first use.
    for name in (".select_vert", ".select_edge", ".select_poly"):
        attr = mesh.attributes.get(name)
        if attr is not None:
            mesh.attributes.remove(attr)
    mesh.validate()
    return mesh


# ---------------------------------------------------------------------- selection
def vertex_selection(mesh: bpy.types.Mesh) -> np.ndarray:
    """(N,) bool selection of vertices (object mode data; flush edit mode first); read from the
    ``.select_vert`` attribute (none selected when the mesh has none, or one of another type)."""
    sel = np.zeros(len(mesh.vertices), dtype=bool)
    attr = mesh.attributes.get(".select_vert")
    if attr is not None and attr.data_type == "BOOLEAN" and attr.domain == "POINT":
        attr.data.foreach_get("value", sel)
    return sel


#: Blender's selection attributes (4.x/5.x): name, domain, and the element collection whose
#: ``select`` property writes them.
SELECTION_ATTRIBUTES = ((".select_vert", "POINT", "vertices"), (".select_edge", "EDGE", "edges"),
                        (".select_poly", "FACE", "polygons"))


def _write_boolean_attribute(mesh: bpy.types.Mesh, name: str, domain: str, collection: str,
                             flags) -> None:
    """Write ``flags`` into the BOOLEAN attribute ``name`` on ``domain``, replacing an attribute
    of that name with another type or domain.  (bpy 5.0's ``Mesh.from_pydata`` leaves
    ``.select_edge`` as an INT32_2D attribute, on which ``edges.foreach_set("select", ...)``
    writes booleans into the wrong storage and segfaults Blender.)"""
    attr = mesh.attributes.get(name)
    if attr is not None and (attr.data_type != "BOOLEAN" or attr.domain != domain):
        mesh.attributes.remove(attr)
        attr = None
    flags = np.ascontiguousarray(flags, dtype=bool)
    if attr is None:
        try:
            attr = mesh.attributes.new(name, "BOOLEAN", domain)
        except RuntimeError:  # a Blender that keeps the name for itself: no broken layer is left,
            getattr(mesh, collection).foreach_set("select", flags)  # so its property is safe
            return
    attr.data.foreach_set("value", flags)


def set_vertex_selection(mesh: bpy.types.Mesh, selected) -> None:
    """Select exactly the given vertices, and the edges/faces whose vertices are all selected.

    Written through the selection attributes (``SELECTION_ATTRIBUTES``), which is how Blender
    stores selection for every mesh, whatever made it (from_pydata, primitives, importers)."""
    sel = np.ascontiguousarray(selected, dtype=bool)
    if sel.shape != (len(mesh.vertices),):
        raise ValueError(f"expected {len(mesh.vertices)} selection flags, got {sel.shape}")
    ev = np.empty(len(mesh.edges) * 2, dtype=np.int32)
    mesh.edges.foreach_get("vertices", ev)
    lv = mesh_loop_vertices(mesh)
    starts = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", starts)
    face_sel = np.logical_and.reduceat(sel[lv], starts) if len(starts) else np.zeros(0, bool)
    edge_sel = sel[ev.reshape(-1, 2)].all(axis=1)
    for (name, domain, collection), flags in zip(SELECTION_ATTRIBUTES, (sel, edge_sel, face_sel)):
        _write_boolean_attribute(mesh, name, domain, collection, flags)
    mesh.update()


# ---------------------------------------------------------------------- UV maps
def uv_coordinates(mesh: bpy.types.Mesh, name: str | None = None) -> np.ndarray | None:
    """(L, 2) float32 per-loop UVs of map ``name`` (default: active), or None if absent."""
    layer = mesh.uv_layers.get(name) if name else mesh.uv_layers.active
    if layer is None:
        return None
    uv = np.empty(len(mesh.loops) * 2, dtype=np.float32)
    layer.data.foreach_get("uv", uv)
    return uv.reshape(-1, 2)


def set_uv_coordinates(mesh: bpy.types.Mesh, uv, name: str = "UVMap") -> bpy.types.MeshUVLoopLayer:
    """Write (L, 2) per-loop UVs into map ``name`` (created if missing)."""
    layer = mesh.uv_layers.get(name) or mesh.uv_layers.new(name=name)
    data = np.ascontiguousarray(uv, dtype=np.float32).reshape(-1)
    if data.size != len(mesh.loops) * 2:
        raise ValueError(f"expected {len(mesh.loops)} UVs, got {data.size // 2}")
    layer.data.foreach_set("uv", data)
    mesh.update()
    return layer


# ---------------------------------------------------------------------- attributes
def point_colours(mesh: bpy.types.Mesh, name: str) -> np.ndarray | None:
    """(N, 4) float32 per-vertex colours of attribute ``name``, or None if absent."""
    attr = mesh.color_attributes.get(name)
    if attr is None or attr.domain != "POINT":
        return None
    c = np.empty(len(mesh.vertices) * 4, dtype=np.float32)
    attr.data.foreach_get("color", c)
    return c.reshape(-1, 4)


def set_point_colours(mesh: bpy.types.Mesh, name: str, rgba, make_active: bool = True):
    """Write (N, 4) (or (N, 3)) per-vertex colours into a FLOAT_COLOR point attribute."""
    c = np.asarray(rgba, dtype=np.float32)
    if c.ndim != 2 or c.shape[0] != len(mesh.vertices) or c.shape[1] not in (3, 4):
        raise ValueError(f"expected ({len(mesh.vertices)}, 3|4) colours, got {c.shape}")
    if c.shape[1] == 3:
        c = np.concatenate([c, np.ones((len(c), 1), np.float32)], axis=1)
    attr = mesh.color_attributes.get(name)
    if attr is not None and (attr.domain != "POINT" or attr.data_type != "FLOAT_COLOR"):
        mesh.color_attributes.remove(attr)
        attr = None
    if attr is None:
        attr = mesh.color_attributes.new(name=name, type="FLOAT_COLOR", domain="POINT")
    attr.data.foreach_set("color", np.ascontiguousarray(c).reshape(-1))
    if make_active:
        mesh.color_attributes.active_color = attr
    mesh.update()
    return attr


def point_floats(mesh: bpy.types.Mesh, name: str) -> np.ndarray | None:
    """(N,) float32 values of a FLOAT point attribute (e.g. weights), or None."""
    attr = mesh.attributes.get(name)
    if attr is None or attr.domain != "POINT" or attr.data_type != "FLOAT":
        return None
    v = np.empty(len(mesh.vertices), dtype=np.float32)
    attr.data.foreach_get("value", v)
    return v


def set_point_floats(mesh: bpy.types.Mesh, name: str, values):
    """Write (N,) floats into a FLOAT point attribute (created if missing)."""
    v = np.ascontiguousarray(values, dtype=np.float32)
    if v.shape != (len(mesh.vertices),):
        raise ValueError(f"expected {len(mesh.vertices)} values, got {v.shape}")
    attr = mesh.attributes.get(name)
    if attr is None or attr.domain != "POINT" or attr.data_type != "FLOAT":
        if attr is not None:
            mesh.attributes.remove(attr)
        attr = mesh.attributes.new(name=name, type="FLOAT", domain="POINT")
    attr.data.foreach_set("value", v)
    mesh.update()
    return attr


# ---------------------------------------------------------------------- images
def image_from_array(name: str, rgba, *, colorspace: str = "Non-Color", alpha_mode: str = "PREMUL"):
    """Put a float32 (H, W, 4) array (row 0 = bottom) into the float image ``name``.

    An existing image of that name is updated in place (resized if needed), so panels, image
    editors and material nodes that show it keep working; so is one that was generated and then
    packed into the .blend (it becomes generated again). ``colorspace`` defaults to Non-Color
    so the pixels are shown and saved as computed (no view transform assumptions about data).
    """
    arr = np.asarray(rgba, dtype=np.float32)
    if arr.ndim != 3 or arr.shape[2] != 4:
        raise ValueError(f"expected an (H, W, 4) array, got {arr.shape}")
    h, w = arr.shape[:2]
    img = bpy.data.images.get(name)
    if (img is not None and img.is_float and img.source == "FILE" and img.packed_file is not None
            and not img.filepath_raw):  # generated data packed into the .blend: generated again
        img.source = "GENERATED"
    if img is not None and (not img.is_float or img.source != "GENERATED"):
        img.name = name + ".old"  # keep the user's non-float image untouched
        img = None
    if img is None:
        img = bpy.data.images.new(name, width=w, height=h, alpha=True, float_buffer=True)
    elif tuple(img.size) != (w, h):
        # Generated images reallocate their buffer when the generated size changes
        # (Image.scale() does not resize the pixel buffer in background mode).
        img.generated_width, img.generated_height = w, h
    img.colorspace_settings.name = colorspace
    img.alpha_mode = alpha_mode
    img.pixels.foreach_set(np.ascontiguousarray(arr).reshape(-1))
    img.update()
    return img


def array_from_image(img: bpy.types.Image) -> np.ndarray:
    """(H, W, 4) float32 pixels of an image (row 0 = bottom)."""
    w, h = img.size
    px = np.empty(w * h * 4, dtype=np.float32)
    img.pixels.foreach_get(px)
    return px.reshape(h, w, 4)


# ---------------------------------------------------------------------- vector attributes
def point_vectors(mesh: bpy.types.Mesh, name: str) -> np.ndarray | None:
    """(N, 3) float64 values of a FLOAT_VECTOR point attribute, or None if absent."""
    attr = mesh.attributes.get(name)
    if attr is None or attr.domain != "POINT" or attr.data_type != "FLOAT_VECTOR":
        return None
    v = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    attr.data.foreach_get("vector", v)
    return v.reshape(-1, 3).astype(np.float64)


def set_point_vectors(mesh: bpy.types.Mesh, name: str, vectors):
    """Write (N, 3) vectors into a FLOAT_VECTOR point attribute (created if missing)."""
    v = np.ascontiguousarray(vectors, dtype=np.float32)
    if v.shape != (len(mesh.vertices), 3):
        raise ValueError(f"expected ({len(mesh.vertices)}, 3) vectors, got {v.shape}")
    attr = mesh.attributes.get(name)
    if attr is None or attr.domain != "POINT" or attr.data_type != "FLOAT_VECTOR":
        if attr is not None:
            mesh.attributes.remove(attr)
        attr = mesh.attributes.new(name=name, type="FLOAT_VECTOR", domain="POINT")
    attr.data.foreach_set("vector", v.reshape(-1))
    mesh.update()
    return attr


def shape_key_positions(mesh: bpy.types.Mesh, name: str) -> np.ndarray | None:
    """(N, 3) float64 positions of shape key ``name``, or None if the mesh has no such key."""
    keys = mesh.shape_keys
    block = keys.key_blocks.get(name) if keys is not None else None
    if block is None:
        return None
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    block.data.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64)


def set_shape_key_positions(block: bpy.types.ShapeKey, positions) -> None:
    """Write (N, 3) positions into a shape key block."""
    p = np.ascontiguousarray(positions, dtype=np.float32).reshape(-1)
    if p.size != len(block.data) * 3:
        raise ValueError(f"expected {len(block.data)} positions, got {p.size // 3}")
    block.data.foreach_set("co", p)


def polygon_loop_starts(mesh: bpy.types.Mesh) -> np.ndarray:
    """(F,) int64 first loop of each polygon (for per-face reductions over loops)."""
    starts = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", starts)
    return starts.astype(np.int64)
