"""Unstructured grids in legacy VTK ``.vtk`` and XML ``.vtu`` files (thesis 3.4, 5).

Our own parsers (:func:`.structured.parse_legacy`, :func:`.vti.read_xml_unstructured`) rather than
meshio's readers: meshio allocates what a header declares before checking the file holds it,
ends the process (``sys.exit``) on some parse errors and reports numpy's messages; these check
every count against the file's bytes and memory first and say what is wrong (issue 17).
meshio still writes (:func:`write_unstructured`).

Cells (VTK cell type ids): tetrahedra as they are; hexahedra, voxels, wedges and pyramids split
into conforming tetrahedra (:func:`..tetrahedralize.split_cells`, global smallest-vertex diagonal
rule); quadratic and other higher-order Lagrange-free cells (tetra10, hexahedron20/24/27,
wedge12/15/18, pyramid13/19) reduced to their corner vertices, counted in
``TetVolume.reduced_cells`` and ``dropped_nodes`` and said in a warning. Vertices, lines and
surface cells (boundary markers) are skipped with a warning; any other 3-D cell type (polyhedron,
prisms with 5 or 6 sides, Lagrange/Bezier cells, ...) is an error.

Scalars: a point-data array chosen by name or index (default: the first one-component point
array). Cell data is turned into point data by averaging the cells around each vertex weighted
by their volume (with a warning). Multi-component arrays give their magnitude (with a warning).
Unreferenced points are dropped (counted in the warning).
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..memory import TET_BYTES, check_memory
from ..model import TetVolume, check_coordinates, reduction_note
from ..tetrahedralize import CELL_SIZES, LINEARISED, TETS_PER_CELL, split_cells
from ._common import choose_field, fail, read_bytes, to_scalar

#: VTK cell type id -> (name, vertices (0: any number), dimension). From VTK's vtkCellType.h.
VTK_CELLS = {
    0: ("empty", 0, 0), 1: ("vertex", 1, 0), 2: ("poly_vertex", 0, 0), 3: ("line", 2, 1),
    4: ("poly_line", 0, 1), 5: ("triangle", 3, 2), 6: ("triangle_strip", 0, 2), 7: ("polygon", 0, 2),
    8: ("pixel", 4, 2), 9: ("quad", 4, 2), 10: ("tetra", 4, 3), 11: ("voxel", 8, 3),
    12: ("hexahedron", 8, 3), 13: ("wedge", 6, 3), 14: ("pyramid", 5, 3),
    15: ("pentagonal_prism", 10, 3), 16: ("hexagonal_prism", 12, 3), 21: ("line3", 3, 1),
    22: ("triangle6", 6, 2), 23: ("quad8", 8, 2), 24: ("tetra10", 10, 3), 25: ("hexahedron20", 20, 3),
    26: ("wedge15", 15, 3), 27: ("pyramid13", 13, 3), 28: ("quad9", 9, 2), 29: ("hexahedron27", 27, 3),
    30: ("quad6", 6, 2), 31: ("wedge12", 12, 3), 32: ("wedge18", 18, 3), 33: ("hexahedron24", 24, 3),
    34: ("triangle7", 7, 2), 35: ("line4", 4, 1), 36: ("quadratic_polygon", 0, 2),
    37: ("pyramid19", 19, 3), 41: ("convex_point_set", 0, 3), 42: ("polyhedron", 0, 3),
    68: ("lagrange_curve", 0, 1), 69: ("lagrange_triangle", 0, 2), 70: ("lagrange_quadrilateral", 0, 2),
    71: ("lagrange_tetrahedron", 0, 3), 72: ("lagrange_hexahedron", 0, 3), 73: ("lagrange_wedge", 0, 3),
    74: ("lagrange_pyramid", 0, 3), 75: ("bezier_curve", 0, 1), 76: ("bezier_triangle", 0, 2),
    77: ("bezier_quadrilateral", 0, 2), 78: ("bezier_tetrahedron", 0, 3), 79: ("bezier_hexahedron", 0, 3),
    80: ("bezier_wedge", 0, 3), 81: ("bezier_pyramid", 0, 3),
}
#: VTK_VOXEL's vertex order (x fastest) -> VTK_HEXAHEDRON's (counter-clockwise faces).
VOXEL_TO_HEXAHEDRON = [0, 1, 3, 2, 4, 5, 7, 6]
#: VTK_WEDGE's vertex order -> the one :func:`..tetrahedralize.split_cells` takes (gmsh's prism,
#: also meshio's: the base triangle (0, 1, 2) wound the other way).
VTK_WEDGE_TO_SPLIT = [0, 2, 1, 3, 5, 4]


def read_unstructured(path, *, field=None, mask_nonfinite: bool = False, name: str | None = None,
                      file_format: str | None = None) -> TetVolume:
    """Read a ``.vtk`` (UNSTRUCTURED_GRID) or ``.vtu`` file into a :class:`TetVolume`.

    ``field``: point (or cell) data array name, or an index into the point arrays followed by
    the cell arrays, in file order. Default: the first one-component point array, else the
    first point array, else the first cell array.
    """
    path = Path(path)
    fmt = file_format or ("vtu" if path.suffix.lower() == ".vtu" else "vtk")
    if fmt == "vtu":
        from .vti import read_xml_unstructured

        parts = read_xml_unstructured(path)
    else:
        parts = _legacy_parts(path)
    return unstructured_volume(path, parts, field=field, mask_nonfinite=mask_nonfinite, name=name)


def _legacy_parts(path: Path) -> dict:
    from .structured import legacy_cell_arrays, parse_legacy

    lf = parse_legacy(path, read_bytes(path))
    if lf.kind != "UNSTRUCTURED_GRID":
        raise fail(path, f"dataset {lf.kind} is not an unstructured grid")
    if lf.points is None:
        raise fail(path, "no POINTS")
    if lf.cells is None:
        raise fail(path, "no CELLS")
    if lf.cell_types is None:
        raise fail(path, "no CELL_TYPES")
    conn, offsets = lf.cells
    types = lf.cell_types
    if len(offsets) == 2 and offsets[0] == -1:  # the old CELLS layout: counts inside
        ids, where = np.unique(types, return_inverse=True)
        nodes = np.array([VTK_CELLS.get(int(t), ("", 0, 0))[1] for t in ids], dtype=np.int64)[where]
        conn, offsets = legacy_cell_arrays(path, conn, int(offsets[1]), nodes)
    elif len(offsets) != len(types):
        raise fail(path, f"CELL_TYPES has {len(types):,} values, CELLS declares {len(offsets):,} cells")
    return {"points": lf.points, "connectivity": conn, "offsets": offsets, "types": types,
            "point_arrays": lf.point_arrays, "cell_arrays": lf.cell_arrays}


def unstructured_volume(path, parts: dict, *, field=None, mask_nonfinite: bool = False,
                        name: str | None = None) -> TetVolume:
    """A :class:`TetVolume` from the arrays of an unstructured grid (see :func:`read_unstructured`)."""
    path = Path(path)
    points = np.asarray(parts["points"])
    if points.ndim != 2 or points.shape[0] == 0:
        raise fail(path, "no points")
    n = len(points)
    check_coordinates(points, "point coordinates", str(path))
    conn, ends, types = parts["connectivity"], parts["offsets"], parts["types"]
    m = len(types)
    if len(ends) != m:
        raise fail(path, f"{len(ends):,} cell offsets for {m:,} cell types")
    if m and (ends[-1] > len(conn) or ends[0] < 0 or np.any(np.diff(ends) < 0)):
        raise fail(path, f"cell offsets must rise to at most the connectivity size {len(conn):,}")
    starts = np.concatenate([[0], ends[:-1]]).astype(np.int64) if m else np.zeros(0, np.int64)
    sizes = ends - starts

    volume_cells, skipped, reduced = [], {}, {}
    for t in np.unique(types).tolist():
        sel = np.flatnonzero(types == t)
        kind, nodes, dim = VTK_CELLS.get(int(t), (None, 0, 0))
        if kind is None:
            raise fail(path, f"unknown VTK cell type id {t} ({sel.size:,} cells)")
        if dim < 3:
            skipped[kind] = skipped.get(kind, 0) + sel.size
            continue
        base = LINEARISED.get(kind, "hexahedron" if kind == "voxel" else kind)
        if base not in CELL_SIZES or nodes == 0:
            raise fail(path, f"unsupported cell type {kind!r} (VTK type {t}, {sel.size:,} cells)")
        wrong = np.flatnonzero(sizes[sel] != nodes)
        if wrong.size:
            i = int(sel[wrong[0]])
            raise fail(path, f"cell {i} ({kind}) lists {int(sizes[i])} vertices, a {kind} has {nodes}")
        volume_cells.append((sel, kind, base, nodes))
    if skipped:
        warnings.warn(f"{path}: skipped non-volume cells: " + ", ".join(f"{v:,} {k}" for k, v in skipped.items()),
                      stacklevel=3)
    if not volume_cells:
        raise fail(path, "no volume cells (tetrahedra, hexahedra, wedges or pyramids)")
    n_tets = sum(sel.size * TETS_PER_CELL[base] for sel, _, base, _ in volume_cells)
    check_memory(path, n_tets * TET_BYTES, f"{sum(c[0].size for c in volume_cells):,} cells split into "
                                           f"{n_tets:,} tetrahedra")

    tets_parts, parent_parts, kept, high_nodes = [], [], [], []
    corner_blocks = []
    offset = 0
    for sel, kind, base, nodes in volume_cells:
        cells = conn[starts[sel][:, None] + np.arange(nodes)]
        k = CELL_SIZES[base]
        if kind == "voxel":
            cells = cells[:, VOXEL_TO_HEXAHEDRON]
        elif nodes > k:  # higher order: the corners come first in VTK's node order
            reduced[kind] = reduced.get(kind, 0) + sel.size
            high_nodes.append(cells[:, k:].ravel())
            cells = cells[:, :k]
        if base == "wedge":
            cells = cells[:, VTK_WEDGE_TO_SPLIT]
        if cells.size and (cells.min() < 0 or cells.max() >= n):
            raise fail(path, f"{kind} cell vertex index out of range: indices span [{int(cells.min())}, "
                             f"{int(cells.max())}] but there are {n:,} points")
        t, parent = split_cells(base, cells)
        corner_blocks.append(cells)
        tets_parts.append(t)
        parent_parts.append(parent + offset)
        kept.append(sel)
        offset += len(cells)
    tets = np.concatenate(tets_parts)
    parent = np.concatenate(parent_parts)
    kept = np.concatenate(kept)  # file index of each volume cell, in the order of the blocks

    # ---- choose the scalar field
    point_arrays = [(k, np.asarray(v)) for k, v in parts["point_arrays"] if _numeric(v)]
    cell_arrays = [(k, np.asarray(v)[kept]) for k, v in parts["cell_arrays"]
                   if _numeric(v) and len(v) == m]
    for k, v in parts["point_arrays"]:
        if len(v) != n:
            raise fail(path, f"point-data array {k!r} has {len(v):,} values for {n:,} points")
    for k, v in parts["cell_arrays"]:
        if len(v) != m:
            raise fail(path, f"cell-data array {k!r} has {len(v):,} values for {m:,} cells")
    kind, fname, values = choose_field(path, point_arrays, cell_arrays, field)
    if kind == "point":
        scalars, fname = to_scalar(path, fname, values, n)
    else:
        cell_values, fname = to_scalar(path, fname, values, offset)
        scalars = _cell_to_point(points.astype(np.float64), tets, parent, corner_blocks,
                                 np.asarray(cell_values, dtype=np.float64), n)
        warnings.warn(
            f"{path}: {fname!r} is cell data; converted to point data by volume-weighted averaging",
            stacklevel=3,
        )
        fname = f"{fname} (cell data)"

    # ---- drop unreferenced points (the higher-order cells' other nodes among them)
    used = np.zeros(n, dtype=bool)
    used[tets.reshape(-1)] = True
    dropped_nodes = 0
    if high_nodes:
        high = np.unique(np.concatenate(high_nodes))
        high = high[(high >= 0) & (high < n)]
        dropped_nodes = int(np.count_nonzero(~used[high]))
        warnings.warn(f"{path}: {reduction_note(reduced, dropped_nodes)}", stacklevel=3)
    if not used.all():
        remap = np.cumsum(used) - 1
        unused = int(n - used.sum()) - dropped_nodes
        if unused:
            warnings.warn(f"{path}: dropped {unused:,} points not used by any volume cell", stacklevel=3)
        tets = remap[tets]
        points = points[used]
        scalars = np.asarray(scalars)[used]
    tv = TetVolume.from_arrays(
        points, tets, scalars, name=name or path.stem, source=str(path), field_name=fname,
        mask_nonfinite=mask_nonfinite,
    )
    tv.reduced_cells, tv.dropped_nodes = reduced, dropped_nodes
    return tv


def _numeric(v) -> bool:
    v = np.asarray(v)
    return np.issubdtype(v.dtype, np.number) or v.dtype == bool


def _cell_to_point(points, tets, parent, cell_blocks, cell_values, n) -> np.ndarray:
    """Point values: the mean of the values of the cells around each point, weighted by the
    cells' volumes (sum of the volumes of their tetrahedra)."""
    p = points
    a, b, c, d = (p[tets[:, i]] for i in range(4))
    tet_vol = np.abs(np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a)) / 6.0
    cell_vol = np.bincount(parent, weights=tet_vol, minlength=len(cell_values))
    sw = np.zeros(n)
    swv = np.zeros(n)
    cnt = np.zeros(n)
    sv = np.zeros(n)
    offset = 0
    for data in cell_blocks:
        k, m = data.shape
        idx = np.asarray(data, dtype=np.int64).reshape(-1)
        w = np.repeat(cell_vol[offset:offset + k], m)
        v = np.repeat(cell_values[offset:offset + k], m)
        sw += np.bincount(idx, weights=w, minlength=n)
        swv += np.bincount(idx, weights=w * v, minlength=n)
        cnt += np.bincount(idx, minlength=n)
        sv += np.bincount(idx, weights=v, minlength=n)
        offset += k
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(sw > 0, swv / sw, np.where(cnt > 0, sv / np.maximum(cnt, 1), 0.0))
    return out


def write_unstructured(path, volume: TetVolume, *, binary: bool = True) -> None:
    """Write a TetVolume as ``.vtu`` (or legacy ``.vtk`` by extension) with one point array."""
    import meshio

    path = Path(path)
    mesh = meshio.Mesh(
        np.asarray(volume.positions, dtype=np.float64),
        [("tetra", np.asarray(volume.tets, dtype=np.int64))],
        point_data={(volume.field_name or "scalars"): np.asarray(volume.scalars, dtype=np.float64)},
    )
    fmt = "vtu" if path.suffix.lower() == ".vtu" else "vtk"
    try:
        meshio.write(str(path), mesh, file_format=fmt, binary=binary)
    except OSError as exc:
        raise fail(path, f"cannot write ({exc.strerror or exc})") from None
