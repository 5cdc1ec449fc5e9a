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
from .classification import TTT_CLASS, TTT_PERM, affine_weights, classify, cross_tests, fan_triangles, tests_to_index
from .rptint_order import Observer, behind_central, within_cell_order

#: Vertices per cell of the orthographic pattern: 8 corners, then 5 thick vertices.
ORTHO_VERTS = 13
#: Vertices per cell of the perspective pattern: 5 tetrahedra x (4 corners + thick vertex).
PERSPECTIVE_VERTS = 25
#: Indices per cell of the perspective pattern: 5 fans of 4 triangles.
PERSPECTIVE_INDICES = 60
#: Vertices per cell of the orthographic silhouettes: 5 tetrahedra x 1 enclosing triangle.
SILHOUETTE_VERTS = 15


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


@dataclass
class BasisSilhouette:
    """The orthographic silhouette of each basis tetrahedron (per parity (2) and tetrahedron in
    drawing order (5), as :class:`BasisProjection`): ONE triangle enclosing its projection
    (HAPT's ``hapt_silhouette.geom``, computed here once per frame for all cells of a parity),
    and what the fragment stage needs to find the ray segment inside it. Depths are view-space
    z relative to the cell's corner 0; everything is affine in screen space, so a vertex's value
    interpolates exactly.

    * ``offset`` (2, 5, 3, 2): the triangle's vertices, view-space xy relative to corner 0;
    * ``planes`` (2, 5, 3, 4): the depth of each face plane (face i opposite corner i) there;
    * ``side`` (2, 5, 4): +1 front-facing, -1 back-facing, 0 edge-on (bounds nothing);
    * ``scalar_weight`` (2, 5, 3, 4): weights of the tetrahedron's corner scalars giving the
      linear field at the vertex's xy and corner 0's depth (extrapolated outside);
    * ``gradient_z`` (2, 5, 4): weights giving d scalar / d view depth.
    """

    offset: np.ndarray
    planes: np.ndarray
    side: np.ndarray
    scalar_weight: np.ndarray
    gradient_z: np.ndarray


def basis_silhouette(grid_to_view: np.ndarray, projection: np.ndarray, basis: BasisProjection,
                     rel_eps: float = 1e-9) -> BasisSilhouette:
    """The enclosing triangle, face planes and scalar weights of the ten basis tetrahedra of
    ``basis`` (orthographic; the same classes as the fans). Class 1 (t; a b c): the triangle a b
    c; class 3 (t on uw, z): u w z; class 4 (t over t2, z1 z2): t z1 z2; class 2 (diagonals ab,
    cd crossing at X): the triangle with its apex at the vertex farthest from X relative to its
    diagonal, sides along the apex's two quad edges, base through the opposite vertex (at most
    twice the quad's area; the fragments outside the tetrahedron find no segment and are
    discarded). Class 0 (a flat projection): a triangle of zero area."""
    g2v = np.asarray(grid_to_view, dtype=np.float64)
    corners = _CORNERS.astype(np.float64) @ g2v[:3, :3].T  # view offsets of the cell's corners
    proj = np.asarray(projection, dtype=np.float64)
    tets = basis.tet_corners.reshape(10, 4)
    v = corners[tets]  # (10, 4, 3)
    ndc = v[:, :, :2] @ proj[:2, :2].T  # orthographic: affine in view xy, the shift cancels
    tests = cross_tests(ndc)
    xy = corners[:, :2] @ proj[:2, :2].T
    scale = float(np.abs(xy - xy.mean(axis=0)).max()) or 1.0  # basis_projection's snapping
    tests = np.where(np.abs(tests) <= rel_eps * scale * scale, 0.0, tests)
    index = basis_indices(tests)
    cls, perm = TTT_CLASS[index], TTT_PERM[index]
    offset = np.zeros((10, 3, 2))
    planes = np.zeros((10, 3, 4))
    side = np.zeros((10, 4))
    weight = np.zeros((10, 3, 4))
    grad_z = np.zeros((10, 4))
    for t in range(10):
        q = [int(x) for x in perm[t]]
        p = v[t]
        edges = (p[1:] - p[0]).T  # columns e1 e2 e3
        if abs(np.linalg.det(edges)) <= 1e-12 * np.prod(np.linalg.norm(edges, axis=0)) or cls[t] == 0:
            offset[t] = p[0, :2]
            continue
        if cls[t] == 2:
            lam = np.abs([tests[t, 3], -tests[t, 2], tests[t, 1], -tests[t, 0]])
            wa, wb, wc, wd = (lam[i] for i in q)
            mu_a, mu_c = wb / (wa + wb), wd / (wc + wd)
            choices = [(mu_a, q[0], q[2], q[3]), (1 - mu_a, q[1], q[2], q[3]),
                       (mu_c, q[2], q[0], q[1]), (1 - mu_c, q[3], q[0], q[1])]
            mu, apex, u, w = max(choices, key=lambda c: c[0])
            tri = [p[apex, :2], p[apex, :2] + (p[u, :2] - p[apex, :2]) / mu,
                   p[apex, :2] + (p[w, :2] - p[apex, :2]) / mu]
        elif cls[t] == 4:
            tri = [p[q[0], :2], p[q[2], :2], p[q[3], :2]]
        else:
            tri = [p[q[1], :2], p[q[2], :2], p[q[3], :2]]
        offset[t] = tri
        # barycentric weights b(x) = B (x - p0) (rows 1-3), b0 = 1 - sum; at depth 0 (corner 0)
        inv = np.linalg.inv(edges)
        for k, xy in enumerate(tri):
            x = np.array([xy[0], xy[1], 0.0]) - p[0]
            b = inv @ x
            weight[t, k] = [1.0 - b.sum(), *b]
        dz = inv[:, 2]
        grad_z[t] = [-dz.sum(), *dz]
        for i in range(4):
            a, b_, c = (i + 1) % 4, (i + 2) % 4, (i + 3) % 4
            n = np.cross(p[b_] - p[a], p[c] - p[a])
            if n @ (p[i] - p[a]) > 0:
                n = -n
            edge_on = tests[t, 3 - i] == 0.0 or abs(n[2]) <= 1e-9 * np.linalg.norm(n)
            if edge_on:
                continue
            side[t, i] = np.sign(n[2])
            for k, xy in enumerate(tri):
                planes[t, k, i] = p[a, 2] - (n[0] * (xy[0] - p[a, 0]) + n[1] * (xy[1] - p[a, 1])) / n[2]
    return BasisSilhouette(offset.reshape(2, 5, 3, 2), planes.reshape(2, 5, 3, 4), side.reshape(2, 5, 4),
                           weight.reshape(2, 5, 3, 4), grad_z.reshape(2, 5, 4))


def silhouette_uniforms(sil: BasisSilhouette) -> dict:
    """The shaders' uniforms of the silhouette path (rptint.vert ``SILHOUETTE``): name -> array."""
    off = np.zeros((30, 4))
    off[:, :2] = sil.offset.reshape(30, 2)
    return {"sil_offset": off, "sil_planes": sil.planes, "sil_weight": sil.scalar_weight,
            "sil_side": sil.side, "sil_gradient_z": sil.gradient_z}


def basis_indices(tests: np.ndarray) -> np.ndarray:
    """Ternary Truth Table indices of (M, 4) cross tests (signs; 0 exactly zero)."""
    s = np.sign(tests).astype(np.int64) + 1
    return tests_to_index(s[:, 0], s[:, 1], s[:, 2], s[:, 3])
