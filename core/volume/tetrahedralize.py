"""Splitting grid and unstructured cells into conforming tetrahedra (thesis 3.2, appendix C).

The cell-projection renderers (PT, PTINT, HAPT; thesis 3.2-3.4) need tetrahedra. Two splits:

* :func:`grid_to_tets` -- structured grids (regular or curvilinear). Every hexahedral cell is split
  into **five** tetrahedra, the split of Shirley and Tuchman's original PT used by RPTINT (thesis
  3.2, "volunits"): one central tetrahedron on four mutually non-adjacent corners plus four corner
  tetrahedra. Cells alternate between the two mirror-image splits with the parity ``(i+j+k) % 2``
  so that the diagonals chosen on a shared quad face agree and the mesh is conforming.
* :func:`split_cells` -- unstructured hexahedra, wedges and pyramids (and linearised quadratic
  cells). A *global* rule splits every quadrilateral face by the diagonal through its smallest
  global vertex index; each cell is then coned from its smallest-index vertex ``v`` to the
  triangulated faces that do not contain ``v``. The faces that *do* contain ``v`` get diagonals
  through ``v`` -- exactly what the global rule picks, because ``v`` is the smallest index of the
  cell -- so two cells sharing a quad always split it the same way (conforming, no Steiner points).
  Hexahedron -> 6 tetrahedra, wedge -> 3, pyramid -> 2, whatever the vertex numbering.

Both produce positively oriented tetrahedra (``det[b-a, c-a, d-a] > 0``) for cells given in VTK's
vertex order with a right-handed embedding; ``TetVolume.from_arrays`` reorients the rest.
"""
from __future__ import annotations

import numpy as np

from .errors import VolumeError

# ---------------------------------------------------------------------------- structured grids
#: Corner ``c`` of a grid cell has offsets ``(c & 1, (c >> 1) & 1, (c >> 2) & 1)`` in (i, j, k).
_CORNERS = np.array([[c & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)], dtype=np.int64)


def _five_tet_templates() -> np.ndarray:
    """(2, 5, 4) local corner indices of the two 5-tetrahedron splits, positively oriented.

    Parity 0 uses the central tetrahedron on the even corners (coordinate sum even: 000, 110, 101,
    011) and one tetrahedron at each odd corner; parity 1 is the mirror image.
    """
    even = [c for c in range(8) if _CORNERS[c].sum() % 2 == 0]
    odd = [c for c in range(8) if _CORNERS[c].sum() % 2 == 1]
    out = []
    for centre, tips in ((even, odd), (odd, even)):
        tets = [list(centre)]
        for tip in tips:
            nbrs = [c for c in centre if np.abs(_CORNERS[c] - _CORNERS[tip]).sum() == 1]
            tets.append([tip] + nbrs)
        tets = np.array(tets, dtype=np.int64)
        p = _CORNERS[tets].astype(np.float64)
        det = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])
        neg = det < 0
        tets[neg, 2], tets[neg, 3] = tets[neg, 3], tets[neg, 2].copy()
        out.append(tets)
    return np.stack(out)


FIVE_TET_TEMPLATES = _five_tet_templates()


def grid_to_tets(dims, iblank=None) -> np.ndarray:
    """Five tetrahedra per hexahedral cell of a structured grid, alternating parity (thesis 3.2).

    ``dims = (nx, ny, nz)`` points; point ``(i, j, k)`` has index ``i + nx * (j + ny * k)``.
    Cell ``(i, j, k)`` uses the split of parity ``(i + j + k) % 2``; neighbouring cells have
    opposite parity, so each shared quad face is cut by the same diagonal from both sides.
    The output is cell-major: tetrahedra ``5c .. 5c+4`` belong to cell ``c`` (x fastest), the
    first of the five being the central tetrahedron.

    ``iblank`` (optional, one value per point, PLOT3D convention) drops every cell with a corner
    whose iblank is 0. Returns an ``(5 * cells, 4)`` int32 array.
    """
    try:
        nx, ny, nz = (int(d) for d in dims)
    except (TypeError, ValueError) as exc:
        raise VolumeError(f"grid dimensions must be three integers, got {dims!r}") from exc
    if min(nx, ny, nz) < 2:
        raise VolumeError(
            f"a grid of {nx}x{ny}x{nz} points has no hexahedral cells (every dimension needs >= 2)"
        )
    if nx * ny * nz >= 2**31:
        raise VolumeError(f"grid {nx}x{ny}x{nz} has too many points for int32 indices")
    ci, cj, ck = np.arange(nx - 1), np.arange(ny - 1), np.arange(nz - 1)
    k3, j3, i3 = np.meshgrid(ck, cj, ci, indexing="ij")  # x fastest when raveled
    base = (i3 + nx * (j3 + ny * k3)).ravel()
    parity = ((i3 + j3 + k3) % 2).ravel().astype(bool)
    offsets = _CORNERS[:, 0] + nx * (_CORNERS[:, 1] + ny * _CORNERS[:, 2])  # (8,)
    local = offsets[FIVE_TET_TEMPLATES]  # (2, 5, 4) index offsets
    tets = base[:, None, None] + local[0][None]
    tets[parity] = base[parity, None, None] + local[1][None]
    if iblank is not None:
        ib = np.asarray(iblank).reshape(-1)
        if ib.size != nx * ny * nz:
            raise VolumeError(f"iblank has {ib.size} values, the grid has {nx * ny * nz} points")
        blanked = ib == 0
        cell_blanked = np.zeros(base.shape, dtype=bool)
        for off in offsets:
            cell_blanked |= blanked[base + off]
        tets = tets[~cell_blanked]
    return tets.reshape(-1, 4).astype(np.int32)


# ---------------------------------------------------------------------------- unstructured cells
#: Outward faces (VTK vertex order) of the linear 3-D cells, as local vertex indices.
CELL_FACES = {
    "hexahedron": [(0, 4, 7, 3), (1, 2, 6, 5), (0, 1, 5, 4), (3, 7, 6, 2), (0, 3, 2, 1), (4, 5, 6, 7)],
    "wedge": [(0, 1, 2), (3, 5, 4), (0, 3, 4, 1), (1, 4, 5, 2), (2, 5, 3, 0)],
    "pyramid": [(0, 3, 2, 1), (0, 1, 4), (1, 2, 4), (2, 3, 4), (3, 0, 4)],
}
CELL_SIZES = {"tetra": 4, "hexahedron": 8, "wedge": 6, "pyramid": 5}
#: Tetrahedra per cell produced by :func:`split_cells`.
TETS_PER_CELL = {"tetra": 1, "hexahedron": 6, "wedge": 3, "pyramid": 2}


def split_quads(quads: np.ndarray) -> np.ndarray:
    """Split quads ``(K, 4)`` (cyclic order) by the diagonal through their smallest vertex index.

    Returns ``(2K, 3)`` triangles keeping the quads' orientation: quad ``q`` rotated to start at
    its minimum gives ``(q0, q1, q2)`` and ``(q0, q2, q3)`` (rows ``2k`` and ``2k + 1``).
    """
    q = np.asarray(quads, dtype=np.int64)
    p = np.argmin(q, axis=1)
    r = q[np.arange(len(q))[:, None], (p[:, None] + np.arange(4)[None, :]) % 4]
    tris = np.stack([r[:, [0, 1, 2]], r[:, [0, 2, 3]]], axis=1)
    return tris.reshape(-1, 3)


def split_cells(cell_type: str, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split linear cells of one type into conforming tetrahedra (global min-vertex diagonal rule).

    Returns ``(tets, parent)``: ``tets`` ``(T, 4)`` int64 and ``parent`` ``(T,)`` the index of the
    source cell of each tetrahedron (for carrying cell data).
    """
    c = np.asarray(cells, dtype=np.int64)
    if cell_type not in CELL_SIZES:
        raise VolumeError(f"cannot split cell type {cell_type!r} into tetrahedra")
    n = CELL_SIZES[cell_type]
    if c.ndim != 2 or c.shape[1] != n:
        raise VolumeError(f"{cell_type} cells need {n} vertices each, got shape {c.shape}")
    if cell_type == "tetra":
        return c.copy(), np.arange(len(c))
    faces = CELL_FACES[cell_type]
    apex_local = np.argmin(c, axis=1)
    out_tets, out_parent = [], []
    for m in range(n):
        sel = np.flatnonzero(apex_local == m)
        if sel.size == 0:
            continue
        g = c[sel]
        apex = g[:, m]
        tets_m = []
        for f in faces:
            if m in f:
                continue
            fv = g[:, list(f)]
            if len(f) == 3:
                tris = fv[:, None, :]
            else:
                tris = split_quads(fv).reshape(len(g), 2, 3)
            tets_m.append(np.concatenate([np.broadcast_to(apex[:, None, None], tris.shape[:2] + (1,)), tris], axis=2))
        t = np.concatenate(tets_m, axis=1)  # (len(g), per_cell, 4)
        out_tets.append(t.reshape(-1, 4))
        out_parent.append(np.repeat(sel, t.shape[1]))
    if not out_tets:
        return np.zeros((0, 4), np.int64), np.zeros(0, np.int64)
    tets = np.concatenate(out_tets)
    parent = np.concatenate(out_parent)
    order = np.argsort(parent, kind="stable")
    return tets[order], parent[order]


#: Quadratic / higher-order meshio cell types linearised to their corner vertices.
LINEARISED = {
    "tetra10": "tetra",
    "hexahedron20": "hexahedron",
    "hexahedron24": "hexahedron",
    "hexahedron27": "hexahedron",
    "wedge12": "wedge",
    "wedge15": "wedge",
    "wedge18": "wedge",
    "pyramid13": "pyramid",
    "pyramid14": "pyramid",
}
