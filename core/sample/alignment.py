"""The rotation (and offset) aligning each target region with the exemplar (thesis 4.1,
"Propagating Mesh Processing").  Because the descriptor is rotation invariant the target frame is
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

Convention: the target's height field satisfies f_t(u, v) ~ f_e(R(alpha) (u, v) + t), so a target
vertex with target-frame coordinates (u, v, w) corresponds to the exemplar point R(alpha) (u, v) + t.
"""
from __future__ import annotations

import numpy as np

__all__ = ["rotated_heightmaps", "coarse_rotation"]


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
        x0 = np.minimum(np.maximum(np.floor(x).astype(np.int64), 0), n - 2)
        y0 = np.minimum(np.maximum(np.floor(y).astype(np.int64), 0), n - 2)
        fx = np.minimum(np.maximum(x - x0, 0.0), 1.0)
        fy = np.minimum(np.maximum(y - y0, 0.0), 1.0)
        flat = g.reshape(-1)  # the four cells by flat index (one gather each, not a 2-D one)
        i00 = y0 * n + x0
        v00 = flat[i00]
        v01 = flat[i00 + 1]
        v10 = flat[i00 + n]
        v11 = flat[i00 + (n + 1)]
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
