"""The exemplar and its similar regions in primal space, and their local frames (thesis 4.1,
"Propagating Mesh Processing").

A region is the set of vertices within a primal radius of its centre vertex that are
edge-connected to the centre inside that ball (``exemplar_region``; target regions are cut the same
way, all at once, by ``_region_parts``).  Each region has a local frame (u, v, w): the frame of
its centre vertex that aligned the heightmap descriptor (tangent_u, tangent_v, normal of the dual
space, ``local_frame``), by default turned by the minimal rotation that takes its normal onto the
region's mean normal (the region's vector area, ``region_normals``; ``transport_frames`` keeps the
tangent spin).  Local coordinates are the orthogonal projection onto the centre's tangent plane
(documented choice: for regions of the descriptor's size the surface is close to a height field
over the tangent plane, both exemplar and targets are projected the same way, so exact copies map
exactly; strongly curved regions would want geodesic polar / exponential-map coordinates, not done
here).  Targets are blended at their border with a smoothstep falloff (``falloff_weight``).

Distances are computed from coordinate differences (never |p|^2 - 2 p.c + |c|^2 on raw
coordinates, which cancels catastrophically on a mesh far from the origin).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

__all__ = ["PropagationError", "ExemplarRegion", "exemplar_region", "exemplar_vertex", "vertex_adjacency",
           "local_frame", "local_coordinates", "vertex_vector_areas", "transport_frames",
           "region_normals", "falloff_weight"]


class PropagationError(ValueError):
    """The exemplar or the targets cannot be used for propagation."""


# --------------------------------------------------------------------------- regions and frames
@dataclass
class ExemplarRegion:
    """The local exemplar (thesis 4.1): a centre vertex, a primal radius and its vertex set.

    vertices: (n,) cleaned-mesh vertex ids (the centre first is not required); faces: (f, 3) the
    mesh faces whose three corners are in the region, in cleaned-mesh ids.
    """
    centre: int
    radius: float
    vertices: np.ndarray
    faces: np.ndarray


def vertex_adjacency(faces, n_vertices) -> sp.csr_matrix:
    """Symmetric vertex adjacency (edges of the triangles) as a CSR boolean matrix."""
    f = np.asarray(faces, dtype=np.int64)
    a = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    b = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    data = np.ones(a.shape[0] * 2, dtype=np.int8)
    m = sp.csr_matrix((data, (np.concatenate([a, b]), np.concatenate([b, a]))),
                      shape=(n_vertices, n_vertices))
    return m


def vertex_faces(faces, n_vertices):
    """The faces around each vertex, as CSR arrays (indptr (n + 1,), face ids by vertex)."""
    f = np.asarray(faces, dtype=np.int64).ravel()
    order = np.argsort(f, kind="stable")
    return np.searchsorted(f[order], np.arange(n_vertices + 1)), order // 3


def _connected_part(adjacency, ball, centre) -> np.ndarray:
    """The vertices of ``ball`` in the same edge-connected component as ``centre`` (within ball)."""
    ball = np.asarray(ball, dtype=np.int64)
    if ball.shape[0] <= 1:
        return ball
    sub = adjacency[ball][:, ball]
    _, labels = connected_components(sub, directed=False)
    where = np.flatnonzero(ball == centre)
    if where.shape[0] == 0:
        return ball
    return ball[labels == labels[where[0]]]


def _region_parts(faces, n_vertices, balls, centres, adjacency=None):
    """For each (ball, centre): the ball's vertices edge-connected to the centre inside the ball.

    Balls that do not share vertices (non-overlapping regions, the normal case) are handled with
    one global labelling: mesh edges whose two ends lie in the same ball give the graph (as in
    :func:`_connected_part`), and one connected-components call separates the parts.  Overlapping
    balls fall back to one call each.  ``adjacency``: the mesh's ``vertex_adjacency`` when the
    caller keeps it (the edges are then read from the balls' rows instead of from every face).
    """
    F = np.asarray(faces, dtype=np.int64)
    sizes = np.array([len(b) for b in balls], dtype=np.int64)
    flat = np.concatenate([np.asarray(b, dtype=np.int64) for b in balls]) if len(balls) else np.zeros(0, np.int64)
    if flat.shape[0] == 0:
        return [np.zeros(0, dtype=np.int64) for _ in balls]
    if np.bincount(flat, minlength=n_vertices).max() > 1:
        if adjacency is None:
            adjacency = vertex_adjacency(F, n_vertices)
        return [_connected_part(adjacency, np.asarray(b, dtype=np.int64), c) for b, c in zip(balls, centres)]
    # the graph on the balls' vertices only (local ids): the same edges, a graph of the balls'
    # size instead of the mesh's (connected components of 20K nodes, not of every vertex)
    label = -np.ones(n_vertices, dtype=np.int64)
    label[flat] = np.repeat(np.arange(len(balls)), sizes)
    local = -np.ones(n_vertices, dtype=np.int64)
    local[flat] = np.arange(flat.shape[0])
    m = flat.shape[0]
    if adjacency is not None:
        # the balls' rows of the adjacency, kept where both ends lie in one ball: already a CSR
        # graph on the local ids (no sub-matrix slicing, no COO conversion)
        if getattr(adjacency, "format", None) != "csr":
            adjacency = sp.csr_matrix(adjacency)
        indptr, indices = adjacency.indptr, adjacency.indices
        start, count = indptr[flat], indptr[flat + 1] - indptr[flat]
        ends = np.cumsum(count)
        col = indices[np.arange(ends[-1]) + np.repeat(start - (ends - count), count)]
        same = label[col] == np.repeat(label[flat], count)
        row_ptr = np.concatenate([[0], np.cumsum(same)])[np.concatenate([[0], ends])]
        graph = sp.csr_matrix((np.ones(row_ptr[-1]), local[col[same]], row_ptr), shape=(m, m))
    else:
        lf = label[F]
        ends = []
        for i, j in ((0, 1), (1, 2), (2, 0)):
            inside = (lf[:, i] >= 0) & (lf[:, i] == lf[:, j])  # mesh edges with both ends in one ball
            ends.append((local[F[inside, i]], local[F[inside, j]]))
        a = np.concatenate([e[0] for e in ends])
        b = np.concatenate([e[1] for e in ends])
        graph = sp.csr_matrix((np.ones(a.shape[0], dtype=np.int8), (a, b)), shape=(m, m))
    _, comp = connected_components(graph, directed=False)
    centres = np.asarray(centres, dtype=np.int64)
    keep = comp == np.repeat(comp[local[centres]], sizes)
    owner = np.repeat(np.arange(len(balls)), sizes)
    kept = flat[keep]
    kept_owner = owner[keep]
    order = np.argsort(kept_owner, kind="stable")
    kept, kept_owner = kept[order], kept_owner[order]
    bounds = np.searchsorted(kept_owner, np.arange(len(balls) + 1))
    return [np.sort(kept[bounds[t]:bounds[t + 1]]) for t in range(len(balls))]


def _balls(points, centres, radius, block=16, candidates=None):
    """Indices (sorted) of the points within radius of each centre, brute force in blocks of
    centres; the squared distances are expanded about the block's first centre, so they keep
    their digits on a mesh far from the origin.  ``candidates``: per centre, a superset of its
    ball (for example from a k-d tree with a slightly larger radius); only those are tested, by
    the same expansion, so the balls are the same."""
    P = np.asarray(points, dtype=np.float64)
    C = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    out = []
    r2 = radius * radius
    for s0 in range(0, C.shape[0], block):
        o = C[s0]
        if candidates is None:
            Q = P - o
            c = C[s0:s0 + block] - o
            qq = np.einsum("ij,ij->i", Q, Q)
            d2 = qq[None, :] - 2.0 * (c @ Q.T) + np.einsum("ij,ij->i", c, c)[:, None]
            for row in d2:
                out.append(np.flatnonzero(row <= r2))
            continue
        for t in range(s0, min(s0 + block, C.shape[0])):
            cand = np.sort(np.asarray(candidates[t], dtype=np.int64))
            Q = P[cand] - o
            c = C[t] - o
            d2 = np.einsum("ij,ij->i", Q, Q) - 2.0 * (Q @ c) + np.dot(c, c)
            out.append(cand[d2 <= r2])
    return out


def _faces_inside(faces, vertex_set, n_vertices, incidence=None) -> np.ndarray:
    """The faces with all three corners in vertex_set, in mesh order; ``incidence``
    (``vertex_faces``) limits the test to the faces around the set."""
    inside = np.zeros(n_vertices, dtype=bool)
    inside[vertex_set] = True
    f = np.asarray(faces, dtype=np.int64)
    if incidence is not None:
        indptr, face_ids = incidence
        vs = np.asarray(vertex_set, dtype=np.int64)
        start, count = indptr[vs], indptr[vs + 1] - indptr[vs]
        shift = np.repeat(start - (np.cumsum(count) - count), count)
        f = f[np.unique(face_ids[np.arange(shift.shape[0]) + shift])]
    return f[inside[f].all(axis=1)]


def exemplar_vertex(positions, selection, active: int = -1, fallback: int = -1) -> int:
    """The exemplar's centre chosen from a selection: ``active`` when it is selected, else the
    selected vertex nearest the selection's centroid, else ``fallback`` (-1: none).
    ``positions`` (N, 3), ``selection`` (N,) bool."""
    sel = np.asarray(selection, dtype=bool).ravel()
    if 0 <= active < sel.shape[0] and sel[active]:
        return int(active)
    chosen = np.flatnonzero(sel)
    if chosen.shape[0] == 0:
        return int(fallback)
    p = np.asarray(positions, dtype=np.float64)[chosen]
    return int(chosen[np.argmin(np.linalg.norm(p - p.mean(axis=0), axis=1))])


def exemplar_region(space, centre, radius=None, vertex_set=None, adjacency=None,
                    candidates=None) -> ExemplarRegion:
    """Build the exemplar region: the vertices within ``radius`` (Euclidean, absolute units; default
    the heightmap radius eps) of ``centre`` that are edge-connected to it inside that ball, or
    exactly ``vertex_set`` when given (then the radius, unless given, is the largest distance of the
    set from the centre; when centre is None the set vertex nearest the set's centroid is used).
    ``candidates``: a superset of the ball's vertices (for example from a k-d tree), tested by the
    same distance; the space's ``vertex_faces`` (when it offers them) find the region's faces
    around it instead of among every face."""
    V = np.asarray(space.vertices, dtype=np.float64)
    n = V.shape[0]
    F = np.asarray(space.faces, dtype=np.int64)
    if vertex_set is not None:
        vs = np.unique(np.asarray(vertex_set, dtype=np.int64))
        if vs.shape[0] == 0 or vs.min() < 0 or vs.max() >= n:
            raise PropagationError(f"exemplar vertex set is empty or out of range (mesh has {n} vertices)")
        if centre is None:
            c = V[vs].mean(axis=0)
            centre = int(vs[np.argmin(np.linalg.norm(V[vs] - c, axis=1))])
        centre = int(centre)
        if not 0 <= centre < n:
            raise PropagationError(f"exemplar centre {centre} out of range (mesh has {n} vertices)")
        if radius is None:
            radius = float(np.max(np.linalg.norm(V[vs] - V[centre], axis=1)))
            radius = radius if radius > 0 else float(space.eps)
        faces = _faces_inside(F, vs, n)
        if faces.shape[0] == 0:
            raise PropagationError("exemplar vertex set contains no whole triangle")
        return ExemplarRegion(centre=centre, radius=float(radius), vertices=vs, faces=faces)
    if centre is None:
        raise PropagationError("give an exemplar centre vertex or a vertex set")
    centre = int(centre)
    if not 0 <= centre < n:
        raise PropagationError(f"exemplar centre {centre} out of range (mesh has {n} vertices)")
    radius = float(space.eps) if radius is None else float(radius)
    if not np.isfinite(radius) or radius <= 0:
        raise PropagationError(f"exemplar radius must be positive, got {radius!r}")
    if candidates is None:
        ball = np.flatnonzero(np.einsum("ij,ij->i", V - V[centre], V - V[centre]) <= radius * radius)
    else:
        cand = np.unique(np.asarray(candidates, dtype=np.int64))
        d = V[cand] - V[centre]
        ball = cand[np.einsum("ij,ij->i", d, d) <= radius * radius]
    if adjacency is None:
        vs = _region_parts(F, n, [ball], [centre])[0]
    else:
        vs = np.sort(_connected_part(adjacency, ball, centre))
    cached = getattr(space, "vertex_faces", None)
    faces = _faces_inside(F, vs, n, incidence=cached() if callable(cached) else None)
    if faces.shape[0] == 0:
        raise PropagationError(
            f"exemplar region around vertex {centre} (radius {radius:g}) has no whole triangle: the "
            "mesh's edges there are longer than the region; use a larger region radius")
    return ExemplarRegion(centre=centre, radius=radius, vertices=vs, faces=faces)


def local_frame(space, centre):
    """(origin (3,), axes (3, 3) rows u, v, w) of a vertex: the heightmap frame (thesis 4.1)."""
    c = int(centre)
    origin = np.asarray(space.vertices[c], dtype=np.float64)
    axes = np.stack([np.asarray(space.tangent_u[c], dtype=np.float64),
                     np.asarray(space.tangent_v[c], dtype=np.float64),
                     np.asarray(space.normals[c], dtype=np.float64)])
    return origin, axes


def local_coordinates(points, origin, axes) -> np.ndarray:
    """(u, v, w) of points in a frame: orthogonal projection on the tangent axes and the normal."""
    return (np.asarray(points, dtype=np.float64) - origin) @ np.asarray(axes).T


def vertex_vector_areas(vertices, faces) -> np.ndarray:
    """(N, 3): one third of the vector area (area times unit normal) of every incident face.

    Summed over a region's vertices this is (up to the border faces) the region's vector area,
    the integral of the surface normal over the region, which depends on the region's border
    curve and not on how its inside is triangulated (Stokes)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    third = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]) / 6.0
    out = np.zeros_like(v)
    for c in range(3):
        out[:, c] = sum(np.bincount(f[:, k], weights=third[:, c], minlength=len(v)) for k in range(3))
    return out


def transport_frames(axes, normals) -> np.ndarray:
    """Rotate frames (T, 3, 3) (rows u, v, w) by the minimal rotation taking w onto ``normals``
    (T, 3) (unit).  A spin of the frame about w by beta stays a spin about the new normal by beta
    (Q S_w(beta) Q^T = S_n(beta)), so planted tangent spins are kept exactly.  Frames whose new
    normal is missing or not within 90 degrees of w are returned unchanged."""
    axes = np.asarray(axes, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    w = axes[:, 2]
    c = np.einsum("ij,ij->i", w, n)
    ok = np.all(np.isfinite(n), axis=1) & (c > 0.0)
    k = np.cross(w, n)  # rotation axis times sin
    cz = np.where(ok, c, 1.0)
    kz = np.where(ok[:, None], k, 0.0)
    # Rodrigues with R x = c x + k x x + k (k . x) / (1 + c)
    out = (cz[:, None, None] * axes + np.cross(kz[:, None, :], axes)
           + kz[:, None, :] * (np.einsum("tj,tij->ti", kz, axes) / (1.0 + cz)[:, None])[:, :, None])
    out[:, 2] = np.where(ok[:, None], n, w)
    # re-orthonormalise (u, v) against rounding: v = w x u
    u = out[:, 0] - np.einsum("ij,ij->i", out[:, 0], out[:, 2])[:, None] * out[:, 2]
    out[:, 0] = u / np.linalg.norm(u, axis=1, keepdims=True)
    out[:, 1] = np.cross(out[:, 2], out[:, 0])
    return out


def region_normals(vector_areas, vertices, owner, n_regions) -> np.ndarray:
    """Unit mean normal of each region (sum of its vertices' vector areas), NaN where it vanishes."""
    s = np.stack([np.bincount(owner, weights=vector_areas[vertices, c], minlength=n_regions)
                  for c in range(3)], axis=1)
    length = np.linalg.norm(s, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(length > 0, s / length, np.nan)


def falloff_weight(distance, radius, blend_band=0.2) -> np.ndarray:
    """Border blending weight: 1 inside (1 - blend_band) * radius, smoothstep down to 0 at radius."""
    d = np.asarray(distance, dtype=np.float64)
    if blend_band <= 0:
        return (d <= radius).astype(np.float64)
    t = np.clip((radius - d) / (blend_band * radius), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)
