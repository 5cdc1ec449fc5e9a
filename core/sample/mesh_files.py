"""Triangle-mesh files for SAMPLE (thesis 4.1 input): OBJ, PLY, STL, OFF.

``load_mesh(path)`` returns (vertices (N, 3) float64, faces (F, 3) int64) in the file's vertex
order; every problem is a ``MeshError`` whose one-line message names the file and says what is
wrong.  Reading is trimesh's (``process=False``, so nothing is merged or reordered) where trimesh
reads the file as written; the cases it does not read are handled here:

* PLY: the header is checked against the file size before anything is allocated (a header that
  declares 10^12 vertices is an error, not a MemoryError), and triangle strips (a ``tristrips``
  element, -1 restarting a strip, as range scanners write them) are decoded into triangles with
  alternating orientation (the strip's winding), degenerate stitching triangles dropped;
* STL: a binary file's triangle count (bytes 80-84) must agree with its size (84 + 50 x count
  bytes); when it does not, the message gives both (a truncated or padded file, not "no triangles");
* OFF: read here (trimesh 4 rejects files whose faces have different vertex counts): comments,
  the counts on the first line or the next, per-vertex and per-face colours after the
  coordinates / indices, polygons of any size (fan-triangulated, like Blender's and trimesh's
  OBJ import of convex n-gons);
* OBJ: quads and n-gons are triangulated by trimesh; a file with vertices and no faces is
  reported as a point cloud.
"""
from __future__ import annotations

import os
import re

import numpy as np

__all__ = ["MeshError", "MESH_EXTENSIONS", "load_mesh", "triangle_strips", "fan_triangles"]

MESH_EXTENSIONS = (".obj", ".ply", ".stl", ".off")


class MeshError(ValueError):
    """Bad mesh input: the message names the source and the problem."""


# ----------------------------------------------------------------------------------- polygons
def fan_triangles(polygons) -> np.ndarray:
    """(F, 3) int64 triangles of polygons (sequences of vertex indices, any size >= 3) by fans
    from each polygon's first vertex; polygons with fewer than 3 vertices are skipped."""
    out = []
    by_size = {}
    for poly in polygons:
        by_size.setdefault(len(poly), []).append(poly)
    for size, polys in by_size.items():
        if size < 3:
            continue
        p = np.asarray(polys, dtype=np.int64)
        for k in range(1, size - 1):
            out.append(np.stack([p[:, 0], p[:, k], p[:, k + 1]], axis=1))
    return np.concatenate(out) if out else np.zeros((0, 3), np.int64)


def triangle_strips(strips) -> np.ndarray:
    """(F, 3) int64 triangles of triangle strips (each a sequence of vertex indices; -1 restarts
    the strip).  Triangle k of a strip is (s_k, s_k+1, s_k+2) for even k and (s_k+1, s_k, s_k+2)
    for odd k (one winding for the whole strip); triangles with a repeated vertex (the stitches
    between strips) are dropped."""
    out = []
    for strip in strips:
        s = np.asarray(strip, dtype=np.int64).ravel()
        cuts = np.flatnonzero(s < 0)
        for part in np.split(s, cuts):
            part = part[part >= 0]
            if len(part) < 3:
                continue
            a, b, c = part[:-2], part[1:-1], part[2:]
            odd = (np.arange(len(a)) % 2) == 1
            tri = np.stack([np.where(odd, b, a), np.where(odd, a, b), c], axis=1)
            keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
            out.append(tri[keep])
    return np.concatenate(out) if out else np.zeros((0, 3), np.int64)


# ----------------------------------------------------------------------------------- PLY
_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2,
              "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4,
              "double": 8, "float64": 8}


def _ply_header(path, size):
    """[(element, count, [(property, fixed size or None for lists, smallest list size)])],
    format, header bytes; MeshError for a header that cannot be right for a file of ``size``."""
    with open(path, "rb") as fh:
        head = fh.read(65536)
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        raise MeshError(f"{path}: not a PLY file (no 'ply' magic line or no 'end_header' in the "
                        "first 64 KiB)")
    newline = head.find(b"\n", end)
    header_bytes = (newline + 1) if newline >= 0 else len(head)
    lines = head[:end].decode("ascii", errors="replace").splitlines()
    fmt = "ascii"
    elements = []
    for line in lines[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) >= 3:
            try:
                count = int(words[2])
            except ValueError:
                raise MeshError(f"{path}: PLY element {words[1]!r} has a bad count {words[2]!r}") from None
            if count < 0:
                raise MeshError(f"{path}: PLY element {words[1]!r} has a negative count {count}")
            elements.append((words[1], count, []))
        elif words[0] == "property" and elements:
            if len(words) >= 5 and words[1] == "list":
                elements[-1][2].append((words[-1], None, _PLY_SIZES.get(words[2], 1)))
            elif len(words) >= 3:
                elements[-1][2].append((words[-1], _PLY_SIZES.get(words[1]), 0))
    # the smallest body this header allows: binary items have their sizes (a list at least its
    # count field), ASCII items at least one digit and a separator
    need = 0
    for name, count, props in elements:
        if fmt == "ascii":
            per = 2 * max(len(props), 1)
        else:
            per = sum((s if s is not None else lst) for _, s, lst in props)
        need += count * per
    body = size - header_bytes
    if need > body:
        counts = ", ".join(f"element {name} {count}" for name, count, _ in elements)
        raise MeshError(f"{path}: the PLY header declares {counts}, which needs at least {need} "
                        f"bytes of data, but the file has {body} after its header (truncated "
                        "or corrupt header)")
    return elements, fmt


def _list_rows(data):
    """Rows of a PLY list property as trimesh returns them (2-D array, object array of arrays,
    or a structured array of (count, values))."""
    if isinstance(data, np.ndarray) and data.dtype.names and len(data.dtype.names) == 2:
        count_name, values_name = data.dtype.names
        return [np.asarray(r[values_name]).ravel()[: int(r[count_name])] for r in data]
    if isinstance(data, np.ndarray) and data.dtype != object and data.ndim == 2:
        return list(data)
    return [np.asarray(r).ravel() for r in data]


def _load_ply(path):
    import trimesh.exchange.ply as ply

    elements, _ = _ply_header(path, os.path.getsize(path))
    declared = {name: count for name, count, _ in elements}
    try:
        with open(path, "rb") as fh:
            kwargs = ply.load_ply(fh, skip_materials=True)
    except Exception as exc:  # trimesh raises many types for broken bodies
        raise MeshError(f"{path}: cannot read PLY ({type(exc).__name__}: {exc})") from None
    vertices = np.asarray(kwargs.get("vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
    faces = kwargs.get("faces")
    faces = np.zeros((0, 3), np.int64) if faces is None else np.asarray(faces)
    raw = (kwargs.get("metadata") or {}).get("_ply_raw") or {}
    if faces.size == 0 and "tristrips" in raw:
        data = raw["tristrips"].get("data")
        values = data["vertex_indices"] if data is not None and "vertex_indices" in (
            data.dtype.names or () if isinstance(data, np.ndarray) else data) else None
        if values is None:
            raise MeshError(f"{path}: PLY tristrips element without a vertex_indices list")
        faces = triangle_strips(_list_rows(values))
    elif faces.size and faces.ndim == 2 and faces.shape[1] != 3:
        faces = fan_triangles(faces.tolist())
    elif faces.size and faces.dtype == object:
        faces = fan_triangles([list(f) for f in faces])
    if len(vertices) != declared.get("vertex", len(vertices)):
        raise MeshError(f"{path}: the PLY header declares {declared['vertex']} vertices, the file "
                        f"holds {len(vertices)}")
    return vertices, np.asarray(faces, dtype=np.int64).reshape(-1, 3), declared


# ----------------------------------------------------------------------------------- STL
def _check_stl(path, size):
    """A binary STL's count must match its size; ASCII STL (starts with 'solid', says 'facet')
    passes.  Raises MeshError with both numbers."""
    with open(path, "rb") as fh:
        head = fh.read(84)
        probe = head + fh.read(2048)
    if size >= 84:
        count = int.from_bytes(head[80:84], "little")
        if 84 + 50 * count == size:
            return "binary"
    if probe.lstrip().lower().startswith(b"solid") and (b"facet" in probe.lower() or size < 2048):
        return "ascii"
    if size < 84:
        raise MeshError(f"{path}: {size} bytes: too short for a binary STL (80-byte header and a "
                        "triangle count) and not an ASCII STL")
    room = (size - 84) / 50
    raise MeshError(f"{path}: binary STL header says {count} triangles ({84 + 50 * count} bytes) "
                    f"but the file has {size} bytes (room for {room:g} triangles): truncated or "
                    "corrupt file")


# ----------------------------------------------------------------------------------- OFF
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$|^[+-]?(nan|inf)$", re.IGNORECASE)


def _load_off(path):
    with open(path, "rb") as fh:
        text = fh.read()
    if b"\0" in text[:4096]:
        raise MeshError(f"{path}: binary OFF is not supported (save it as text OFF)")
    lines = []
    for raw in text.decode("utf-8", errors="replace").splitlines():
        line = raw.split("#", 1)[0].strip()
        if line:
            lines.append(line)
    if not lines:
        raise MeshError(f"{path}: empty OFF file")
    first = lines[0].split()
    keyword = first[0]
    if not keyword.upper().endswith("OFF"):
        raise MeshError(f"{path}: not an OFF file (first word {keyword!r}, expected OFF)")
    prefix = keyword[:-3]
    if "4" in prefix or "n" in prefix:
        raise MeshError(f"{path}: {keyword} (a 4-D or n-D OFF) is not a surface mesh in 3-D")
    rest = first[1:]
    k = 1
    if len(rest) < 2:
        if len(lines) < 2:
            raise MeshError(f"{path}: OFF file without vertex and face counts")
        rest, k = lines[1].split(), 2
    try:
        nv, nf = int(rest[0]), int(rest[1])
    except (ValueError, IndexError):
        raise MeshError(f"{path}: bad OFF counts line {' '.join(rest)!r}") from None
    if nv < 0 or nf < 0:
        raise MeshError(f"{path}: negative OFF counts ({nv} vertices, {nf} faces)")
    if k + nv + nf > len(lines):
        raise MeshError(f"{path}: OFF header declares {nv} vertices and {nf} faces, the file has "
                        f"{len(lines) - k} data lines")
    vertex_lines = lines[k:k + nv]
    try:
        cols = [ln.split()[:3] for ln in vertex_lines]
        vertices = np.array(cols, dtype=np.float64).reshape(-1, 3)
    except ValueError:
        bad = next(i for i, c in enumerate(cols) if len(c) < 3 or not all(_NUMBER.match(x) for x in c))
        raise MeshError(f"{path}: OFF vertex {bad} is not three numbers: "
                        f"{vertex_lines[bad][:60]!r}") from None
    polygons = []
    for i, ln in enumerate(lines[k + nv:k + nv + nf]):
        words = ln.split()
        try:
            n = int(words[0])
            poly = [int(w) for w in words[1:1 + n]]
        except ValueError:
            raise MeshError(f"{path}: OFF face {i} is not a vertex count and indices: "
                            f"{ln[:60]!r}") from None
        if n < 0 or len(poly) != n:
            raise MeshError(f"{path}: OFF face {i} says {n} vertices but lists {len(poly)}")
        polygons.append(poly)
    faces = fan_triangles(polygons)
    return vertices, faces


# ----------------------------------------------------------------------------------- entry
def load_mesh(path):
    """Read a triangle mesh (.obj, .ply, .stl, .off); returns (vertices, faces) in the file's
    vertex order.  Raises ``MeshError`` naming the file on any problem (see the module docstring)."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in MESH_EXTENSIONS:
        raise MeshError(f"{path}: unsupported mesh format {ext!r} (expected one of "
                        f"{', '.join(MESH_EXTENSIONS)})")
    if not os.path.isfile(path):
        raise MeshError(f"{path}: no such file")
    size = os.path.getsize(path)
    if size == 0:
        raise MeshError(f"{path}: empty file")
    declared = {}
    if ext == ".off":
        vertices, faces = _load_off(path)
    elif ext == ".ply":
        vertices, faces, declared = _load_ply(path)
    else:
        if ext == ".stl":
            _check_stl(path, size)
        import trimesh

        try:
            loaded = trimesh.load(path, process=False)
        except Exception as exc:  # trimesh raises many exception types for bad files
            raise MeshError(f"{path}: cannot read mesh ({type(exc).__name__}: {exc})") from None
        if isinstance(loaded, trimesh.Scene):
            meshes = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
            clouds = [g for g in loaded.geometry.values() if isinstance(g, trimesh.PointCloud)]
            if meshes:
                loaded = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
            elif clouds:
                loaded = clouds[0]
        if isinstance(loaded, trimesh.PointCloud):
            raise MeshError(f"{path}: a point cloud ({len(loaded.vertices)} vertices, no faces): "
                            "SAMPLE needs a triangle mesh")
        vertices = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64)
        faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.int64)
    vertices = vertices.reshape(-1, 3)
    faces = faces.reshape(-1, 3)
    if len(faces) == 0:
        if len(vertices):
            raise MeshError(f"{path}: a point cloud ({len(vertices)} vertices, no faces): SAMPLE "
                            "needs a triangle mesh")
        what = ", ".join(f"{c} {n}" for n, c in declared.items()) if declared else "nothing"
        raise MeshError(f"{path}: no vertices and no triangles in file (read: {what})")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f"{path}: face indices out of range [0, {len(vertices)}) (min "
                        f"{faces.min()}, max {faces.max()})")
    return vertices, faces
