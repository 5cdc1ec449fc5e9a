"""RPTINT's orthographic cell projection: ONE triangle per cell, its five tetrahedra integrated per
fragment (thesis 3.2; the per-cell tables of the basis hexahedron, computed once per frame).

In an orthographic view every cell projects like the basis hexahedron moved by a translation,
and along a pixel's ray everything the ray integral needs is affine in screen space or constant:

* the ray in the cell's local index coordinates, ``q(z) = A + z D``: ``A`` (the point at the depth
  of the cell's corner 0) is affine in screen space, ``D`` is the same for every cell;
* the cube's entry and exit depths (slab test per axis) and the depths where the ray crosses the
  four faces of the central tetrahedron (``plane_u(q) = offset_u - sigma_u . q``,
  :data:`core.render.rptint_order.FACE_NORMALS`: 0 on the face, -1 at the corner tetrahedron's
  tip);
* the piecewise-linear field of the five tetrahedra (``RegularVolume.to_tets()``'s split) as the
  central tetrahedron's linear field plus one kink per face:
  ``f(q) = f_c(q) + sum_u k_u min(plane_u(q), 0)``, ``k_u = f_c(tip_u) - s(tip_u)`` -- exact,
  since the corner tetrahedra are disjoint and each one's linear field agrees with ``f_c`` on its
  face. ``f_c(A)``, ``d f_c / dz`` and ``k`` are fixed linear combinations of the cell's 8 corner
  scalars (the weights below).

A ray meets at most three pieces (a corner tetrahedron, the central one, another corner one:
corner tetrahedra share only edges), so a fragment integrates up to three segments, front to
back, and blends once. The triangle encloses the cube's projection (:func:`enclosing_triangle`:
1.59-2.08x the hexagon's area in the bench's views, within 0-12 % of the smallest enclosing
triangle; a quadrilateral of two triangles, 1.03-1.19x, and the exact hexagon, four, were
measured slower on llvmpipe: docs/benchmarks.md); fragments outside the cube find an empty
slab and are discarded. The slab test's per-axis entry and exit depths are affine in screen
space: the vertices carry them (:func:`cell_uniforms`), the fragment takes a max and a min. Where a cube face is edge-on (``D_a = 0``: views along an axis or a face diagonal)
the projection is a parallelogram whose sides are those faces: it is drawn exactly, as two
triangles through grid points (shared bit for bit with the neighbouring cells, so the
rasteriser's edge rule decides the pixels on them, no slab rounding), and the slab test skips
those axes.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..volume.tetrahedralize import _CORNERS, FIVE_TET_TEMPLATES
from .rptint_order import FACE_NORMALS, FACE_OFFSETS

#: |D_a| at most this times |D|: the cube's a-faces are edge-on
EDGE_ON_REL = 1e-6
#: cap of 1 / D_a in the slab test
INV_CAP = 1e30


@dataclass
class BasisCell:
    """Per-frame tables of the cell path (index space -> view space ``grid_to_view``).

    * ``corner`` (V,) int or None: the triangles' vertices as cube corners (edge-on views, V = 6),
      else ``offset`` (V, 2): view xy relative to corner 0 (V = 3);
    * ``local`` (V, 3): ``A`` at each vertex (local index coordinates at corner 0's depth);
    * ``inv_direction`` (3,): ``1 / D`` (capped), ``edge_on`` (3,) bool;
    * per parity (2): ``plane_at`` (2, V, 4) the central faces' ``plane_u(A)`` at each vertex,
      ``plane_rate`` (2, 4) their change per unit depth; ``central_weight`` (2, V, 8) the corner
      weights of ``f_c(A)``; ``central_rate`` (2, 8) of ``d f_c / dz``; ``kink`` (2, 4, 8) of ``k_u``.
    """

    corner: np.ndarray | None
    offset: np.ndarray
    local: np.ndarray
    inv_direction: np.ndarray
    edge_on: np.ndarray
    plane_at: np.ndarray
    plane_rate: np.ndarray
    central_weight: np.ndarray
    central_rate: np.ndarray
    kink: np.ndarray

    @property
    def n_vertices(self) -> int:
        return len(self.local)


def _hull(points: np.ndarray, tol: float) -> list:
    """Indices of the convex hull of 2-D ``points``, counter-clockwise, collinear points dropped
    (monotone chain, on coordinates rounded to ``tol``'s scale so that a row or column of points
    sorts along itself)."""
    span = float(np.ptp(points, axis=0).max()) or 1.0
    points = np.round(np.asarray(points, dtype=np.float64) / (1e-9 * span)) * (1e-9 * span)
    order = sorted(range(len(points)), key=lambda i: (points[i, 0], points[i, 1]))

    def cross(o, a, b):
        return (points[a, 0] - points[o, 0]) * (points[b, 1] - points[o, 1]) - \
               (points[a, 1] - points[o, 1]) * (points[b, 0] - points[o, 0])

    def chain(seq):
        out = []
        for i in seq:
            while len(out) >= 2 and cross(out[-2], out[-1], i) <= tol:
                out.pop()
            out.append(i)
        return out

    lower, upper = chain(order), chain(order[::-1])
    return lower[:-1] + upper[:-1]


def enclosing_triangle(points: np.ndarray) -> np.ndarray:
    """(3, 2) a small triangle containing the 2-D ``points`` (a convex polygon of at most a few
    vertices): the smallest of the triangles bounded by three of the hull's edge lines and of
    those with a hull vertex as apex and sides along its two edges; enlarged by a millionth
    about its centroid (the fragments outside the cube are discarded anyway)."""
    p = np.asarray(points, dtype=np.float64)
    span = float(np.ptp(p, axis=0).max()) or 1.0
    hull = p[_hull(p, 1e-12 * span * span)]
    n = len(hull)
    candidates = []
    edges = [(hull[i], hull[(i + 1) % n] - hull[i]) for i in range(n)]
    for a, b, c in itertools.combinations(range(n), 3):
        tri = []
        for (p0, d0), (p1, d1) in ((edges[a], edges[b]), (edges[b], edges[c]), (edges[c], edges[a])):
            m = np.array([d0, -d1]).T
            if abs(np.linalg.det(m)) <= 1e-12 * span * span:
                break
            t = np.linalg.solve(m, p1 - p0)
            tri.append(p0 + t[0] * d0)
        if len(tri) == 3:
            candidates.append(np.array(tri))
    for i in range(n):  # apex at vertex i, sides along its edges, scaled to cover every point
        a, u, w = hull[i], hull[(i + 1) % n] - hull[i], hull[i - 1] - hull[i]
        m = np.array([u, w]).T
        if abs(np.linalg.det(m)) <= 1e-12 * span * span:
            continue
        coef = np.linalg.solve(m, (hull - a).T)
        s = float(coef.sum(axis=0).max())
        candidates.append(np.array([a, a + s * u, a + s * w]))

    def covers(tri):
        m = np.array([tri[1] - tri[0], tri[2] - tri[0]]).T
        if abs(np.linalg.det(m)) <= 1e-12 * span * span:
            return False
        b = np.linalg.solve(m, (hull - tri[0]).T)
        tol = 1e-9
        return bool(np.all(b >= -tol) and np.all(b.sum(axis=0) <= 1 + tol))

    def area(tri):
        return abs(np.cross(tri[1] - tri[0], tri[2] - tri[0])) / 2

    best = min((t for t in candidates if covers(t)), key=area)
    centre = best.mean(axis=0)
    return centre + (best - centre) * (1 + 1e-6)


def central_weights(parity: int, q: np.ndarray) -> np.ndarray:
    """(..., 8) weights of the corner scalars giving the central tetrahedron's linear field at
    local points ``q`` (..., 3) (extrapolated outside it)."""
    central = FIVE_TET_TEMPLATES[parity, 0]
    c = _CORNERS[central].astype(np.float64)
    m = np.concatenate([c, np.ones((4, 1))], axis=1)  # rows (x, y, z, 1) of the 4 corners
    q = np.asarray(q, dtype=np.float64)
    qh = np.concatenate([q, np.ones(q.shape[:-1] + (1,))], axis=-1)
    bary = qh @ np.linalg.inv(m)  # qh = bary @ m
    out = np.zeros(q.shape[:-1] + (8,))
    out[..., central] = bary
    return out


def basis_cell(grid_to_view: np.ndarray, projection: np.ndarray) -> BasisCell:
    """The cell path's tables for an orthographic view (``grid_to_view``: index space -> view
    space; ``projection`` orthographic)."""
    g2v = np.asarray(grid_to_view, dtype=np.float64)
    m = g2v[:3, :3]
    minv = np.linalg.inv(m)
    direction = minv @ np.array([0.0, 0.0, 1.0])  # local coordinates per unit of view depth
    edge_on = np.abs(direction) <= EDGE_ON_REL * np.linalg.norm(direction)
    with np.errstate(divide="ignore"):
        inv = np.where(edge_on, INV_CAP, np.clip(1.0 / np.where(edge_on, 1.0, direction), -INV_CAP, INV_CAP))
    view = _CORNERS.astype(np.float64) @ m.T  # corner offsets in view space
    if edge_on.any():
        corner = _parallelogram(view[:, :2])
        offset = view[corner, :2]
    else:
        corner = None
        offset = enclosing_triangle(view[:, :2])
    local = np.concatenate([offset, np.zeros((len(offset), 1))], axis=1) @ minv.T
    sigma = FACE_NORMALS  # (2, 4, 3)
    plane_at = FACE_OFFSETS[:, None, :] - np.einsum("pua,va->pvu", sigma, local)
    plane_rate = -np.einsum("pua,a->pu", sigma, direction)
    central_weight = np.stack([central_weights(p, local) for p in range(2)])
    central_rate = np.stack([central_weights(p, direction[None]) - central_weights(p, np.zeros((1, 3)))
                             for p in range(2)])[:, 0]
    kink = np.zeros((2, 4, 8))
    for p in range(2):
        tips = FIVE_TET_TEMPLATES[p, 1:, 0]
        kink[p] = central_weights(p, _CORNERS[tips].astype(np.float64))
        kink[p, np.arange(4), tips] -= 1.0
    return BasisCell(corner, offset, local, inv, edge_on, plane_at, plane_rate, central_weight,
                     central_rate, kink)


def _parallelogram(xy: np.ndarray) -> np.ndarray:
    """(6,) corners of two triangles covering the projection of the cube with edge-on faces:
    the hull's vertices (each the projection of two or four corners: the lowest-numbered one, so
    that neighbouring cells share the grid points), split along a diagonal."""
    span = float(np.ptp(xy, axis=0).max())
    tol = 1e-9 * span
    hull = _hull(xy, 1e-12 * span * span)
    picks = []
    for i in hull:
        same = [c for c in range(8) if np.linalg.norm(xy[c] - xy[i]) <= tol]
        picks.append(min(same))
    if len(picks) != 4:
        raise ValueError(f"an edge-on cube should project to a parallelogram, got {len(picks)} vertices")
    a, b, c, d = picks
    return np.array([a, b, c, a, c, d], dtype=np.int64)


def cell_uniforms(cell: BasisCell) -> dict:
    """The shaders' uniforms of the cell path (rptint.vert / rptint.frag ``CELL``): name -> float
    array in the layout GLSL reads (vec4 rows; a mat4 column by column)."""
    n = cell.n_vertices
    off = np.zeros((n, 4))
    off[:, :2] = cell.offset
    if cell.corner is not None:
        off[:, 3] = cell.corner
    rate = cell.plane_rate
    with np.errstate(divide="ignore"):
        inv = np.where(rate != 0, 1.0 / np.where(rate == 0, 1.0, rate), INV_CAP)
    weight = cell.central_weight.reshape(2 * n, 8)
    # the slab test's per-axis depths (relative to corner 0's) where the ray at each vertex
    # enters and leaves the cube's slab 0 <= q_a <= 1: affine in screen space, interpolated
    z0 = -cell.local * cell.inv_direction
    z1 = z0 + cell.inv_direction
    slab_lo, slab_hi = np.zeros((n, 4)), np.zeros((n, 4))
    slab_lo[:, :3] = np.where(cell.edge_on, -INV_CAP, np.minimum(z0, z1))
    slab_hi[:, :3] = np.where(cell.edge_on, INV_CAP, np.maximum(z0, z1))
    return {
        "cell_offset": off, "cell_slab_lo": slab_lo, "cell_slab_hi": slab_hi,
        "cell_plane_at": cell.plane_at.reshape(2 * n, 4),
        "cell_plane_inv_rate": np.clip(inv, -INV_CAP, INV_CAP), "cell_plane_rate": rate,
        "cell_weight_lo": weight[:, :4], "cell_weight_hi": weight[:, 4:],
        "cell_rate_lo": cell.central_rate[:, :4], "cell_rate_hi": cell.central_rate[:, 4:],
        # k = K s: the mat4 columns are K's columns
        "cell_kink_lo": np.transpose(cell.kink[:, :, :4], (0, 2, 1)),
        "cell_kink_hi": np.transpose(cell.kink[:, :, 4:], (0, 2, 1))}
