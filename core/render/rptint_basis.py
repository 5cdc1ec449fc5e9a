"""RPTINT's basis hexahedron (thesis 3.2 "Basis Hexahedron Projection", Fig. 3.6, 3.8).

In orthographic projection every cell of a regular grid projects like the basis hexahedron
(the cell at index (0, 0, 0)) moved by a translation, so the projection of its five tetrahedra
is computed once per frame, on the CPU, for the two parities of the alternating split
(``core.volume.tetrahedralize.FIVE_TET_TEMPLATES``, the split of ``RegularVolume.to_tets()``).
For each basis tetrahedron :func:`basis_projection` stores what the thesis lists:

* the projection class and the fan (appendix D's cross-product tests and the Ternary Truth Table,
  :func:`core.render.classification.classify`; triangles of :func:`fan_triangles`);
* the thick vertex (the Radon point of the projected corners) as weights of the tetrahedron's
  corners at its front and back points, the front point's offset in the cell and the thickness
  (constant for all cells in orthographic projection);
* the basis rendering order (:mod:`.rptint_order`: corner tetrahedra behind the central one
  first).

:func:`ortho_pattern` turns the fans into the index pattern of ``K`` cells of alternating
parity (13 vertices per cell: corners 0-7, thick vertices 8-12), drawn instanced;
:func:`perspective_pattern` is the view-independent pattern of the perspective path (25 vertices
per cell, 4 triangles per tetrahedron whose fan vertices the vertex stage picks).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..volume.tetrahedralize import _CORNERS, FIVE_TET_TEMPLATES
from .classification import affine_weights, classify, fan_triangles
from .rptint_order import Observer, behind_central, within_cell_order

#: Vertices per cell of the orthographic pattern: 8 corners, then 5 thick vertices.
ORTHO_VERTS = 13
#: Vertices per cell of the perspective pattern: 5 tetrahedra x (4 corners + thick vertex).
PERSPECTIVE_VERTS = 25
#: Indices per cell of the perspective pattern: 5 fans of 4 triangles.
PERSPECTIVE_INDICES = 60


@dataclass
class BasisProjection:
    """Per parity (2) and tetrahedron in drawing order (5): corners (0-7), thick-vertex weights
    of the corners at the front and back points, front-point offset in the cell (index space),
    thickness; and per parity the fan triangles as cell vertex roles (0-7 corners, 8 + t the
    thick vertex of the t-th tetrahedron drawn)."""

    tet_corners: np.ndarray   # (2, 5, 4) int
    weight_front: np.ndarray  # (2, 5, 4)
    weight_back: np.ndarray   # (2, 5, 4)
    offset: np.ndarray        # (2, 5, 3)
    thickness: np.ndarray     # (2, 5)
    classes: np.ndarray       # (2, 5)
    triangles: list           # 2 x (T_p, 3) int

    @property
    def n_triangles(self) -> tuple:
        return tuple(len(t) for t in self.triangles)


def basis_projection(grid_to_view: np.ndarray, projection: np.ndarray, observer: Observer,
                     rel_eps: float = 1e-9) -> BasisProjection:
    """Project the two basis hexahedra (orthographic ``projection``; ``grid_to_view`` maps index
    space to view space). Cross products within ``rel_eps`` of the largest one count as zero, so
    a view along an axis or a diagonal gets classes 3 and 4 (vertices projecting onto edges or
    each other) instead of slivers."""
    corners = np.concatenate([_CORNERS.astype(np.float64), np.ones((8, 1))], axis=1)
    view = (corners @ np.asarray(grid_to_view, dtype=np.float64).T)[:, :3]
    clip = np.concatenate([view, np.ones((8, 1))], axis=1) @ np.asarray(projection, dtype=np.float64).T
    xy = clip[:, :2] / clip[:, 3:4]
    order = within_cell_order(behind_central(observer))  # (2, 5)
    tets = np.take_along_axis(FIVE_TET_TEMPLATES, order[:, :, None], axis=1)  # (2, 5, 4)
    pxy = xy[tets]  # (2, 5, 4, 2)
    scale = float(np.abs(xy - xy.mean(axis=0)).max()) or 1.0
    _, cls, perm = classify(pxy.reshape(10, 4, 2), eps=rel_eps * scale * scale)
    wp, wn = affine_weights(pxy.reshape(10, 4, 2))
    pv = view[tets].reshape(10, 4, 3)
    pa = np.einsum("ti,tij->tj", wp, pv)
    pb = np.einsum("ti,tij->tj", wn, pv)
    a_front = pa[:, 2] >= pb[:, 2]
    wf = np.where(a_front[:, None], wp, wn)
    wb = np.where(a_front[:, None], wn, wp)
    offset = np.einsum("ti,tij->tj", wf, _CORNERS[tets].reshape(10, 4, 3).astype(np.float64))
    thickness = np.linalg.norm(pa - pb, axis=1)
    triangles = []
    for p in range(2):
        tris = []
        for t in range(5):
            k = 5 * p + t
            for tri in fan_triangles(int(cls[k]), tuple(int(x) for x in perm[k])):
                tris.append([8 + t if v == 4 else int(tets[p, t, v]) for v in tri])
        triangles.append(np.asarray(tris, dtype=np.int64).reshape(-1, 3))
    return BasisProjection(tets, wf.reshape(2, 5, 4), wb.reshape(2, 5, 4), offset.reshape(2, 5, 3),
                           thickness.reshape(2, 5), cls.reshape(2, 5), triangles)


def ortho_pattern(basis: BasisProjection, cells: int, start_parity: int) -> np.ndarray:
    """uint32 indices of ``cells`` (even) consecutive cells of alternating parity, the first of
    ``start_parity``: cell ``n`` uses vertices ``13 n .. 13 n + 12`` and its parity's fans."""
    if cells % 2:
        raise ValueError(f"the orthographic pattern needs an even number of cells, got {cells}")
    pair = np.concatenate([basis.triangles[start_parity].reshape(-1),
                           basis.triangles[1 - start_parity].reshape(-1) + ORTHO_VERTS])
    base = (2 * ORTHO_VERTS) * np.arange(cells // 2, dtype=np.int64)
    return (base[:, None] + pair[None, :]).reshape(-1).astype(np.uint32)


def perspective_pattern(cells: int) -> np.ndarray:
    """uint32 indices of ``cells`` cells for the perspective path: per tetrahedron slot ``t`` of a
    cell, the fan (X, F_i, F_i+1), i = 0..3, with vertex ``25 n + 5 t + i`` = F_i and ``25 n + 5 t
    + 4`` = X (which corner each F_i is, the vertex stage decides from the tetrahedron's class)."""
    one = np.array([[5 * t + 4, 5 * t + i, 5 * t + (i + 1) % 4] for t in range(5) for i in range(4)],
                   dtype=np.int64).reshape(-1)
    base = PERSPECTIVE_VERTS * np.arange(cells, dtype=np.int64)
    return (base[:, None] + one[None, :]).reshape(-1).astype(np.uint32)


def perspective_defines() -> dict:
    """The constant tables of the perspective vertex stage (GLSL array constructors)."""
    from .classification import glsl_table
    from .rptint_order import FACE_NORMALS, FACE_OFFSETS

    tets = ",".join(f"ivec4({a},{b},{c},{d})" for a, b, c, d in FIVE_TET_TEMPLATES.reshape(10, 4))
    normals = ",".join(f"vec3({x:.1f},{y:.1f},{z:.1f})" for x, y, z in FACE_NORMALS.reshape(8, 3))
    offsets = ",".join(f"{d:.1f}" for d in FACE_OFFSETS.reshape(8))
    return {"TET_TEMPLATES": f"ivec4[10]({tets})", "FACE_NORMALS": f"vec3[8]({normals})",
            "FACE_OFFSETS": f"float[8]({offsets})", "TTT_TABLE": glsl_table()}
