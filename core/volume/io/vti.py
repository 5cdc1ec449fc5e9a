"""VTK XML grids: ``.vti`` ImageData, ``.vts`` StructuredGrid, ``.vtr`` RectilinearGrid, and the
arrays of ``.vtu`` UnstructuredGrid pieces (:func:`read_xml_unstructured`, assembled by
:mod:`.vtk`). The DataArrays are decoded by :class:`.vtk_xml.XMLReader` (every encoding and
compression VTK writes); this module reads the extents, origin, spacing, direction, points and
coordinates, and assembles multi-piece files into the whole extent. A non-identity ``Direction``
turns an image into a :class:`CurvilinearVolume` (explicit positions).

Sizes are checked before anything is allocated (issue 17): the values every piece's extent (or
NumberOfPoints / NumberOfCells) declares must fit in the bytes of the file (at least 2 bytes per
ascii value, 4/3 bytes per base64 byte, 1/1032 byte per zlib-compressed byte), a compressed block
never inflates past its declared size, and the arrays must fit in memory.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..memory import check_memory
from ..model import CurvilinearVolume, RegularVolume
from ._common import fail, grid_scalars, index_values, read_bytes
from .vtk_xml import XMLReader


def _extent(path, text, what) -> tuple[int, int, int, int, int, int]:
    try:
        e = tuple(int(x) for x in (text or "").split())
    except ValueError:
        raise fail(path, f"{what} must be six integers, got {text!r}") from None
    if len(e) != 6 or e[1] < e[0] or e[3] < e[2] or e[5] < e[4]:
        raise fail(path, f"{what} must be six integers x0 x1 y0 y1 z0 z1, got {text!r}")
    n = (e[1] - e[0] + 1) * (e[3] - e[2] + 1) * (e[5] - e[4] + 1)
    if n > 2**31 - 1:
        raise fail(path, f"{what} {text!r} declares {n:.3g} points, more than 32-bit indices address (2.1e9)")
    return e  # type: ignore[return-value]


def _floats(path, text, n, what, default):
    if text is None:
        return default
    try:
        v = tuple(float(x) for x in text.split())
    except ValueError:
        raise fail(path, f"{what} must be numbers, got {text!r}") from None
    if len(v) != n or not all(np.isfinite(v)):
        raise fail(path, f"{what} must be {n} finite numbers, got {text!r}")
    return v


def read_xml_structured(path, *, field=None, mask_nonfinite: bool = False, name: str | None = None):
    """Read a ``.vti`` (RegularVolume), ``.vts`` or ``.vtr`` (CurvilinearVolume / RegularVolume)."""
    path = Path(path)
    rd = XMLReader(path, read_bytes(path))
    kind = rd.root.get("type")
    if kind not in ("ImageData", "StructuredGrid", "RectilinearGrid"):
        raise fail(path, f"VTK XML type {kind!r} is not a structured grid (ImageData, StructuredGrid, RectilinearGrid)")
    ds = rd.root.find(kind)
    if ds is None:
        raise fail(path, f"no <{kind}> element")
    whole = _extent(path, ds.get("WholeExtent"), "WholeExtent")
    dims = (whole[1] - whole[0] + 1, whole[3] - whole[2] + 1, whole[5] - whole[4] + 1)
    nx, ny, nz = dims
    npts = nx * ny * nz
    cdims = (max(nx - 1, 1), max(ny - 1, 1), max(nz - 1, 1))
    ncells = cdims[0] * cdims[1] * cdims[2]
    pieces = ds.findall("Piece")
    if not pieces:
        raise fail(path, "no <Piece> element")

    # first pass: the extents and the arrays each piece declares, nothing decoded yet
    plan, declared, data_arrays = [], [], 0
    for pi, piece in enumerate(pieces):
        ext = _extent(path, piece.get("Extent", ds.get("WholeExtent")), f"Piece {pi} Extent")
        if ext[0] < whole[0] or ext[1] > whole[1] or ext[2] < whole[2] or ext[3] > whole[3] or ext[4] < whole[4] or ext[5] > whole[5]:
            raise fail(path, f"Piece {pi} extent {ext} outside WholeExtent {whole}")
        pd = (ext[1] - ext[0] + 1, ext[3] - ext[2] + 1, ext[5] - ext[4] + 1)
        pnp = pd[0] * pd[1] * pd[2]
        pnc = max(pd[0] - 1, 1) * max(pd[1] - 1, 1) * max(pd[2] - 1, 1)
        for sec, count in (("PointData", pnp), ("CellData", pnc)):
            el = piece.find(sec)
            arrays = el.findall("DataArray") if el is not None else []
            declared += [(arr_el, count) for arr_el in arrays]
            data_arrays += len(arrays)
        if kind == "StructuredGrid":
            pts = piece.find("Points/DataArray")
            if pts is None:
                raise fail(path, f"Piece {pi}: StructuredGrid without <Points>")
            declared.append((pts, pnp))
        elif kind == "RectilinearGrid":
            co = piece.find("Coordinates")
            arrs = co.findall("DataArray") if co is not None else []
            if len(arrs) != 3:
                raise fail(path, f"Piece {pi}: RectilinearGrid needs 3 coordinate arrays")
            declared += [(arrs[a], pd[a]) for a in range(3)]
        plan.append((pi, piece, ext, pd, pnp, pnc))
    if not data_arrays:
        raise fail(path, "no point or cell data: nothing to use as the scalar field")
    rd.check_fits(declared, f"WholeExtent \"{ds.get('WholeExtent')}\" ({nx}x{ny}x{nz} = {npts:,} points)")
    single = len(plan) == 1 and plan[0][2] == whole  # the common case: used as decoded, no copy
    if not single:
        comps = sum(max(int(el.get("NumberOfComponents", "1") or 1), 1) for el, _ in declared
                    if el.get("NumberOfComponents", "1").isdigit())
        check_memory(path, npts * (1 + 8 * comps), f"assembling {len(plan)} pieces into {nx}x{ny}x{nz} points")

    point_full: dict[str, np.ndarray] = {}
    cell_full: dict[str, np.ndarray] = {}
    order_p: list[str] = []
    order_c: list[str] = []
    points_full = None if single or kind != "StructuredGrid" else np.full((nz, ny, nx, 3), np.nan)
    coords_full = [np.full(n, np.nan) for n in dims] if kind == "RectilinearGrid" else None
    covered = None if single else np.zeros((nz, ny, nx), dtype=bool)
    for pi, piece, ext, pd, pnp, pnc in plan:
        sl = (slice(ext[4] - whole[4], ext[5] - whole[4] + 1), slice(ext[2] - whole[2], ext[3] - whole[2] + 1),
              slice(ext[0] - whole[0], ext[1] - whole[0] + 1))
        csl = tuple(slice(s.start, s.start + max(n - 1, 1)) for s, n in zip(sl, pd[::-1]))
        if covered is not None:
            covered[sl] = True
        for sec, count, full, order, shape, slc in (
            ("PointData", pnp, point_full, order_p, (nz, ny, nx), sl),
            ("CellData", pnc, cell_full, order_c, cdims[::-1], csl),
        ):
            el = piece.find(sec)
            if el is None:
                continue
            for i, arr_el in enumerate(el.findall("DataArray")):
                nm, vals = rd.array(arr_el, count, f"Piece {pi} {sec} array {i}")
                nm = nm or f"{sec}{i}"
                if single:
                    if nm not in full:
                        full[nm] = vals.reshape(shape + (vals.shape[1],))
                        order.append(nm)
                    continue
                if nm not in full:
                    full[nm] = np.full(shape + (vals.shape[1],), np.nan)
                    order.append(nm)
                if full[nm].shape[-1] != vals.shape[1]:
                    raise fail(path, f"array {nm!r} changes its number of components between pieces")
                sub_shape = tuple(s.stop - s.start for s in slc)
                full[nm][slc] = vals.reshape(sub_shape + (vals.shape[1],))
        if kind == "StructuredGrid":
            _, pv = rd.array(piece.find("Points/DataArray"), pnp, f"Piece {pi} Points")
            if pv.shape[1] != 3:
                raise fail(path, f"Piece {pi}: Points need 3 components, got {pv.shape[1]}")
            if single:
                points_full = pv.reshape(nz, ny, nx, 3)
            else:
                points_full[sl] = pv.reshape(pd[2], pd[1], pd[0], 3)
        elif kind == "RectilinearGrid":
            arrs = piece.find("Coordinates").findall("DataArray")
            for a in range(3):
                _, cv = rd.array(arrs[a], pd[a], f"Piece {pi} {'XYZ'[a]} coordinates")
                coords_full[a][ext[2 * a] - whole[2 * a]: ext[2 * a + 1] - whole[2 * a] + 1] = cv[:, 0]
    if covered is not None and not covered.all():
        raise fail(path, "the pieces do not cover the WholeExtent")

    pa = [(k, point_full[k].reshape(npts, -1)) for k in order_p]
    ca = [(k, cell_full[k].reshape(ncells, -1)) for k in order_c]
    # a default "Scalars" attribute names the active array
    if field is None:
        pd_el = pieces[0].find("PointData")
        active = pd_el.get("Scalars") if pd_el is not None else None
        if active and active in point_full:
            field = active
    scalars, fname = grid_scalars(path, dims, pa, ca, field, mask_nonfinite)
    nm = name or path.stem

    if kind == "ImageData":
        origin = _floats(path, ds.get("Origin"), 3, "Origin", (0.0, 0.0, 0.0))
        spacing = _floats(path, ds.get("Spacing"), 3, "Spacing", (1.0, 1.0, 1.0))
        direction = np.array(_floats(path, ds.get("Direction"), 9, "Direction", tuple(np.eye(3).ravel()))).reshape(3, 3)
        o = np.array(origin) + direction @ (np.array(spacing) * np.array(whole[0::2]))
        if np.allclose(direction, np.eye(3)) and min(spacing) > 0:
            return RegularVolume(dims, tuple(spacing), tuple(float(x) for x in o), scalars, name=nm,
                                 source=str(path), field_name=fname)
        if np.any(np.array(spacing) == 0) or abs(np.linalg.det(direction)) < 1e-12:
            raise fail(path, f"degenerate image axes: Spacing {spacing}, Direction {direction.ravel().tolist()}")
        k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
        ijk = np.stack([i.ravel(), j.ravel(), k.ravel()], axis=1) * np.array(spacing)
        pts = o + ijk @ direction.T
        return CurvilinearVolume(dims, pts, scalars, name=nm, source=str(path), field_name=fname)
    if kind == "StructuredGrid":
        pts = points_full.reshape(npts, 3)
        if not np.all(np.isfinite(pts)):
            raise fail(path, "Points contain NaN or infinite values")
        return CurvilinearVolume(dims, pts, scalars, name=nm, source=str(path), field_name=fname)
    for a, c in enumerate(coords_full):
        if not np.all(np.isfinite(c)):
            raise fail(path, f"{'XYZ'[a]} coordinates contain NaN or infinite values")
    z, y, x = np.meshgrid(coords_full[2], coords_full[1], coords_full[0], indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    return CurvilinearVolume(dims, pts, scalars, name=nm, source=str(path), field_name=fname)


def read_xml_unstructured(path) -> dict:
    """The arrays of a ``.vtu`` file (every piece, points concatenated): ``points`` (n, 3),
    ``connectivity``, ``offsets`` (end of each cell), ``types`` (VTK cell type ids), and
    ``point_arrays`` / ``cell_arrays`` as ``[(name, (count, components))]``. Counts are checked
    against the file's bytes before anything is decoded; :mod:`.vtk` makes the volume."""
    path = Path(path)
    rd = XMLReader(path, read_bytes(path))
    if rd.root.get("type") != "UnstructuredGrid":
        raise fail(path, f"VTK XML type {rd.root.get('type')!r} is not an UnstructuredGrid")
    ds = rd.root.find("UnstructuredGrid")
    if ds is None:
        raise fail(path, "no <UnstructuredGrid> element")
    pieces = ds.findall("Piece")
    if not pieces:
        raise fail(path, "no <Piece> element")
    plan, declared = [], []
    for pi, piece in enumerate(pieces):
        counts = []
        for attr in ("NumberOfPoints", "NumberOfCells"):
            try:
                v = int(piece.get(attr, ""))
            except ValueError:
                raise fail(path, f"Piece {pi}: {attr} must be an integer, got {piece.get(attr)!r}") from None
            if v < 0:
                raise fail(path, f"Piece {pi}: {attr} is negative ({v})")
            counts.append(v)
        npts, ncells = counts
        pts = piece.find("Points/DataArray")
        if pts is None:
            raise fail(path, f"Piece {pi}: no <Points> DataArray")
        cells = {el.get("Name"): el for el in piece.findall("Cells/DataArray")}
        missing = [k for k in ("connectivity", "offsets", "types") if k not in cells]
        if missing:
            raise fail(path, f"Piece {pi}: <Cells> without the {', '.join(missing)} DataArray")
        if "faces" in cells or "faceoffsets" in cells:
            raise fail(path, f"Piece {pi}: polyhedron cells (faces / faceoffsets) are not supported")
        declared += [(pts, npts), (cells["offsets"], ncells), (cells["types"], ncells)]
        declared += [(el, npts) for el in piece.findall("PointData/DataArray")]
        declared += [(el, ncells) for el in piece.findall("CellData/DataArray")]
        plan.append((pi, piece, npts, ncells, pts, cells))
    total_p = sum(p[2] for p in plan)
    total_c = sum(p[3] for p in plan)
    rd.check_fits(declared, f"the pieces declare {total_p:,} points and {total_c:,} cells")
    points, conns, offsets, types = [], [], [], []
    point_arrays: dict[str, list] = {}
    cell_arrays: dict[str, list] = {}
    base_point, base_conn = 0, 0
    for pi, piece, npts, ncells, pts, cells in plan:
        _, p = rd.array(pts, npts, f"Piece {pi} Points")
        if p.shape[1] != 3:
            raise fail(path, f"Piece {pi}: Points need 3 components, got {p.shape[1]}")
        _, off = rd.array(cells["offsets"], ncells, f"Piece {pi} cell offsets")
        off = index_values(path, off[:, 0], f"Piece {pi} cell offsets")
        if ncells and (off[0] < 0 or np.any(np.diff(off) < 0)):
            raise fail(path, f"Piece {pi}: cell offsets must not decrease")
        nconn = int(off[-1]) if ncells else 0
        _, conn = rd.array(cells["connectivity"], nconn, f"Piece {pi} connectivity")
        conn = index_values(path, conn[:, 0], f"Piece {pi} connectivity")
        if conn.size and (conn.min() < 0 or conn.max() >= npts):
            raise fail(path, f"Piece {pi}: cell vertex index out of range: indices span [{int(conn.min())}, "
                             f"{int(conn.max())}] but the piece has {npts:,} points")
        _, ty = rd.array(cells["types"], ncells, f"Piece {pi} cell types")
        points.append(p)
        conns.append(conn + base_point)
        offsets.append(off + base_conn)
        types.append(index_values(path, ty[:, 0], f"Piece {pi} cell types"))
        for sec, count, store in (("PointData", npts, point_arrays), ("CellData", ncells, cell_arrays)):
            for i, el in enumerate(piece.findall(f"{sec}/DataArray")):
                nm, vals = rd.array(el, count, f"Piece {pi} {sec} array {i}")
                store.setdefault(nm or f"{sec}{i}", []).append(vals)
        base_point += npts
        base_conn += nconn

    def joined(store, n_pieces):
        out = []
        for k, parts in store.items():
            if len(parts) != n_pieces or len({a.shape[1] for a in parts}) != 1:
                raise fail(path, f"data array {k!r} is not in every piece with the same components")
            out.append((k, parts[0] if n_pieces == 1 else np.concatenate(parts)))
        return out

    return {"points": points[0] if len(points) == 1 else np.concatenate(points),
            "connectivity": np.concatenate(conns), "offsets": np.concatenate(offsets),
            "types": np.concatenate(types), "point_arrays": joined(point_arrays, len(plan)),
            "cell_arrays": joined(cell_arrays, len(plan))}

