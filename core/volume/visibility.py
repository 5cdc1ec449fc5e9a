"""Visibility ordering of tetrahedra, back to front (thesis 3.4 "Cells Sorting", appendix C).

* :func:`centroid_order` -- the approximate sort HAPT uses by default: tetrahedra by the depth of
  their centroids, farthest first.
* :func:`mpvonc_order` -- Williams' MPVONC (Meshed Polyhedra Visibility Ordering for Non-Convex
  meshes, 1992), the exact CPU ordering the thesis compares against (Table 3.1).

MPVONC, vectorised
------------------
1. Every interior face gives one constraint: with the outward normal ``n`` of tetrahedron ``t``
   on the face shared with ``u``, ``u`` is behind ``t`` when ``n . d > 0`` (orthographic,
   ``d`` the view direction) or ``n . (p - eye) > 0`` (perspective, ``p`` on the face): ``u`` is
   drawn before ``t``. These edges form the MPVO graph.
2. Cycles (possible with perspective or badly shaped meshes) are found as the strongly connected
   components of the graph (scipy.sparse.csgraph); each non-trivial component is counted and
   reported, and ordered internally by centroid depth (the fallback), never silently ignored.
3. Levels: Kahn's topological sort in waves over the condensed graph (all cells whose behind
   neighbours are done form one wave; one numpy pass per wave, not per cell).
4. Non-convex meshes (Williams' MPVONC boundary handling): MPVO alone orders only adjacent cells;
   cells that see each other across a cavity are unrelated in the graph. Williams starts the
   depth-first traversal from the cells owning boundary faces, sorted by the depth of those faces,
   farthest first, emitting each start cell's whole "behind" closure before the next one. The
   block in which a cell is emitted is the smallest rank of a start cell in front of it; that
   *key* is propagated along the graph wave by wave, and the order is (key, level) -- exactly the
   DFS order of MPVONC up to ties, and a valid topological order of the graph.
"""
from __future__ import annotations

import warnings

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from .camera import Camera
from .model import TET_FACES, TetVolume


def centroid_order(volume: TetVolume, camera: Camera) -> np.ndarray:
    """int32 tetrahedron indices back to front (farthest centroid first) by
    :meth:`Camera.depth` (orthographic: along the view direction; perspective: eye distance)."""
    depth = camera.depth(volume.centroids.astype(np.float64))
    return np.argsort(-depth, kind="stable").astype(np.int32)


def _interior_faces(volume: TetVolume):
    """Each interior face once: (t, local face, u) with t < u, plus its outward normal from t
    and a point on it."""
    adj = volume.face_adjacency
    t, i = np.nonzero(adj >= 0)
    u = adj[t, i]
    keep = t < u
    t, i, u = t[keep], i[keep], u[keep]
    p = volume.positions.astype(np.float64)
    tri = volume.tets[t[:, None], TET_FACES[i]]  # (F, 3) vertex ids, outward from t
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    n = np.cross(b - a, c - a)
    # Orient outward from t by its opposite vertex (independent of TET_FACES' winding).
    opposite = p[volume.tets[t, i]]
    n *= np.where(np.einsum("ij,ij->i", n, a - opposite) < 0, -1.0, 1.0)[:, None]
    return t, u, n, (a + b + c) / 3.0


def behind_edges(volume: TetVolume, camera: Camera):
    """The MPVO graph: arrays (behind, front) of tetrahedron pairs sharing a face, ``behind``
    to be drawn first. Faces seen exactly edge-on give no constraint."""
    t, u, n, pc = _interior_faces(volume)
    if camera.is_perspective:
        s = np.einsum("ij,ij->i", n, pc - camera.eye[None, :])
    else:
        s = n @ camera.view_direction
    u_behind = s > 0
    t_behind = s < 0
    behind = np.concatenate([u[u_behind], t[t_behind]])
    front = np.concatenate([t[u_behind], u[t_behind]])
    return behind.astype(np.int64), front.astype(np.int64)


def _levels(n: int, behind: np.ndarray, front: np.ndarray) -> np.ndarray:
    """Kahn's algorithm in waves on a DAG of n nodes: level = longest chain of behind nodes."""
    indeg = np.bincount(front, minlength=n)
    succ = sparse.csr_matrix((np.ones(len(behind), dtype=np.int8), (behind, front)), shape=(n, n))
    indptr, indices = succ.indptr, succ.indices
    level = np.full(n, -1, dtype=np.int64)
    wave = np.flatnonzero(indeg == 0)
    L = 0
    done = 0
    while wave.size:
        level[wave] = L
        done += wave.size
        starts, ends = indptr[wave], indptr[wave + 1]
        counts = ends - starts
        if counts.sum() == 0:
            break
        idx = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
        nxt = indices[idx]
        dec = np.bincount(nxt, minlength=n)
        indeg -= dec
        cand = np.unique(nxt)
        wave = cand[indeg[cand] == 0]
        L += 1
    if done != n:  # cannot happen on a condensed graph
        raise RuntimeError(f"visibility graph is not acyclic after condensation ({n - done} nodes left)")
    return level


def mpvonc_order(volume: TetVolume, camera: Camera, *, warn: bool = True):
    """MPVONC visibility order (Williams 1992; thesis 3.4 "Cells Sorting").

    Returns ``(order, cycles)``: int32 tetrahedron indices back to front, and the number of
    cells that lie in visibility cycles (0 for a consistent order). Cells in cycles are ordered
    by centroid depth among themselves, and a warning says so (unless ``warn=False``).
    See the module docstring for the algorithm.
    """
    m = volume.n_tets
    behind, front = behind_edges(volume, camera)
    depth = camera.depth(volume.centroids.astype(np.float64))

    # --- cycles: strongly connected components, condensed to one node each
    g = sparse.csr_matrix((np.ones(len(behind), dtype=np.int8), (behind, front)), shape=(m, m))
    n_comp, comp = csgraph.connected_components(g, directed=True, connection="strong")
    sizes = np.bincount(comp, minlength=n_comp)
    cycles = int(sizes[sizes > 1].sum())
    if cycles and warn:
        warnings.warn(
            f"MPVONC: {cycles} cells in {int(np.count_nonzero(sizes > 1))} visibility cycles; "
            "they are ordered by centroid depth among themselves",
            stacklevel=2,
        )
    cb, cf = comp[behind], comp[front]
    keep = cb != cf
    cb, cf = cb[keep], cf[keep]
    if cb.size:
        pair = np.unique(cb.astype(np.int64) * n_comp + cf)
        cb, cf = pair // n_comp, pair % n_comp
    level = _levels(n_comp, cb, cf)

    # --- MPVONC start cells: tetrahedra with boundary faces, farthest boundary face first
    bt = volume.boundary_face_tets.astype(np.int64)
    bf = volume.boundary_faces
    p = volume.positions.astype(np.float64)
    bdepth = camera.depth(p[bf].mean(axis=1))
    cell_bdepth = np.full(m, -np.inf)
    np.maximum.at(cell_bdepth, bt, bdepth)
    is_root = np.isfinite(cell_bdepth)
    rank = np.full(m, np.iinfo(np.int64).max, dtype=np.int64)
    roots = np.flatnonzero(is_root)
    rank[roots[np.argsort(-cell_bdepth[roots], kind="stable")]] = np.arange(roots.size)
    key = np.full(n_comp, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(key, comp, rank)

    # --- propagate the smallest start rank from front to behind, one level at a time
    if cb.size:
        lf = level[cf]
        by_level = np.argsort(-lf, kind="stable")
        cb_s, cf_s, lf_s = cb[by_level], cf[by_level], lf[by_level]
        cuts = np.flatnonzero(np.diff(lf_s)) + 1
        for lo, hi in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [lf_s.size]])):
            np.minimum.at(key, cb_s[lo:hi], key[cf_s[lo:hi]])

    comp_pos = np.empty(n_comp, dtype=np.int64)
    comp_pos[np.lexsort((level, key))] = np.arange(n_comp)
    order = np.lexsort((-depth, comp_pos[comp]))
    return order.astype(np.int32), cycles
