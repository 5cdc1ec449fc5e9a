"""Unstructured grids in legacy VTK ``.vtk`` and XML ``.vtu`` files, through meshio (thesis 3.4, 5).

Cells: tetrahedra as they are; hexahedra, wedges and pyramids split into conforming tetrahedra
(:func:`..tetrahedralize.split_cells`, global smallest-vertex diagonal rule); quadratic cells
(tetra10, hexahedron20/27, wedge15/18, pyramid13/14) linearised to their corner vertices.
Vertices, lines and surface cells (boundary markers) are skipped with a warning; any other 3-D
cell type (polyhedron, Lagrange/Bezier cells, ...) is an error.

Scalars: a point-data array chosen by name or index (default: the first one-component point
array). Cell data is turned into point data by averaging the cells around each vertex weighted
by their volume (with a warning). Multi-component arrays give their magnitude (with a warning).
Unreferenced points are dropped (counted in the warning).
"""
from __future__ import annotations

import io
import logging
import warnings
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np

from ..model import TetVolume, VolumeError
from ..tetrahedralize import CELL_SIZES, LINEARISED, split_cells
from ._common import choose_field, fail, to_scalar

#: meshio cell types that are not volume cells and are skipped.
SKIPPED_TYPES = {
    "empty", "vertex", "line", "line3", "line4", "triangle", "triangle6", "triangle7", "quad",
    "quad8", "quad9", "quad6", "polygon", "pixel",
}


def _meshio_read(path: Path, file_format: str | None = None):
    import meshio

    if not path.exists():
        raise fail(path, "no such file")
    if path.is_dir():
        raise fail(path, "is a directory, not a volume file")
    fmt = file_format or ("vtu" if path.suffix.lower() == ".vtu" else "vtk")
    logger = logging.getLogger("meshio")
    old_level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings(), redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):
            warnings.simplefilter("ignore")
            return meshio.read(str(path), file_format=fmt)
    except VolumeError:
        raise
    except SystemExit:  # meshio's read() calls sys.exit(1) when its reader fails
        raise fail(path, f"cannot read as {fmt.upper()} unstructured grid (meshio could not parse it)") from None
    except MemoryError:
        raise fail(path, "corrupt counts: the file asks for more memory than available") from None
    except KeyError as exc:  # meshio looks cell types up in its tables
        key = exc.args[0] if exc.args else None
        if isinstance(key, (str, int)) and _is_cell_type(key):
            raise fail(path, f"unsupported cell type {key!r}") from None
        raise fail(path, f"cannot read as {fmt.upper()} unstructured grid (missing {key!r})") from None
    except Exception as exc:  # meshio raises ReadError, ValueError, IndexError, ...
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise fail(path, f"cannot read as {fmt.upper()} unstructured grid ({type(exc).__name__}: {msg[:200]})") from None
    finally:
        logger.setLevel(old_level)


def _is_cell_type(key) -> bool:
    from meshio._vtk_common import vtk_to_meshio_type

    return key in vtk_to_meshio_type or key in vtk_to_meshio_type.values()


def read_unstructured(path, *, field=None, mask_nonfinite: bool = False, name: str | None = None,
                      file_format: str | None = None) -> TetVolume:
    """Read a ``.vtk`` (UNSTRUCTURED_GRID) or ``.vtu`` file into a :class:`TetVolume`.

    ``field``: point (or cell) data array name, or an index into the point arrays followed by
    the cell arrays, in file order. Default: the first one-component point array, else the
    first point array, else the first cell array.
    """
    path = Path(path)
    mesh = _meshio_read(path, file_format)
    points = np.asarray(mesh.points, dtype=np.float64)
    if points.ndim != 2 or points.shape[0] == 0:
        raise fail(path, "no points")
    if points.shape[1] == 2:
        raise fail(path, "2-D points: a volume needs x, y, z")
    points = points[:, :3]
    n = len(points)
    if not np.all(np.isfinite(points)):
        raise fail(path, "point coordinates contain NaN or infinite values")

    tets_parts, parent_parts, block_of = [], [], []  # block_of: None for skipped blocks
    skipped: dict[str, int] = {}
    cell_blocks: list[np.ndarray] = []
    offset = 0
    for b, block in enumerate(mesh.cells):
        ctype, data = block.type, np.asarray(block.data)
        if ctype in SKIPPED_TYPES:
            skipped[ctype] = skipped.get(ctype, 0) + len(data)
            block_of.append(None)
            continue
        if ctype in LINEARISED:
            base = LINEARISED[ctype]
            data = data[:, : CELL_SIZES[base]]
            ctype = base
        if ctype not in CELL_SIZES:
            raise fail(path, f"unsupported cell type {block.type!r} ({len(data)} cells)")
        if data.size and (data.min() < 0 or data.max() >= n):
            raise fail(
                path,
                f"{ctype} cell vertex index out of range: indices span [{int(data.min())}, "
                f"{int(data.max())}] but there are {n} points",
            )
        t, parent = split_cells(ctype, data)
        cell_blocks.append(data)
        tets_parts.append(t)
        parent_parts.append(parent + offset)
        block_of.append((offset, len(data)))
        offset += len(data)
    if skipped:
        warnings.warn(
            f"{path}: skipped non-volume cells: " + ", ".join(f"{v} {k}" for k, v in skipped.items()),
            stacklevel=2,
        )
    if not tets_parts:
        raise fail(path, "no volume cells (tetrahedra, hexahedra, wedges or pyramids)")
    tets = np.concatenate(tets_parts)
    parent = np.concatenate(parent_parts)

    # ---- choose the scalar field
    point_arrays = [(k, np.asarray(v)) for k, v in mesh.point_data.items()]
    cell_arrays = []
    for k, blocks in mesh.cell_data.items():
        per_cell = []
        for bi, block in enumerate(mesh.cells):
            if block_of[bi] is None:
                continue
            if bi >= len(blocks):
                raise fail(path, f"cell-data array {k!r} is missing for cell block {bi}")
            arr = np.asarray(blocks[bi])
            if arr.shape[0] != len(block.data):
                raise fail(path, f"cell-data array {k!r} has {arr.shape[0]} values for {len(block.data)} cells")
            per_cell.append(arr.reshape(len(arr), -1))
        if per_cell and len({a.shape[1] for a in per_cell}) == 1:
            cell_arrays.append((k, np.concatenate(per_cell)))
    numeric = lambda v: np.issubdtype(v.dtype, np.number) or v.dtype == bool  # noqa: E731
    point_arrays = [(k, v) for k, v in point_arrays if numeric(v)]
    cell_arrays = [(k, v) for k, v in cell_arrays if numeric(v)]
    kind, fname, values = choose_field(path, point_arrays, cell_arrays, field)
    if kind == "point":
        scalars, fname = to_scalar(path, fname, values, n)
    else:
        cell_values, fname = to_scalar(path, fname, values, offset)
        scalars = _cell_to_point(points, tets, parent, cell_blocks, cell_values, n)
        warnings.warn(
            f"{path}: {fname!r} is cell data; converted to point data by volume-weighted averaging",
            stacklevel=2,
        )
        fname = f"{fname} (cell data)"

    # ---- drop unreferenced points
    used = np.zeros(n, dtype=bool)
    used[tets.reshape(-1)] = True
    if not used.all():
        remap = np.cumsum(used) - 1
        unused = int(n - used.sum())
        warnings.warn(f"{path}: dropped {unused} points not used by any volume cell", stacklevel=2)
        tets = remap[tets]
        points = points[used]
        scalars = scalars[used]
    return TetVolume.from_arrays(
        points, tets, scalars, name=name or path.stem, source=str(path), field_name=fname,
        mask_nonfinite=mask_nonfinite,
    )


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
