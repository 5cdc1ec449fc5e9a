"""Cells cut by the near clipping plane (thesis 3.4 "Projection", appendix C: projected
tetrahedra need every vertex in front of the eye).

Projected tetrahedra classify the *projections* of a cell's four vertices, which is meaningless
for a vertex behind the eye (clip ``w <= 0``) and wrong for a cell the near plane cuts: the GL
clipper would cut its fan triangles at the plane, but each surviving fragment still carries the
segment of the whole cell, and the fragments whose front point lies before the plane are dropped
with their back part. So before projection the cells are split on the CPU, once per view:

* cells wholly on the hidden side of :meth:`Camera.near_plane` are not drawn;
* a cell the plane cuts is replaced by the convex polyhedron on the visible side, split into
  tetrahedra: one vertex visible -> 1 tetrahedron; two or three visible -> a triangular prism ->
  3 tetrahedra ``(a0 a1 a2 b0) (a1 a2 b0 b1) (a2 b0 b1 b2)``, ordered back to front among
  themselves by the side of the eye on their two shared faces (a convex decomposition: adjacency
  order is exact);
* every other cell is untouched, so a view that cuts nothing costs one pass over the vertices.

The pieces' vertices are given as barycentric weights over their cell's 4 vertices, so any linear
per-vertex attribute (scalar, gradient) is interpolated exactly (the field is linear in a cell).
A cut point on edge (inside i, outside o) is ``(1 - t) i + t o``, ``t = h_i / (h_i - h_o)`` with
``h`` the signed near-plane distance, computed the same way in every cell sharing the edge, so
neighbouring pieces share their vertices bit for bit (watertight rasterisation).

:func:`expanded_order` turns a back-to-front cell order into one with the pieces in place of their
cell (ids ``>= n_cells`` name pieces) and the hidden cells left out; :class:`SplitCache` keeps a
renderer's split while its camera does not change.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The prism (a0 a1 a2 | b0 b1 b2, edges a_k b_k) as 3 tetrahedra, vertex slots 0-2 = a, 3-5 = b.
PRISM_TETS = np.array([[0, 1, 2, 3], [1, 2, 3, 4], [2, 3, 4, 5]])


@dataclass
class NearSplit:
    """The cells a near plane hides or cuts, and the pieces of the cut ones (see the module
    docstring). ``weights[j, k]`` are the weights of vertex ``k`` of piece ``j`` over the four
    vertices of cell ``parent[j]``; the pieces of one cell are consecutive, back to front."""

    n_cells: int
    hidden: np.ndarray  # (M,) bool: wholly on the hidden side, not drawn
    cut: np.ndarray  # (M,) bool: crossed by the plane, drawn as pieces
    parent: np.ndarray  # (S,) int64 cell of each piece
    weights: np.ndarray  # (S, 4, 4) float64
    first_piece: np.ndarray  # (M,) int64 index of a cut cell's first piece (0 elsewhere)
    n_pieces: np.ndarray  # (M,) int64 pieces per cell: 1 untouched, 0 hidden, 1 or 3 cut

    def interpolate(self, values: np.ndarray, tets: np.ndarray) -> np.ndarray:
        """Per-vertex ``values`` (N, ...) at the pieces' vertices: (S, 4, ...) float64."""
        v = np.asarray(values, dtype=np.float64)[tets[self.parent]]  # (S, 4, ...)
        return np.einsum("skj,sj...->sk...", self.weights, v)

    def piece_positions(self, positions: np.ndarray, tets: np.ndarray) -> np.ndarray:
        """(S, 4, 3) float32 world positions of the pieces' vertices."""
        return self.interpolate(positions, tets).astype(np.float32)


def _cut_weights(h: np.ndarray, inside: np.ndarray, outside: np.ndarray) -> np.ndarray:
    """(K, 4) weights of the cut points on edges (inside, outside) (local indices (K,))."""
    k = np.arange(len(h))
    hi, ho = h[k, inside], h[k, outside]
    t = hi / (hi - ho)
    w = np.zeros((len(h), 4))
    w[k, inside] = 1.0 - t
    w[k, outside] = t
    return w


def _corner(idx: np.ndarray) -> np.ndarray:
    w = np.zeros((len(idx), 4))
    w[np.arange(len(idx)), idx] = 1.0
    return w


def _side(points_a, points_b, points_c, x, x_w):
    """Orientation of homogeneous points ``(x, x_w)`` against the planes (a, b, c) (K,)."""
    n = np.cross(points_b - points_a, points_c - points_a)
    return np.einsum("kj,kj->k", n, x) - np.einsum("kj,kj->k", n, points_a) * x_w


def split_near(positions: np.ndarray, tets: np.ndarray, camera) -> NearSplit | None:
    """The cells of the mesh (``positions`` (N, 3), ``tets`` (M, 4)) that ``camera``'s near plane
    hides or cuts, and the pieces of the cut ones; None when every vertex is on the visible side
    (the common case: nothing to do)."""
    hv = camera.near_distances(positions)
    if hv.min() >= 0.0:
        return None
    m = len(tets)
    h = hv[tets]  # (M, 4)
    out = h < 0.0
    n_out = out.sum(axis=1)
    hidden = n_out == 4
    cut = (n_out > 0) & (n_out < 4)
    n_pieces = np.where(hidden, 0, 1).astype(np.int64)
    n_pieces[cut] = np.where(n_out[cut] == 3, 1, 3)
    cells = np.flatnonzero(cut)
    # local vertex order per cut cell: visible vertices first (stable)
    order = np.argsort(out[cells], axis=1, kind="stable")
    hc, nc = h[cells], n_out[cells]
    weights = np.zeros((len(cells), 3, 4, 4))
    prism = np.zeros((len(cells), 6, 4))
    one = nc == 3  # one visible vertex i0: the tetrahedron (i0, c(i0 o1), c(i0 o2), c(i0 o3))
    if one.any():
        o = order[one]
        w = weights[one]
        w[:, 0, 0] = _corner(o[:, 0])
        for k in range(3):
            w[:, 0, k + 1] = _cut_weights(hc[one], o[:, 0], o[:, k + 1])
        weights[one] = w
    three = nc == 1  # i0 i1 i2 visible, o hidden: prism (i0 i1 i2 | c(i0 o) c(i1 o) c(i2 o))
    if three.any():
        o = order[three]
        for k in range(3):
            prism[three, k] = _corner(o[:, k])
            prism[three, 3 + k] = _cut_weights(hc[three], o[:, k], o[:, 3])
    two = nc == 2  # i0 i1 visible: prism (i0 c(i0 o0) c(i0 o1) | i1 c(i1 o0) c(i1 o1))
    if two.any():
        o = order[two]
        for k, i in enumerate((0, 1)):
            prism[two, 3 * k] = _corner(o[:, i])
            prism[two, 3 * k + 1] = _cut_weights(hc[two], o[:, i], o[:, 2])
            prism[two, 3 * k + 2] = _cut_weights(hc[two], o[:, i], o[:, 3])
    pr = ~one
    if pr.any():
        # back to front inside the prism: T0 | T1 share (a1 a2 b0), T1 | T2 share (a2 b0 b1)
        p = np.asarray(positions, dtype=np.float64)[tets[cells[pr]]]  # (P, 4, 3)
        slot = np.einsum("psj,pjc->psc", prism[pr], p)  # (P, 6, 3) prism corners
        if camera.is_perspective:
            eye, eye_w = np.broadcast_to(camera.eye, (len(slot), 3)), 1.0
        else:  # the eye at infinity towards the camera
            eye, eye_w = np.broadcast_to(-camera.view_direction, (len(slot), 3)), 0.0
        s01 = _side(slot[:, 1], slot[:, 2], slot[:, 3], eye, eye_w)
        a01 = _side(slot[:, 1], slot[:, 2], slot[:, 3], slot[:, 4], 1.0)  # T1's apex b1
        s12 = _side(slot[:, 2], slot[:, 3], slot[:, 4], eye, eye_w)
        a12 = _side(slot[:, 2], slot[:, 3], slot[:, 4], slot[:, 5], 1.0)  # T2's apex b2
        t0_behind_t1 = s01 * a01 > 0  # the eye on T1's side: T1 in front
        t1_behind_t2 = s12 * a12 > 0
        seq = _prism_sequence(t0_behind_t1, t1_behind_t2)
        tets_w = prism[pr][:, PRISM_TETS]  # (P, 3, 4, 4)
        weights[pr] = np.take_along_axis(tets_w, seq[:, :, None, None], axis=1)
    counts = n_pieces[cells]
    keep = np.arange(3)[None, :] < counts[:, None]
    first = np.zeros(m, dtype=np.int64)
    first[cells] = np.cumsum(counts) - counts
    return NearSplit(
        n_cells=m, hidden=hidden, cut=cut,
        parent=np.repeat(cells, counts).astype(np.int64),
        weights=weights[keep], first_piece=first, n_pieces=n_pieces,
    )


def _prism_sequence(t0_behind_t1: np.ndarray, t1_behind_t2: np.ndarray) -> np.ndarray:
    """(P, 3) back-to-front order of the prism's tetrahedra T0 T1 T2 from the two face tests."""
    table = np.array([[2, 1, 0],   # T1 behind T0, T2 behind T1
                      [1, 0, 2],   # T1 behind T0 and T2
                      [0, 2, 1],   # T0 and T2 behind T1
                      [0, 1, 2]])  # T0 behind T1 behind T2
    return table[2 * t0_behind_t1.astype(np.int64) + t1_behind_t2.astype(np.int64)]


def expanded_order(order: np.ndarray, split: NearSplit | None) -> np.ndarray:
    """The back-to-front ``order`` of cells with hidden cells left out and each cut cell replaced
    by its pieces (ids ``n_cells + j`` for piece ``j``), int64."""
    order = np.asarray(order, dtype=np.int64)
    if split is None:
        return order
    counts = split.n_pieces[order]
    ids = np.repeat(order, counts)
    if not split.cut.any():
        return ids
    rank = np.arange(len(ids)) - np.repeat(np.cumsum(counts) - counts, counts)
    piece = split.cut[ids]
    ids[piece] = split.n_cells + split.first_piece[ids[piece]] + rank[piece]
    return ids


class SplitCache:
    """:func:`split_near` for one mesh, reused while the camera's view and projection stay the
    same (interactive use: the split is one pass over the vertices, the pieces a few per cut cell)."""

    def __init__(self, positions: np.ndarray, tets: np.ndarray):
        self.positions, self.tets = positions, tets
        self._key = None
        self._split = None

    def __call__(self, camera) -> NearSplit | None:
        key = (camera.view.tobytes(), camera.projection.tobytes())
        if key != self._key:
            self._key = key
            self._split = split_near(self.positions, self.tets, camera)
        return self._split
