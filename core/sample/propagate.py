"""Propagating mesh processing from a local exemplar to similar regions (thesis 4.1, "Propagating
Mesh Processing"; 4.2).

For the exemplar region and every target region the local frame (u, v, w) of its centre vertex (the
frame that aligned the heightmap descriptor: tangent_u, tangent_v, normal of the dual space) gives
each region vertex local coordinates.  By default (``frame="region"``) that frame is first turned
by the minimal rotation that takes its normal onto the region's mean normal (the region's vector
area, ``region_normals``; ``transport_frames`` keeps the tangent spin); ``frame="vertex"`` keeps
the centre vertex's own frame.  Because the descriptor is rotation invariant the target frame is
rotated in its tangent plane by the angle alpha that best aligns the target's heights with the
exemplar's, found by brute force (the thesis rejects Revaud's Zernike phase estimate):

1. coarse: the exemplar's stored heightmap is resampled (bilinear) at the target's cell centres
   rotated by every alpha in [0, 360) at ``coarse_step`` degrees; the mean squared difference over
   valid cells is computed for all targets and all angles at once with three matrix products.
   Heightmaps are compared after removing their least-squares plane (the tilt of a frame taken at a
   vertex on a slope), and the ``candidates`` lowest local minima are kept;
2. fine: from those minima and from ``uniform_starts`` evenly spread angles (the 16 x 16 heightmaps
   of centre vertices that sit at slightly different places of the feature can put the true angle
   outside the best coarse basins), the exemplar's height field w(u, v) (interpolated on the
   exemplar triangles, rasterised once over a ball ``align_margin`` = 75% wider than the region,
   so that target points moved by the translation still have exemplar surface under them instead
   of dropping out of the mean; the propagated values are still read from the region only) is
   compared with the target region vertices' heights: a scan of +-3 coarse steps, then a damped
   Gauss-Newton fit of a rigid motion (alpha, t_u, t_v) of the target's tangent coordinates plus
   a height offset (``height_model="offset"``: eliminated in closed form, the centre vertices sit
   at different heights of the feature), vectorised over targets x starts x points (64 points per
   target); the best start of each target is then polished on up to ``max_points`` vertices.  The
   translation (at most max(0.5, align_margin) times the region radius) absorbs the offset between
   a target's centre vertex and the point that really corresponds to the exemplar centre
   (re-triangulated copies); for exact copies it is ~0.  ``height_model="plane"`` instead removes
   each side's own least-squares plane before comparing (the choice for vertex frames).

Why region frames and the offset model (measured on the planted re-triangulated copies of
tests/core/test_propagate.py, ``sample_synthetic.planted_surface(copies=4, distractors=2)``, every
copy mapped, median error of the mapped points in eps): the query's centre vertices sit on the
steep flank of the bump-beside-dimple feature, their one-ring normals are 14-41 degrees off the
base plane and differ by up to 27 degrees between copies, so orthogonal projections of the copies
differ by a foreshortening no rigid motion of the plane absorbs; removing each side's plane then
removes the feature's dominant odd (linear) part, leaves a shape close to symmetric under a half
turn, and a fit about 160-180 degrees off can score lower than the true one.  The search is not
at fault (refined from 36 starts, the global minimum of the cost is the wrong one), nor is the
180-degree frame orientation of ``dual_space.orient_frames`` (the same result without it).
Which copy fails depends on the normals: with the one-ring (vertex) frames and plane model the
test's seeds 7 and 8 give a largest error of 1.09 eps with angle-weighted normals (0.175 with
area-weighted ones); over seeds 0-19 (60 copies) 4 (angle) and 6 (area) copies are above
0.2 eps.  Region frames + offset model + 0.75 margin: largest error 0.086 eps, none above 0.2,
median 0.026, with either normal weighting (region frames with the plane model: 2-4 failures;
the offset model with vertex frames: 34, the frame tilt then is not compensated at all).

Convention: the target's height field satisfies f_t(u, v) ~ f_e(R(alpha) (u, v) + t), so a target
vertex with target-frame coordinates (u, v, w) corresponds to the exemplar point R(alpha) (u, v) + t.

Local coordinates are the orthogonal projection onto the centre's tangent plane (documented
choice: for regions of the descriptor's size the surface is close to a height field over the tangent
plane, both exemplar and targets are projected the same way, so exact copies map exactly; strongly
curved regions would want geodesic polar / exponential-map coordinates, not done here).

The exemplar's value at a target vertex is the barycentric interpolation on the exemplar triangles
embedded in the exemplar's (u, v) plane (``PatchLocator``: a uniform-grid point location,
vectorised); a target point outside the exemplar's footprint takes the nearest exemplar vertex's
value.  Targets are blended at their border with a smoothstep falloff weight over the outer
``blend_band`` fraction of the region radius.  One mechanism (``propagate_attribute``) serves UVs,
displacements (``kind="vector"``: rotated from the exemplar frame into each target frame) and any
per-vertex attribute (colours, weights).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

__all__ = ["PropagationError", "ExemplarRegion", "PatchLocator", "PropagationPlan",
           "exemplar_region", "local_frame", "local_coordinates", "vertex_vector_areas",
           "transport_frames", "region_normals", "vertex_adjacency",
           "rotated_heightmaps", "coarse_rotation", "falloff_weight", "plan_propagation",
           "propagate_attribute"]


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


def _region_parts(faces, n_vertices, balls, centres):
    """For each (ball, centre): the ball's vertices edge-connected to the centre inside the ball.

    Balls that do not share vertices (non-overlapping regions, the normal case) are handled with
    one global labelling: mesh edges whose two ends lie in the same ball give the graph (as in
    :func:`_connected_part`), and one connected-components call separates the parts.  Overlapping balls fall back to one call each.
    """
    F = np.asarray(faces, dtype=np.int64)
    sizes = np.array([len(b) for b in balls], dtype=np.int64)
    flat = np.concatenate([np.asarray(b, dtype=np.int64) for b in balls]) if len(balls) else np.zeros(0, np.int64)
    if flat.shape[0] == 0:
        return [np.zeros(0, dtype=np.int64) for _ in balls]
    if np.bincount(flat, minlength=n_vertices).max() > 1:
        adjacency = vertex_adjacency(F, n_vertices)
        return [_connected_part(adjacency, np.asarray(b, dtype=np.int64), c) for b, c in zip(balls, centres)]
    label = -np.ones(n_vertices, dtype=np.int64)
    label[flat] = np.repeat(np.arange(len(balls)), sizes)
    a = np.concatenate([F[:, 0], F[:, 1], F[:, 2]])
    b = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    inside = (label[a] >= 0) & (label[a] == label[b])  # mesh edges with both ends in one ball
    a, b = a[inside], b[inside]
    graph = sp.csr_matrix((np.ones(a.shape[0], dtype=np.int8), (a, b)), shape=(n_vertices, n_vertices))
    _, comp = connected_components(graph, directed=False)
    centres = np.asarray(centres, dtype=np.int64)
    keep = comp[flat] == np.repeat(comp[centres], sizes)
    owner = np.repeat(np.arange(len(balls)), sizes)
    kept = flat[keep]
    kept_owner = owner[keep]
    order = np.argsort(kept_owner, kind="stable")
    kept, kept_owner = kept[order], kept_owner[order]
    bounds = np.searchsorted(kept_owner, np.arange(len(balls) + 1))
    return [np.sort(kept[bounds[t]:bounds[t + 1]]) for t in range(len(balls))]


def _balls(points, centres, radius, block=16):
    """Indices of the points within radius of each centre (brute force in blocks of centres)."""
    P = np.asarray(points, dtype=np.float64)
    C = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    out = []
    pp = np.einsum("ij,ij->i", P, P)
    r2 = radius * radius
    for s0 in range(0, C.shape[0], block):
        c = C[s0:s0 + block]
        d2 = pp[None, :] - 2.0 * (c @ P.T) + np.einsum("ij,ij->i", c, c)[:, None]
        for row in d2:
            out.append(np.flatnonzero(row <= r2))
    return out


def _faces_inside(faces, vertex_set, n_vertices) -> np.ndarray:
    inside = np.zeros(n_vertices, dtype=bool)
    inside[vertex_set] = True
    f = np.asarray(faces, dtype=np.int64)
    return f[inside[f].all(axis=1)]


def exemplar_region(space, centre, radius=None, vertex_set=None, adjacency=None) -> ExemplarRegion:
    """Build the exemplar region: the vertices within ``radius`` (Euclidean, absolute units; default
    the heightmap radius eps) of ``centre`` that are edge-connected to it inside that ball, or
    exactly ``vertex_set`` when given (then the radius, unless given, is the largest distance of the
    set from the centre; when centre is None the set vertex nearest the set's centroid is used)."""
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
    ball = np.flatnonzero(np.einsum("ij,ij->i", V - V[centre], V - V[centre]) <= radius * radius)
    if adjacency is None:
        vs = _region_parts(F, n, [ball], [centre])[0]
    else:
        vs = np.sort(_connected_part(adjacency, ball, centre))
    faces = _faces_inside(F, vs, n)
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


# --------------------------------------------------------------------------- point location
class PatchLocator:
    """Point location in a triangulated 2-D patch, vectorised with a uniform bin grid.

    uv: (n, 2) vertex positions in the plane; faces: (f, 3) indices into uv.  ``weights(points)``
    returns (corners (m, 3), barycentric (m, 3), hit (m,)): for points inside a triangle, its corners
    and barycentric coordinates; for points outside every triangle, the nearest vertex (weight 1).
    """

    def __init__(self, uv, faces, tolerance=1e-6):
        self.uv = np.asarray(uv, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.tolerance = tolerance
        f = self.faces.shape[0]
        if f == 0:
            raise PropagationError("patch has no triangles")
        tri = self.uv[self.faces]
        lo, hi = tri.min(axis=1), tri.max(axis=1)
        self.origin = lo.min(axis=0)
        extent = float(np.max(hi.max(axis=0) - self.origin))
        self.nbins = int(max(1, min(512, np.sqrt(f / 2.0))))
        self.cell = max(extent, 1e-300) / self.nbins * (1 + 1e-9)
        i0 = np.clip(np.floor((lo - self.origin) / self.cell).astype(np.int64), 0, self.nbins - 1)
        i1 = np.clip(np.floor((hi - self.origin) / self.cell).astype(np.int64), 0, self.nbins - 1)
        wx = i1[:, 0] - i0[:, 0] + 1
        counts = wx * (i1[:, 1] - i0[:, 1] + 1)
        tri_id = np.repeat(np.arange(f), counts)
        local = np.arange(tri_id.shape[0]) - np.repeat(np.cumsum(counts) - counts, counts)
        wxr = wx[tri_id]
        bx = i0[tri_id, 0] + local % wxr
        by = i0[tri_id, 1] + local // wxr
        b = by * self.nbins + bx
        order = np.argsort(b, kind="stable")
        self.bin_tris = tri_id[order]
        self.bin_start = np.searchsorted(b[order], np.arange(self.nbins * self.nbins + 1))
        # barycentric transform: [l1, l2] = Minv @ (p - a)
        a = tri[:, 0]
        e1 = tri[:, 1] - a
        e2 = tri[:, 2] - a
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        self.valid = np.abs(det) > 1e-14 * max(extent, 1e-300) ** 2
        det = np.where(self.valid, det, 1.0)
        self.a = a
        self.minv = np.stack([np.stack([e2[:, 1], -e2[:, 0]], axis=1),
                              np.stack([-e1[:, 1], e1[:, 0]], axis=1)], axis=1) / det[:, None, None]
        self._tree = None

    def weights(self, points):
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        m = p.shape[0]
        corners = np.zeros((m, 3), dtype=np.int64)
        bary = np.zeros((m, 3))
        hit = np.zeros(m, dtype=bool)
        g = np.floor((p - self.origin) / self.cell).astype(np.int64)
        inside_grid = np.all((g >= 0) & (g < self.nbins), axis=1)
        pts = np.flatnonzero(inside_grid)
        if pts.shape[0]:
            b = g[pts, 1] * self.nbins + g[pts, 0]
            start = self.bin_start[b]
            cnt = self.bin_start[b + 1] - start
            pair_pt = np.repeat(pts, cnt)
            offs = np.arange(pair_pt.shape[0]) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            pair_tri = self.bin_tris[np.repeat(start, cnt) + offs]
            d = p[pair_pt] - self.a[pair_tri]
            l12 = np.einsum("kij,kj->ki", self.minv[pair_tri], d)
            l0 = 1.0 - l12[:, 0] - l12[:, 1]
            score = np.minimum(l0, np.minimum(l12[:, 0], l12[:, 1]))
            score = np.where(self.valid[pair_tri], score, -np.inf)
            # best triangle per point: sort pairs by (point, -score), keep the first of each point
            order = np.lexsort((-score, pair_pt))
            first = np.ones(order.shape[0], dtype=bool)
            first[1:] = pair_pt[order][1:] != pair_pt[order][:-1]
            sel = order[first]
            ok = score[sel] >= -self.tolerance
            sel = sel[ok]
            q = pair_pt[sel]
            corners[q] = self.faces[pair_tri[sel]]
            bb = np.stack([l0[sel], l12[sel, 0], l12[sel, 1]], axis=1)
            bb = np.clip(bb, 0.0, None)
            bary[q] = bb / bb.sum(axis=1, keepdims=True)
            hit[q] = True
        miss = np.flatnonzero(~hit)
        if miss.shape[0]:
            if self._tree is None:
                used = np.unique(self.faces)
                self._used = used
                self._tree = cKDTree(self.uv[used])
            _, nearest = self._tree.query(p[miss])
            corners[miss] = self._used[nearest][:, None]
            bary[miss] = [1.0, 0.0, 0.0]
        return corners, bary, hit

    def interpolate(self, values, points):
        corners, bary, hit = self.weights(points)
        vals = np.asarray(values, dtype=np.float64)
        out = np.einsum("mk,mk...->m...", bary, vals[corners])
        return out, hit


# --------------------------------------------------------------------------- rotation search
def _bilinear_nan(grid, x, y):
    """Bilinear sample of grid (G, G) at continuous indices (x = column, y = row); NaN outside the
    grid or when a neighbour with non-zero weight is NaN (exact cell centres reproduce the grid)."""
    G0, G1 = grid.shape
    tol = 1e-9
    inside = (x >= -tol) & (y >= -tol) & (x <= G1 - 1 + tol) & (y <= G0 - 1 + tol)
    xc = np.clip(x, 0, G1 - 1)
    yc = np.clip(y, 0, G0 - 1)
    x0 = np.minimum(np.floor(xc).astype(np.int64), G1 - 2)
    y0 = np.minimum(np.floor(yc).astype(np.int64), G0 - 2)
    fx = xc - x0
    fy = yc - y0
    out = np.zeros(np.broadcast(x, y).shape)
    bad = ~inside
    for dy, dx, w in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)), (1, 0, (1 - fx) * fy), (1, 1, fx * fy)):
        val = grid[y0 + dy, x0 + dx]
        used = w > 1e-12
        bad |= used & ~np.isfinite(val)
        out += np.where(used, w * np.where(np.isfinite(val), val, 0.0), 0.0)
    return np.where(bad, np.nan, out)


def rotated_heightmaps(heightmap, angles) -> np.ndarray:
    """T_alpha[i, j] = f(R(alpha) (u_j, v_i)): the heightmap (G, G) resampled at its own cell centres
    rotated by each angle (radians).  Cell (i, j) is centred at u = ((j + .5) / G * 2 - 1) eps,
    v = ((i + .5) / G * 2 - 1) eps, so rotation about the grid centre needs no eps.  (A, G, G)."""
    h = np.asarray(heightmap, dtype=np.float64)
    G = h.shape[0]
    c = (np.arange(G) + 0.5) / G * 2 - 1
    uu, vv = np.meshgrid(c, c)  # uu[i, j] = u_j, vv[i, j] = v_i
    ca = np.cos(angles)[:, None, None]
    sa = np.sin(angles)[:, None, None]
    ru = ca * uu - sa * vv
    rv = sa * uu + ca * vv
    return _bilinear_nan(h, (ru + 1) * G / 2 - 0.5, (rv + 1) * G / 2 - 0.5)


def coarse_rotation(exemplar_heightmap, target_heightmaps, step_degrees=1.0, min_cells=8):
    """Brute-force alpha for all targets at once (thesis 4.1): cost[t, a] = mean over cells valid in
    both of (T_a - H_t)^2.  Returns (best angles (T,) radians, costs (T, A), angles (A,))."""
    angles = np.deg2rad(np.arange(0.0, 360.0, float(step_degrees)))
    T = rotated_heightmaps(exemplar_heightmap, angles).reshape(angles.shape[0], -1)
    H = np.asarray(target_heightmaps, dtype=np.float64).reshape(len(target_heightmaps), -1)
    Ma = np.isfinite(T).astype(np.float64)
    Mt = np.isfinite(H).astype(np.float64)
    T0 = np.where(Ma > 0, T, 0.0)
    H0 = np.where(Mt > 0, H, 0.0)
    count = Mt @ Ma.T
    sse = Mt @ (T0 * T0).T - 2.0 * (H0 @ T0.T) + (H0 * H0) @ Ma.T
    cost = np.where(count >= min_cells, np.maximum(sse, 0.0) / np.maximum(count, 1.0), np.inf)
    best = np.argmin(cost, axis=1)
    return angles[best], cost, angles


class _HeightRaster:
    """The exemplar's height w over its (u, v) plane, rasterised on a (R, R) grid for fast
    bilinear lookups in the fine rotation search (heights interpolated on the exemplar triangles)."""

    def __init__(self, locator, heights, radius, resolution=96, limit=None):
        self.radius = radius
        self.limit = 0.5 * radius if limit is None else limit  # largest translation accepted
        self.res = resolution
        c = (np.arange(resolution) + 0.5) / resolution * 2 - 1
        uu, vv = np.meshgrid(c * radius, c * radius)
        pts = np.stack([uu.ravel(), vv.ravel()], axis=1)
        w, hit = locator.interpolate(heights, pts)
        w = np.where(hit, w, np.nan)
        self.grid = w.reshape(resolution, resolution)

    def sample(self, u, v):
        return self.sample_gradient(u, v, gradient=False)

    def sample_gradient(self, u, v, gradient=True):
        """Bilinear value and its exact (u, v) derivatives from the same four cells (NaN where a
        cell is missing or outside the raster)."""
        s = self.res / (2 * self.radius)
        g = self.grid
        n = self.res
        x = (u + self.radius) * s - 0.5
        y = (v + self.radius) * s - 0.5
        inside = (x >= 0) & (y >= 0) & (x <= n - 1) & (y <= n - 1)
        x0 = np.clip(np.floor(x).astype(np.int64), 0, n - 2)
        y0 = np.clip(np.floor(y).astype(np.int64), 0, n - 2)
        fx = np.clip(x - x0, 0.0, 1.0)
        fy = np.clip(y - y0, 0.0, 1.0)
        v00 = g[y0, x0]
        v01 = g[y0, x0 + 1]
        v10 = g[y0 + 1, x0]
        v11 = g[y0 + 1, x0 + 1]
        top = v00 + (v01 - v00) * fx
        bottom = v10 + (v11 - v10) * fx
        val = top + (bottom - top) * fy
        if not gradient:
            return np.where(inside, val, np.nan)
        gx = ((v01 - v00) * (1 - fy) + (v11 - v10) * fy) * s
        gy = (bottom - top) * s
        bad = ~inside
        return np.where(bad, np.nan, val), np.where(bad, np.nan, gx), np.where(bad, np.nan, gy)


def _plane_fit(u, v, w):
    """Least-squares plane w ~ a + b u + c v of points (1-D arrays): (a, b, c)."""
    A = np.stack([np.ones_like(u), u, v], axis=1)
    return np.linalg.lstsq(A, w, rcond=None)[0]


def _plane_residual(u, v, w, valid):
    """Heights minus their least-squares plane a + b u + c v, batched over the first axis (valid
    entries only; the frame tilt at an off-centre vertex is removed before comparing shapes)."""
    m = valid.astype(np.float64)
    wz = np.where(valid, w, 0.0)
    uz = np.where(valid, u, 0.0)
    vz = np.where(valid, v, 0.0)
    axes = tuple(range(1, u.ndim))
    s = lambda x: x.sum(axis=axes)
    A = np.stack([np.stack([s(m), s(uz), s(vz)], -1), np.stack([s(uz), s(uz * uz), s(uz * vz)], -1),
                  np.stack([s(vz), s(uz * vz), s(vz * vz)], -1)], -2)
    rhs = np.stack([s(wz), s(uz * wz), s(vz * wz)], -1)
    A = A + np.eye(3) * 1e-12 * (np.abs(A).max(axis=(-1, -2), keepdims=True) + 1e-300)
    c = np.linalg.solve(A, rhs[..., None])[..., 0]
    shape = (-1,) + (1,) * (u.ndim - 1)
    plane = c[:, 0].reshape(shape) + c[:, 1].reshape(shape) * u + c[:, 2].reshape(shape) * v
    return np.where(valid, w - plane, np.nan)


def _target_samples(uvw, owner, n_targets, max_points):
    """A deterministic subsample of up to max_points vertices per target, padded: (T, P, 3), (T, P)."""
    order = np.argsort(owner, kind="stable")
    own = owner[order]
    starts = np.searchsorted(own, np.arange(n_targets))
    counts = np.searchsorted(own, np.arange(n_targets), side="right") - starts
    P = int(min(max_points, max(1, counts.max(initial=1))))
    k = np.arange(P)
    pick = starts[:, None] + (k[None, :] * np.maximum(counts, 1)[:, None]) // P
    valid = (k[None, :] < counts[:, None]) & (counts[:, None] > 0)
    pick = np.where(valid, np.minimum(pick, max(len(order) - 1, 0)), 0)
    return uvw[order[pick]], valid


def _map_points(u, v, alpha, tx, ty):
    ca, sa = np.cos(alpha), np.sin(alpha)
    return ca * u - sa * v + tx, sa * u + ca * v + ty


def _rotation_scan(raster, pts, heights, valid, centre_angles, half_width, step, offset=False):
    """Brute-force rotation only, around centre_angles (vectorised over targets x angles x points)."""
    T = pts.shape[0]
    offsets = np.arange(-half_width, half_width + 0.5 * step, step)
    ang = centre_angles[:, None] + offsets[None, :]  # (T, A)
    qu, qv = _map_points(pts[:, None, :, 0], pts[:, None, :, 1], ang[:, :, None], 0.0, 0.0)
    diff = raster.sample(qu, qv) - heights[:, None, :]
    ok = np.isfinite(diff) & valid[:, None, :]
    cnt = ok.sum(axis=2)
    if offset:  # the best height offset between the two, in closed form (its mean)
        diff = diff - (np.where(ok, diff, 0.0).sum(axis=2) / np.maximum(cnt, 1))[:, :, None]
    cost = np.where(cnt > 0, np.where(ok, diff * diff, 0.0).sum(axis=2) / np.maximum(cnt, 1), np.inf)
    best = np.argmin(cost, axis=1)
    found = np.isfinite(cost[np.arange(T), best])
    return np.where(found, ang[np.arange(T), best], centre_angles), cost[np.arange(T), best]


def _coarse_candidates(cost, angles, m):
    """The m lowest local minima (circular) of each target's coarse cost curve: (T, m) angles
    (repeats of the best when a curve has fewer minima)."""
    left = np.roll(cost, 1, axis=1)
    right = np.roll(cost, -1, axis=1)
    is_min = (cost <= left) & (cost <= right) & np.isfinite(cost)
    masked = np.where(is_min, cost, np.inf)
    order = np.argsort(masked, axis=1, kind="stable")[:, :m]
    best = order[:, :1]
    order = np.where(np.isfinite(np.take_along_axis(masked, order, axis=1)), order, best)
    return angles[order]


def _rigid_refine(raster, pts, heights, valid, alphas, iterations=12, damping=1e-3, start_translation=None,
                  offset=False):
    """Gauss-Newton (Levenberg damped) on (alpha, t_u, t_v) per target, all targets at once:
    minimise sum over points of (w_e(R(alpha) p + t) - h_t(p))^2.  The translation absorbs the
    offset between the target centre vertex and the point that corresponds to the exemplar centre
    (vertices of re-triangulated copies never sit at exactly corresponding places)."""
    T = pts.shape[0]
    a = alphas.astype(np.float64).copy()
    tu = np.zeros(T) if start_translation is None else start_translation[:, 0].astype(np.float64).copy()
    tv = np.zeros(T) if start_translation is None else start_translation[:, 1].astype(np.float64).copy()
    u, v = pts[:, :, 0], pts[:, :, 1]

    def cost_of(a, tu, tv):
        qu, qv = _map_points(u, v, a[:, None], tu[:, None], tv[:, None])
        val, gx, gy = raster.sample_gradient(qu, qv)
        r = val - heights
        ok = np.isfinite(r) & valid
        cnt = ok.sum(axis=1)
        if offset:  # height offset eliminated in closed form (variable projection)
            r = r - (np.where(ok, r, 0.0).sum(axis=1) / np.maximum(cnt, 1))[:, None]
        cost = np.where(cnt > 0, np.where(ok, r * r, 0.0).sum(axis=1) / np.maximum(cnt, 1), np.inf)
        return cost, r, ok, gx, gy

    cost, r, ok, gx, gy = cost_of(a, tu, tv)
    for _ in range(iterations):
        ca, sa = np.cos(a)[:, None], np.sin(a)[:, None]
        J = np.stack([gx * (-sa * u - ca * v) + gy * (ca * u - sa * v), gx, gy], axis=2)  # (T, P, 3)
        use = ok & np.all(np.isfinite(J), axis=2)
        Jz = np.where(use[:, :, None], J, 0.0)
        if offset:  # the offset's column projected out: J minus its mean over the used points
            mean_j = Jz.sum(axis=1) / np.maximum(use.sum(axis=1), 1)[:, None]
            Jz = np.where(use[:, :, None], Jz - mean_j[:, None, :], 0.0)
        rz = np.where(use, r, 0.0)
        JJ = np.einsum("tpi,tpj->tij", Jz, Jz)
        Jr = np.einsum("tpi,tp->ti", Jz, rz)
        diag = np.einsum("tii->ti", JJ)
        A = JJ + damping * (diag[:, :, None] * np.eye(3)) + 1e-18 * np.eye(3)
        step = -np.linalg.solve(A, Jr[:, :, None])[:, :, 0]
        step = np.where(np.isfinite(step), step, 0.0)
        na, ntu, ntv = a + step[:, 0], tu + step[:, 1], tv + step[:, 2]
        # keep the translation inside half the region (a guard against run-away steps)
        shift = np.hypot(ntu, ntv)
        too_far = shift > raster.limit
        new_cost, nr, nok, ngx, ngy = cost_of(na, ntu, ntv)
        better = (new_cost <= cost) & ~too_far
        a = np.where(better, na, a)
        tu = np.where(better, ntu, tu)
        tv = np.where(better, ntv, tv)
        cost = np.where(better, new_cost, cost)
        b2 = better[:, None]
        r, ok, gx, gy = np.where(b2, nr, r), np.where(b2, nok, ok), np.where(b2, ngx, gx), np.where(b2, ngy, gy)
    return a, np.stack([tu, tv], axis=1), cost


# --------------------------------------------------------------------------- the plan
@dataclass
class PropagationPlan:
    """Everything that does not depend on the propagated values (reuse it for several attributes).

    Per target t: centre, alpha (radians), translation (2,) in the exemplar's (u, v) plane, cost
    (mean squared detrended height difference), frame (origin, axes).  Per affected target vertex (all
    targets concatenated): vertex id, owner target, falloff weight, exemplar corners (local ids into
    exemplar.vertices) and barycentric weights, hit (inside the exemplar footprint).
    """
    exemplar: ExemplarRegion
    exemplar_axes: np.ndarray
    exemplar_uvw: np.ndarray
    centres: np.ndarray
    alphas: np.ndarray
    costs: np.ndarray
    origins: np.ndarray
    axes: np.ndarray
    vertices: np.ndarray
    owner: np.ndarray
    weights: np.ndarray
    corners: np.ndarray
    bary: np.ndarray
    hit: np.ndarray
    n_vertices: int
    timings: dict = field(default_factory=dict)
    translations: np.ndarray = None

    def target_vertices(self, t) -> np.ndarray:
        return self.vertices[self.owner == t]


def plan_propagation(space, exemplar, targets, blend_band=0.2, coarse_step=1.0, max_points=256,
                     refine=True, candidates=4, uniform_starts=8, adjacency=None,
                     frame="region", align_margin=0.75, height_model="offset") -> PropagationPlan:
    """Align every target region with the exemplar and locate its vertices on the exemplar patch.

    exemplar: an ExemplarRegion or a centre vertex id (radius eps); targets: centre vertex ids (for
    example ``similar_regions(...).centres``).  Target regions are the vertices within the exemplar
    radius of the target centre, edge-connected to it inside that ball.  ``frame``: "region"
    (default: each centre's frame transported onto its region's mean normal, module docstring) or
    "vertex" (the centre vertex's own frame); ``align_margin``: how much wider than the exemplar
    region the exemplar height field used by the fine alignment is (0: the region itself), also
    the largest translation accepted (at least half the radius); ``height_model``: "offset"
    (default, rigid motion plus a height offset) or "plane" (each side's least-squares plane
    removed first).  ``frame="vertex", align_margin=0, height_model="plane"`` is the earlier
    behaviour.
    """
    import time

    t0 = time.perf_counter()
    V = np.asarray(space.vertices, dtype=np.float64)
    n = V.shape[0]
    F = np.asarray(space.faces, dtype=np.int64)
    if not isinstance(exemplar, ExemplarRegion):
        exemplar = exemplar_region(space, exemplar, adjacency=adjacency)
    targets = np.asarray(targets, dtype=np.int64).ravel()
    if targets.shape[0] and (targets.min() < 0 or targets.max() >= n):
        raise PropagationError(f"target centre out of range (mesh has {n} vertices)")
    if frame not in ("region", "vertex"):
        raise PropagationError(f"unknown frame {frame!r} (use 'region' or 'vertex')")
    if height_model not in ("offset", "plane"):
        raise PropagationError(f"unknown height_model {height_model!r} (use 'offset' or 'plane')")
    if not align_margin >= 0:
        raise PropagationError(f"align_margin must be >= 0, got {align_margin!r}")
    R = exemplar.radius
    e_origin, e_axes = local_frame(space, exemplar.centre)
    if frame == "region":
        vector_areas = vertex_vector_areas(V, F)
        e_axes = transport_frames(e_axes[None], region_normals(
            vector_areas, exemplar.vertices, np.zeros(exemplar.vertices.shape[0], np.int64), 1))[0]
    e_uvw = local_coordinates(V[exemplar.vertices], e_origin, e_axes)
    local_id = -np.ones(n, dtype=np.int64)
    local_id[exemplar.vertices] = np.arange(exemplar.vertices.shape[0])
    locator = PatchLocator(e_uvw[:, :2], local_id[exemplar.faces])
    T = targets.shape[0]
    timings = {}
    if T == 0:
        empty_i = np.zeros(0, dtype=np.int64)
        return PropagationPlan(exemplar, e_axes, e_uvw, targets, np.zeros(0), np.zeros(0),
                               np.zeros((0, 3)), np.zeros((0, 3, 3)), empty_i, empty_i, np.zeros(0),
                               np.zeros((0, 3), dtype=np.int64), np.zeros((0, 3)),
                               np.zeros(0, dtype=bool), n, timings, np.zeros((0, 2)))
    # target regions: ball of radius R, connected to the centre; the exemplar keeps its own values
    in_exemplar = np.zeros(n, dtype=bool)
    in_exemplar[exemplar.vertices] = True
    balls = _balls(V, V[targets], R)
    if adjacency is None:
        parts = _region_parts(F, n, balls, targets)
    else:
        parts = [_connected_part(adjacency, b, c) for b, c in zip(balls, targets)]
    whole = parts
    parts = [p[~in_exemplar[p]] for p in parts]
    counts = np.array([p.shape[0] for p in parts])
    verts = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
    owner = np.repeat(np.arange(T), counts)
    timings["regions_s"] = time.perf_counter() - t0
    # frames and target-local coordinates
    origins = V[targets]
    axes = np.stack([np.asarray(space.tangent_u, dtype=np.float64)[targets],
                     np.asarray(space.tangent_v, dtype=np.float64)[targets],
                     np.asarray(space.normals, dtype=np.float64)[targets]], axis=1)  # (T, 3, 3)
    if frame == "region":
        sizes = np.array([p.shape[0] for p in whole])
        axes = transport_frames(axes, region_normals(vector_areas, np.concatenate(whole),
                                                     np.repeat(np.arange(T), sizes), T))
    uvw = np.einsum("mij,mj->mi", axes[owner], V[verts] - origins[owner])
    # rotation search: coarse on the centres' heightmaps (cast on demand), fine on the region heights
    t1 = time.perf_counter()
    pair = np.asarray(space.heightmaps_at(np.concatenate([[exemplar.centre], targets])), dtype=np.float64)
    G = pair.shape[-1]
    cc = (np.arange(G) + 0.5) / G * 2 - 1
    gu, gv = np.meshgrid(cc, cc)
    pair = _plane_residual(np.broadcast_to(gu, pair.shape), np.broadcast_to(gv, pair.shape), pair,
                           np.isfinite(pair))
    _, coarse_cost, coarse_angles = coarse_rotation(pair[0], pair[1:], step_degrees=coarse_step)
    starts = _coarse_candidates(coarse_cost, coarse_angles, candidates)  # (T, M)
    if uniform_starts:
        # the heightmap comparison can miss the right basin when the centre vertices sit at
        # different places of the feature: also start the rigid refinement from evenly spread angles
        spread = np.deg2rad(np.arange(uniform_starts) * 360.0 / uniform_starts)
        starts = np.concatenate([starts, np.broadcast_to(spread, (T, uniform_starts))], axis=1)
    M = starts.shape[1]
    # the exemplar's shape for the alignment: its heights (detrended by the region's plane for the
    # "plane" model) over a ball (1 + align_margin) R wide, so that target points shifted by the
    # translation still find exemplar surface under them (values are still read from the region)
    plane = _plane_fit(e_uvw[:, 0], e_uvw[:, 1], e_uvw[:, 2])
    if align_margin > 0:
        wide = exemplar_region(space, exemplar.centre, radius=(1.0 + align_margin) * R,
                               adjacency=adjacency)
        w_uvw = local_coordinates(V[wide.vertices], e_origin, e_axes)
        wide_id = -np.ones(n, dtype=np.int64)
        wide_id[wide.vertices] = np.arange(wide.vertices.shape[0])
        w_locator = PatchLocator(w_uvw[:, :2], wide_id[wide.faces])
    else:
        w_uvw, w_locator = e_uvw, locator
    offset = height_model == "offset"
    if offset:
        w_heights = w_uvw[:, 2]
    else:
        w_heights = w_uvw[:, 2] - (plane[0] + plane[1] * w_uvw[:, 0] + plane[2] * w_uvw[:, 1])
    raster = _HeightRaster(w_locator, w_heights, (1.0 + align_margin) * R,
                           resolution=int(round(96 * (1.0 + align_margin))),
                           limit=max(0.5, align_margin) * R)
    # stage 1: every target x every start at once (rows t * M + m) on a sparse point subsample
    few, fvalid = _target_samples(uvw, owner, T, min(64, max_points))
    fheights = (np.where(fvalid, few[:, :, 2], np.nan) if offset
                else _plane_residual(few[:, :, 0], few[:, :, 1], few[:, :, 2], fvalid))
    pts_m, valid_m, heights_m = (np.repeat(x, M, axis=0) for x in (few, fvalid, fheights))
    alphas, costs = _rotation_scan(raster, pts_m, heights_m, valid_m, starts.ravel(),
                                   np.deg2rad(3 * coarse_step), np.deg2rad(coarse_step), offset=offset)
    translations = np.zeros((T * M, 2))
    if refine:
        alphas, translations, costs = _rigid_refine(raster, pts_m, heights_m, valid_m, alphas, iterations=6,
                                                    offset=offset)
    pick = np.arange(T) * M + np.argmin(costs.reshape(T, M), axis=1)
    alphas, translations, costs = alphas[pick], translations[pick], costs[pick]
    # stage 2: polish the winner of each target on up to max_points vertices
    pts, pvalid = _target_samples(uvw, owner, T, max_points)
    heights = (np.where(pvalid, pts[:, :, 2], np.nan) if offset
               else _plane_residual(pts[:, :, 0], pts[:, :, 1], pts[:, :, 2], pvalid))
    if refine:
        alphas, translations, costs = _rigid_refine(raster, pts, heights, pvalid, alphas, iterations=8,
                                                    start_translation=translations, offset=offset)
    else:
        alphas, costs = _rotation_scan(raster, pts, heights, pvalid, alphas, np.deg2rad(coarse_step),
                                       np.deg2rad(0.05), offset=offset)
    timings["rotation_s"] = time.perf_counter() - t1
    # map every target vertex into the exemplar plane and locate it on the exemplar triangles
    t2 = time.perf_counter()
    mu, mv = _map_points(uvw[:, 0], uvw[:, 1], alphas[owner], translations[owner, 0], translations[owner, 1])
    mapped = np.stack([mu, mv], axis=1)
    corners, bary, hit = locator.weights(mapped)
    dist = np.linalg.norm(V[verts] - origins[owner], axis=1)
    weights = falloff_weight(dist, R, blend_band)
    timings["locate_s"] = time.perf_counter() - t2
    timings["plan_s"] = time.perf_counter() - t0
    return PropagationPlan(exemplar, e_axes, e_uvw, targets, alphas, costs, origins, axes, verts,
                           owner, weights, corners, bary, hit, n, timings, translations)


def propagate_attribute(space, exemplar, targets, values, plan=None, kind="scalar", base=None,
                        blend=True, **plan_options):
    """Carry a per-vertex attribute from the exemplar region to every target region (thesis 4.1).

    values: (N,) or (N, C) per cleaned-mesh vertex; only the exemplar region's rows are read.
    kind "scalar": components are interpolated as they are (UVs, colours, weights);
    kind "vector": (N, 3) world vectors (displacements) are expressed in the exemplar frame
    (u, v, w), interpolated, rotated by -alpha into each target frame and back to world axes.
    base: the values the targets blend with (default ``values``; for a displacement field that is 0
    outside the exemplar).  blend False assigns the propagated value (weight 1) in the whole region.
    Where target regions overlap, the region whose falloff weight is larger wins.  The exemplar
    region keeps its own values.  Returns (N, C) (or (N,)) float64 and the plan.
    """
    if plan is None:
        plan = plan_propagation(space, exemplar, targets, **plan_options)
    vals = np.asarray(values, dtype=np.float64)
    squeeze = vals.ndim == 1
    if squeeze:
        vals = vals[:, None]
    if vals.shape[0] != plan.n_vertices:
        raise PropagationError(f"values have {vals.shape[0]} rows, the mesh has {plan.n_vertices} vertices")
    ex = vals[plan.exemplar.vertices]
    if kind == "vector":
        if vals.shape[1] != 3:
            raise PropagationError("vector attributes must be (N, 3)")
        ex = ex @ plan.exemplar_axes.T  # world -> exemplar (u, v, w)
    elif kind != "scalar":
        raise PropagationError(f"unknown attribute kind {kind!r} (use 'scalar' or 'vector')")
    prop = np.einsum("mk,mkc->mc", plan.bary, ex[plan.corners])
    if kind == "vector":
        ca = np.cos(plan.alphas)[plan.owner]
        sa = np.sin(plan.alphas)[plan.owner]
        du = ca * prop[:, 0] + sa * prop[:, 1]  # R(-alpha) applied to (du', dv')
        dv = -sa * prop[:, 0] + ca * prop[:, 1]
        local = np.stack([du, dv, prop[:, 2]], axis=1)
        prop = np.einsum("mi,mij->mj", local, plan.axes[plan.owner])  # target local -> world
    out = vals.copy() if base is None else np.array(base, dtype=np.float64).reshape(vals.shape)
    if plan.vertices.shape[0]:
        w = plan.weights if blend else np.ones_like(plan.weights)
        # one value per vertex: the covering region with the largest weight
        order = np.lexsort((-w, plan.vertices))
        first = np.ones(order.shape[0], dtype=bool)
        first[1:] = plan.vertices[order][1:] != plan.vertices[order][:-1]
        sel = order[first]
        vid = plan.vertices[sel]
        ws = w[sel][:, None]
        if blend:
            out[vid] = ws * prop[sel] + (1.0 - ws) * out[vid]
        else:
            out[vid] = prop[sel]
    return (out[:, 0] if squeeze else out), plan
