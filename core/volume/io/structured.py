"""Legacy VTK structured datasets: STRUCTURED_POINTS, STRUCTURED_GRID, RECTILINEAR_GRID.

Our own parser (meshio does not read these), for ASCII and BINARY (big-endian) files:
``DIMENSIONS``, ``ORIGIN``, ``SPACING``/``ASPECT_RATIO``, ``POINTS``, ``X/Y/Z_COORDINATES``,
then ``POINT_DATA``/``CELL_DATA`` sections with ``SCALARS`` (+ ``LOOKUP_TABLE``), ``FIELD``,
``VECTORS``, ``NORMALS``, ``TENSORS``, ``TEXTURE_COORDINATES``, ``COLOR_SCALARS``,
``GLOBAL_IDS``/``PEDIGREE_IDS`` and ``METADATA`` blocks. STRUCTURED_POINTS gives a
:class:`RegularVolume`; STRUCTURED_GRID (and a non-uniform RECTILINEAR_GRID) a
:class:`CurvilinearVolume`. Cell data becomes point data by averaging the cells around each point.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..model import CurvilinearVolume, RegularVolume, VolumeError
from ._common import ByteCursor, fail, grid_scalars, index_values, printable, read_bytes, read_head, spatial_dims

#: Legacy VTK type names -> numpy dtypes (binary data is big-endian).
VTK_TYPES = {
    "unsigned_char": "u1", "char": "i1", "signed_char": "i1", "unsigned_short": "u2", "short": "i2",
    "unsigned_int": "u4", "int": "i4", "unsigned_long": "u8", "long": "i8", "float": "f4",
    "double": "f8", "vtktypeint64": "i8", "vtktypeuint64": "u8", "vtkidtype": "i8",
    "vtktypeint32": "i4", "vtktypeuint32": "u4",
}

STRUCTURED_KINDS = ("STRUCTURED_POINTS", "STRUCTURED_GRID", "RECTILINEAR_GRID")


def legacy_dataset_kind(path, data: bytes | None = None) -> str:
    """The DATASET keyword of a legacy VTK file (e.g. ``UNSTRUCTURED_GRID``)."""
    if data is None:
        data = read_head(path, 4096)
    cur = ByteCursor(path, data)
    first = cur.raw_line()
    if first is None or not first.lower().startswith(b"# vtk datafile"):
        raise fail(path, "not a legacy VTK file (first line must be '# vtk DataFile Version x.x')")
    cur.raw_line()  # title
    cur.line()  # ASCII / BINARY
    line = cur.line()
    if line is None:
        raise fail(path, "truncated header: no DATASET line")
    words = line.split()
    if len(words) < 2 or words[0].upper() != b"DATASET":
        raise fail(path, f"expected 'DATASET <type>' on line 4, got {line[:60]!r}")
    return words[1].decode("ascii", "replace").upper()


class _Legacy:
    def __init__(self, path: Path, data: bytes):
        self.path = path
        self.cur = ByteCursor(path, data)
        self.binary = False

    def values(self, count: int, vtk_type: str, what: str) -> np.ndarray:
        t = vtk_type.lower()
        if t == "bit":
            raise fail(self.path, f"{what}: the 'bit' data type is not supported")
        if t not in VTK_TYPES:
            raise fail(self.path, f"{what}: unknown data type {vtk_type!r}")
        if count < 0:
            raise fail(self.path, f"{what}: negative value count {count}")
        if self.binary:
            return self.cur.binary_values(count, np.dtype(">" + VTK_TYPES[t]), what)
        return self.cur.ascii_values(count, what)

    def uchar_or_float(self, count: int, what: str) -> np.ndarray:
        return self.values(count, "unsigned_char" if self.binary else "float", what)

    def words(self, what: str) -> list[str]:
        line = self.cur.line()
        if line is None:
            raise fail(self.path, f"truncated: expected {what}")
        return line.decode("latin-1").split()

    def int_(self, word: str, what: str) -> int:
        try:
            v = int(word)
        except ValueError:
            raise fail(self.path, f"{what} must be an integer, got {printable(word)!r}") from None
        if v < 0:
            raise fail(self.path, f"{what} must be 0 or more, got {v}")
        if v > len(self.cur.data):  # every count here is of values that take at least a byte
            raise fail(self.path, f"the header declares a {what} of {v:,}, more than the "
                                  f"{len(self.cur.data):,} bytes of the file can hold")
        return v


class LegacyFile:
    """What a legacy VTK file declares, parsed (:func:`parse_legacy`): the dataset ``kind``,
    ``dims`` / ``origin`` / ``spacing`` / ``points`` / ``coords`` (structured), ``cells`` /
    ``cell_types`` (unstructured: ``cells`` is ``(connectivity, offsets)`` with VTK XML's
    end-offsets), and the ``point_arrays`` / ``cell_arrays`` as ``[(name, (count, components))]``."""

    def __init__(self, path: Path):
        self.path = path
        self.kind = ""
        self.dims = None
        self.origin = (0.0, 0.0, 0.0)
        self.spacing = (1.0, 1.0, 1.0)
        self.points = None
        self.coords: dict[str, np.ndarray] = {}
        self.cells = None
        self.cell_types = None
        self.point_arrays: list = []
        self.cell_arrays: list = []


def _legacy_cells(r: "_Legacy", words, cur) -> tuple[np.ndarray, np.ndarray]:
    """``CELLS n size`` (VTK <= 4.2: per cell its vertex count then its vertices) or VTK 5.1's
    ``CELLS n+1 m`` + ``OFFSETS`` + ``CONNECTIVITY``. Returns ``(connectivity, offsets)`` where
    ``offsets[i]`` ends cell ``i`` (the per-cell counts of the old layout are kept in the offsets:
    see :func:`legacy_cell_arrays`)."""
    path = r.path
    if len(words) < 3:
        raise fail(path, "CELLS needs a cell count and a size")
    n, size = r.int_(words[1], "CELLS count"), r.int_(words[2], "CELLS size")
    save = cur.pos
    nxt = cur.line()
    if nxt is not None and nxt.upper().startswith(b"OFFSETS"):  # VTK 5.1
        ow = nxt.decode("latin-1").split()
        offsets = index_values(path, r.values(n, ow[1] if len(ow) > 1 else "vtktypeint64", "OFFSETS"), "OFFSETS")
        cw = r.words("CONNECTIVITY line")
        if cw[0].upper() != "CONNECTIVITY":
            raise fail(path, f"expected CONNECTIVITY after OFFSETS, got {' '.join(cw)[:60]!r}")
        conn = index_values(path, r.values(size, cw[1] if len(cw) > 1 else "vtktypeint64", "CONNECTIVITY"), "CONNECTIVITY")
        if n < 1 or offsets[0] != 0 or np.any(np.diff(offsets) < 0) or offsets[-1] != size:
            raise fail(path, f"CELLS: OFFSETS must rise from 0 to the connectivity size {size:,}")
        return conn, offsets[1:]
    cur.pos = save
    flat = index_values(path, r.values(size, "int", "CELLS"), "CELLS")
    return flat, np.array([-1, n], dtype=np.int64)  # marker: old layout, n cells


def legacy_cell_arrays(path, flat: np.ndarray, n: int, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The old ``CELLS`` layout ``[k, v0 .. vk-1, k, ...]`` as (connectivity, end offsets).
    ``nodes``: the vertex count each cell's type fixes (0 where the type allows any)."""
    if len(nodes) != n:
        raise fail(path, f"CELL_TYPES has {len(nodes):,} values, CELLS declares {n:,} cells")
    if np.all(nodes > 0):
        starts = np.concatenate([[0], np.cumsum(nodes + 1)[:-1]]).astype(np.int64)
        if n and (starts[-1] + nodes[-1] + 1 != len(flat)):
            raise fail(path, f"CELLS: {n:,} cells of their types take {int(starts[-1] + nodes[-1] + 1):,} "
                             f"values, the CELLS size is {len(flat):,}")
        counts = flat[starts] if n else np.zeros(0, np.int64)
        bad = np.flatnonzero(counts != nodes)
        if bad.size:
            i = int(bad[0])
            raise fail(path, f"CELLS: cell {i} lists {int(counts[i])} vertices, its type has {int(nodes[i])}")
    else:  # some cells of a type with any number of vertices (polygons, polylines): walk them
        starts = np.empty(n, dtype=np.int64)
        pos = 0
        for i in range(n):
            if pos >= len(flat):
                raise fail(path, f"CELLS: the values end at cell {i} of {n:,}")
            starts[i] = pos
            pos += int(flat[pos]) + 1
            if flat[starts[i]] < 0:
                raise fail(path, f"CELLS: cell {i} has a negative vertex count")
        if pos != len(flat):
            raise fail(path, f"CELLS: {n:,} cells take {pos:,} values, the CELLS size is {len(flat):,}")
        counts = flat[starts]
    keep = np.ones(len(flat), dtype=bool)
    keep[starts] = False
    return flat[keep], np.cumsum(counts).astype(np.int64)


def parse_legacy(path, data: bytes) -> LegacyFile:
    """Parse a legacy ``.vtk`` file (STRUCTURED_POINTS / STRUCTURED_GRID / RECTILINEAR_GRID /
    UNSTRUCTURED_GRID, ASCII or BINARY). Every count is checked against the bytes left before
    its values are read."""
    path = Path(path)
    r = _Legacy(path, data)
    cur = r.cur
    out = LegacyFile(path)
    first = cur.raw_line()
    if first is None or not first.lower().startswith(b"# vtk datafile"):
        raise fail(path, "not a legacy VTK file (first line must be '# vtk DataFile Version x.x')")
    if cur.raw_line() is None:
        raise fail(path, "truncated header")
    fmt = cur.line()
    if fmt is None:
        raise fail(path, "truncated header: no ASCII/BINARY line")
    fmt_u = fmt.strip().upper()
    if fmt_u not in (b"ASCII", b"BINARY"):
        raise fail(path, f"line 3 must be ASCII or BINARY, got {fmt[:40]!r}")
    r.binary = fmt_u == b"BINARY"
    w = r.words("DATASET line")
    if len(w) < 2 or w[0].upper() != "DATASET":
        raise fail(path, f"expected 'DATASET <type>', got {' '.join(w)[:60]!r}")
    kind = out.kind = w[1].upper()
    if kind not in STRUCTURED_KINDS + ("UNSTRUCTURED_GRID",):
        raise fail(path, f"dataset {kind} is not a volume")
    point_arrays, cell_arrays = out.point_arrays, out.cell_arrays
    section = None  # "point" | "cell"
    section_count = 0

    def floats3(words, what):
        if len(words) < 4:
            raise fail(path, f"{what} needs three numbers")
        try:
            v = tuple(float(x) for x in words[1:4])
        except ValueError:
            raise fail(path, f"{what} must be numbers, got {' '.join(words[1:4])!r}") from None
        if not all(np.isfinite(v)):
            raise fail(path, f"{what} is not finite")
        return v

    while True:
        line = cur.line()
        if line is None:
            break
        words = line.decode("latin-1").split()
        key = words[0].upper()
        if key == "DIMENSIONS":
            if len(words) < 4:
                raise fail(path, "DIMENSIONS needs three integers")
            out.dims = spatial_dims(path, [r.int_(x, "DIMENSIONS") for x in words[1:4]])
        elif key == "ORIGIN":
            out.origin = floats3(words, "ORIGIN")
        elif key in ("SPACING", "ASPECT_RATIO"):
            out.spacing = floats3(words, key)
        elif key == "POINTS":
            if len(words) < 3:
                raise fail(path, "POINTS needs a count and a type")
            n = r.int_(words[1], "POINTS count")
            out.points = r.values(3 * n, words[2], "POINTS").reshape(n, 3)
        elif key in ("X_COORDINATES", "Y_COORDINATES", "Z_COORDINATES"):
            if len(words) < 3:
                raise fail(path, f"{key} needs a count and a type")
            n = r.int_(words[1], f"{key} count")
            out.coords[key[0]] = r.values(n, words[2], key)
        elif key == "CELLS" and kind == "UNSTRUCTURED_GRID":
            out.cells = _legacy_cells(r, words, cur)
        elif key == "CELL_TYPES":
            if len(words) < 2:
                raise fail(path, "CELL_TYPES needs a count")
            n = r.int_(words[1], "CELL_TYPES count")
            out.cell_types = index_values(path, r.values(n, "int", "CELL_TYPES"), "CELL_TYPES")
        elif key in ("POINT_DATA", "CELL_DATA"):
            if len(words) < 2:
                raise fail(path, f"{key} needs a count")
            section = "point" if key == "POINT_DATA" else "cell"
            section_count = r.int_(words[1], f"{key} count")
        elif key == "SCALARS":
            if section is None:
                raise fail(path, "SCALARS before POINT_DATA/CELL_DATA")
            if len(words) < 3:
                raise fail(path, "SCALARS needs a name and a type")
            ncomp = r.int_(words[3], "SCALARS components") if len(words) > 3 else 1
            if not 1 <= ncomp <= 4:
                raise fail(path, f"SCALARS {words[1]!r}: {ncomp} components (1 to 4 allowed)")
            save = cur.pos
            nxt = cur.line()
            if nxt is None or not nxt.upper().startswith(b"LOOKUP_TABLE"):
                cur.pos = save
            vals = r.values(section_count * ncomp, words[2], f"SCALARS {words[1]}")
            (point_arrays if section == "point" else cell_arrays).append((words[1], vals.reshape(section_count, ncomp)))
        elif key == "LOOKUP_TABLE":
            if len(words) < 3:
                raise fail(path, "LOOKUP_TABLE definition needs a name and a size")
            r.uchar_or_float(4 * r.int_(words[2], "LOOKUP_TABLE size"), "LOOKUP_TABLE")
        elif key == "COLOR_SCALARS":
            if section is None or len(words) < 3:
                raise fail(path, "COLOR_SCALARS needs a section, a name and a count")
            nv = r.int_(words[2], "COLOR_SCALARS components")
            r.uchar_or_float(section_count * nv, "COLOR_SCALARS")
        elif key in ("VECTORS", "NORMALS", "TENSORS", "TENSORS6"):
            if section is None or len(words) < 3:
                raise fail(path, f"{key} needs a section, a name and a type")
            per = {"VECTORS": 3, "NORMALS": 3, "TENSORS": 9, "TENSORS6": 6}[key]
            vals = r.values(section_count * per, words[2], f"{key} {words[1]}")
            (point_arrays if section == "point" else cell_arrays).append((words[1], vals.reshape(section_count, per)))
        elif key == "TEXTURE_COORDINATES":
            if section is None or len(words) < 4:
                raise fail(path, "TEXTURE_COORDINATES needs a section, a name, a dimension and a type")
            r.values(section_count * r.int_(words[2], "texture dimension"), words[3], key)
        elif key in ("GLOBAL_IDS", "PEDIGREE_IDS"):
            if section is None or len(words) < 3:
                raise fail(path, f"{key} needs a section, a name and a type")
            r.values(section_count, words[2], key)
        elif key == "FIELD":
            if len(words) < 3:
                raise fail(path, "FIELD needs a name and an array count")
            narr = r.int_(words[2], "FIELD array count")
            for _ in range(narr):
                aw = r.words("FIELD array header")
                if aw[0].upper() == "NULL_ARRAY":
                    continue
                if len(aw) < 4:
                    raise fail(path, f"FIELD array header must be 'name components tuples type', got {' '.join(aw)[:60]!r}")
                nc, nt = r.int_(aw[1], "FIELD components"), r.int_(aw[2], "FIELD tuples")
                vals = r.values(nc * nt, aw[3], f"FIELD array {aw[0]}")
                if section is not None and nt == section_count and nc >= 1:
                    (point_arrays if section == "point" else cell_arrays).append((aw[0], vals.reshape(nt, nc)))
        elif key in ("METADATA", "INFORMATION"):
            while True:
                ml = cur.raw_line()
                if ml is None or ml == b"":
                    break
        else:
            word = printable(words[0])
            if word != words[0] or not word.replace("_", "").isalpha():
                raise fail(path, f"data at byte {cur.pos:,} where a keyword (POINTS, CELLS, POINT_DATA, "
                                 "SCALARS, ...) should be: a count before it is wrong, or the file is corrupt")
            raise fail(path, f"unexpected keyword {word[:40]!r} at byte {cur.pos:,}")
    return out


def read_legacy_structured(path, *, field=None, mask_nonfinite: bool = False, name: str | None = None):
    """Read a legacy STRUCTURED_POINTS / STRUCTURED_GRID / RECTILINEAR_GRID ``.vtk`` file."""
    path = Path(path)
    lf = parse_legacy(path, read_bytes(path))
    kind = lf.kind
    if kind not in STRUCTURED_KINDS:
        raise fail(path, f"dataset {kind} is not a structured grid")
    dims, origin, spacing, points, coords = lf.dims, lf.origin, lf.spacing, lf.points, lf.coords
    point_arrays, cell_arrays = lf.point_arrays, lf.cell_arrays
    if dims is None:
        raise fail(path, "no DIMENSIONS line")
    nx, ny, nz = dims
    npts = nx * ny * nz
    ncells = max(nx - 1, 1) * max(ny - 1, 1) * max(nz - 1, 1)
    for k, v in point_arrays:
        if len(v) != npts:
            raise fail(path, f"POINT_DATA array {k!r} has {len(v)} values, grid {nx}x{ny}x{nz} has {npts} points")
    for k, v in cell_arrays:
        if len(v) != ncells:
            raise fail(path, f"CELL_DATA array {k!r} has {len(v)} values, the grid has {ncells} cells")
    scalars, fname = grid_scalars(path, dims, point_arrays, cell_arrays, field, mask_nonfinite)
    nm = name or path.stem

    if kind == "STRUCTURED_POINTS":
        if min(spacing) <= 0:
            raise fail(path, f"SPACING must be positive, got {spacing}")
        return RegularVolume(dims, spacing, origin, scalars, name=nm, source=str(path), field_name=fname)
    if kind == "STRUCTURED_GRID":
        if points is None:
            raise fail(path, "STRUCTURED_GRID without POINTS")
        if len(points) != npts:
            raise fail(path, f"POINTS has {len(points)} points, DIMENSIONS {nx}x{ny}x{nz} needs {npts}")
        if not np.all(np.isfinite(points)):
            raise fail(path, "POINTS contain NaN or infinite values")
        return CurvilinearVolume(dims, points, scalars, name=nm, source=str(path), field_name=fname)
    # RECTILINEAR_GRID
    axes = []
    for ax, n in zip("XYZ", dims):
        c = coords.get(ax)
        if c is None:
            raise fail(path, f"RECTILINEAR_GRID without {ax}_COORDINATES")
        c = np.asarray(c, dtype=np.float64)
        if len(c) != n:
            raise fail(path, f"{ax}_COORDINATES has {len(c)} values, DIMENSIONS needs {n}")
        if not np.all(np.isfinite(c)):
            raise fail(path, f"{ax}_COORDINATES contain NaN or infinite values")
        axes.append(c)
    uniform = all(
        len(c) < 3 or np.allclose(np.diff(c), (c[-1] - c[0]) / (len(c) - 1), rtol=1e-6, atol=0) for c in axes
    ) and all(len(c) < 2 or c[-1] > c[0] for c in axes)
    if uniform:
        sp = tuple(float((c[-1] - c[0]) / (len(c) - 1)) if len(c) > 1 else 1.0 for c in axes)
        return RegularVolume(dims, sp, tuple(float(c[0]) for c in axes), scalars, name=nm,
                             source=str(path), field_name=fname)
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    return CurvilinearVolume(dims, pts, scalars, name=nm, source=str(path), field_name=fname)


__all__ = ["read_legacy_structured", "legacy_dataset_kind", "VolumeError"]
