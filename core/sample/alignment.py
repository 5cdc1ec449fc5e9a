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
   compared with the target region vertices' heights: a scan of +-1 coarse step around each start
   and the start's angle tried with the translation that matches the two features' centroids
   (``feature_centroids``; the cheaper of the two goes on), then a damped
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
    grid or when a neighbour with non-zero weight is NaN (exact cell centres reproduce the grid).
    Each cell's four corners (NaN read as 0, and which of them are NaN) come from one table
    lookup per point (the same values, bit for bit, as four 2-D gathers; 25 % less time)."""
    G0, G1 = grid.shape
    tol = 1e-9
    inside = (x >= -tol) & (y >= -tol) & (x <= G1 - 1 + tol) & (y <= G0 - 1 + tol)
    xc = np.clip(x, 0, G1 - 1)
    yc = np.clip(y, 0, G0 - 1)
    x0 = np.minimum(xc.astype(np.int64), G1 - 2)  # xc >= 0: truncation is the floor
    y0 = np.minimum(yc.astype(np.int64), G0 - 2)
    fx = xc - x0
    fy = yc - y0
    finite = np.isfinite(grid)
    g = np.where(finite, grid, 0.0)
    nan = ~finite
    corners = lambda a: np.stack([a[:-1, :-1], a[:-1, 1:], a[1:, :-1], a[1:, 1:]], axis=-1).reshape(-1, 4)
    cell = y0 * (G1 - 1) + x0
    values = np.take(corners(g), cell, axis=0)
    missing = np.take(corners(nan), cell, axis=0)
    gx, gy = 1 - fx, 1 - fy
    out = np.zeros(np.broadcast(x, y).shape)
    bad = ~inside
    for k, w in enumerate((gx * gy, fx * gy, gx * fy, fx * fy)):
        used = w > 1e-12
        bad |= used & missing[..., k]
        out += np.where(used, w * values[..., k], 0.0)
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
        w, hit = locator.interpolate(heights, pts, nearest=False)  # misses are NaN here
        w = np.where(hit, w, np.nan)
        self.grid = w.reshape(resolution, resolution)
        # the bilinear patch of every cell, (c0, c1, c2, c3) with value c0 + c1 fx + c2 fy
        # + c3 fx fy, on the grid padded with one ring of NaN cells: a point off the raster lands
        # on a NaN cell, so lookups need no inside test
        g = np.full((resolution + 2, resolution + 2), np.nan)
        g[1:-1, 1:-1] = self.grid
        v00, v01, v10, v11 = g[:-1, :-1], g[:-1, 1:], g[1:, :-1], g[1:, 1:]
        table = np.stack([v00, v01 - v00, v10 - v00, v11 - v10 - v01 + v00], axis=-1).reshape(-1, 4)
        # a cell with a missing sample: NaN value, zero slopes (its value is NaN either way, and
        # its gradient comes out 0 instead of NaN, so the Jacobian needs no masking)
        table[np.isnan(table).any(axis=1)] = [np.nan, 0.0, 0.0, 0.0]
        self.table = table
        # the same in single precision, for lookups at float32 points (the multi-start stage)
        self.table32 = self.table.astype(np.float32)
        self._rows32 = self.table32.view(np.complex128).ravel()

    def sample_moved(self, ca, sa, tu, tv, u, v, gradient=True):
        """The raster at the points (u, v) moved by the rotation (cos, sin) = (ca, sa) and the
        translation (tu, tv) (per-row parameters broadcast against the points): value, and with
        ``gradient`` its (u, v) derivatives and the rotated points (ru, rv) (what the Jacobian of
        the rigid motion needs).  Bilinear on the cell's four samples, NaN where one of them is
        missing or the point is off the raster (the samples are the cell centres; the gradient is
        0 there).  Float32
        inputs (all of them) are sampled in float32 on ``table32``."""
        table = self.table32 if u.dtype == np.float32 else self.table
        n = self.res
        s = n / (2 * self.radius)
        ru = ca * u
        ru -= sa * v
        rv = sa * u
        rv += ca * v
        # continuous index on the padded grid (+1 cell); fmax / fmin send NaN to a padding cell
        x = ru * s
        x += (tu + self.radius) * s + 0.5
        np.fmax(x, 0.0, out=x)
        np.fmin(x, n + 0.5, out=x)
        y = rv * s
        y += (tv + self.radius) * s + 0.5
        np.fmax(y, 0.0, out=y)
        np.fmin(y, n + 0.5, out=y)
        # x, y >= 0: the integer parts are the cells, kept in floating point (exact in float32
        # too: below 2^24) so that no pass mixes integers and floats
        x0 = np.trunc(x)
        fx = np.subtract(x, x0, out=x)
        y0 = np.trunc(y)
        fy = np.subtract(y, y0, out=y)
        y0 *= n + 1
        y0 += x0
        cell = y0.astype(np.intp)
        if table is self.table32:  # a row of four float32 is one complex128: a 1-D gather
            c = self._rows32[cell].view(np.float32).reshape(cell.shape + (4,))
        else:
            c = np.take(table, cell, axis=0)
        c0, c1, c2, c3 = c[..., 0], c[..., 1], c[..., 2], c[..., 3]
        dy = c3 * fx
        dy += c2
        val = c1 * fx
        val += c0
        val += dy * fy
        if not gradient:
            return val
        gx = c3 * fy
        gx += c1
        gx *= s
        dy *= s
        return val, gx, dy, ru, rv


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


def feature_centroids(u, v, w, valid):
    """The (u, v) centroid of each row's feature: its points weighted by the squared deviation of
    their heights from the row's least-squares plane (batched over the first axis, valid entries
    only; (R, 2), the origin for a row without deviation: a plane, up to rounding).  The fine
    search's translation starts (``centroid_translations``)."""
    d = _plane_residual(u, v, w, valid)
    wt = np.where(valid, d * d, 0.0)
    axes = tuple(range(1, u.ndim))
    total = wt.sum(axis=axes)
    wz = np.where(valid, w, 0.0)
    count = np.maximum(valid.sum(axis=axes), 1)
    spread = (wz * wz).sum(axis=axes) - wz.sum(axis=axes) ** 2 / count  # the heights' own variance
    total = np.where(total > 1e-16 * spread, total, 0.0)
    cu = np.where(valid, u, 0.0)
    cv = np.where(valid, v, 0.0)
    safe = np.where(total > 0, total, 1.0)
    c = np.stack([(wt * cu).sum(axis=axes) / safe, (wt * cv).sum(axis=axes) / safe], axis=-1)
    return np.where((total > 0)[:, None], c, 0.0)


def centroid_translations(exemplar_centroid, target_centroids, alphas, limit):
    """The translation t that takes each target feature's centroid onto the exemplar's under the
    rotation alpha (f_t(p) ~ f_e(R(alpha) p + t), so t = c_e - R(alpha) c_t), shortened to at
    most ``limit``: (..., 2) for alphas (...) and target_centroids (..., 2) broadcast together."""
    ca, sa = np.cos(alphas), np.sin(alphas)
    cu, cv = target_centroids[..., 0], target_centroids[..., 1]
    tu = exemplar_centroid[0] - (ca * cu - sa * cv)
    tv = exemplar_centroid[1] - (sa * cu + ca * cv)
    norm = np.hypot(tu, tv)
    scale = np.where(norm > limit, limit / np.maximum(norm, 1e-300), 1.0)
    return np.stack([tu * scale, tv * scale], axis=-1)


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


# rows per block of the fine search: its temporaries stay near 64 KB (in cache, and below the
# allocator's mmap threshold: full-size temporaries cost a page fault per 4 KB on every pass)
_BLOCK_POINTS = 8192


def _blocks(rows, points):
    step = max(1, _BLOCK_POINTS // max(points, 1))
    return [slice(i, min(i + step, rows)) for i in range(0, rows, step)]


def _rotation_scan(raster, pts, heights, valid, centre_angles, half_width, step, offset=False,
                   centroids=None, dtype=np.float64):
    """Brute-force rotation only, around centre_angles (vectorised over targets x angles x points,
    in blocks of rows).  ``centroids`` = (exemplar centroid (2,), row centroids (T, 2)): each
    angle is tried with the translation that matches the centroids under it
    (``centroid_translations``) instead of none; then the chosen angle's translation is returned
    as a third value.  ``dtype`` float32 samples the raster and sums the residuals in single
    precision (a start search: the winner is polished in float64)."""
    T, P = pts.shape[0], pts.shape[1]
    offsets = np.arange(-half_width, half_width + 0.5 * step, step)
    ang = centre_angles[:, None] + offsets[None, :]  # (T, A)
    A = ang.shape[1]
    h = np.where(valid, heights, np.nan).astype(dtype)
    u = np.ascontiguousarray(pts[:, :, 0], dtype=dtype)
    v = np.ascontiguousarray(pts[:, :, 1], dtype=dtype)
    ca, sa = np.cos(ang).astype(dtype), np.sin(ang).astype(dtype)
    if centroids is None:
        moves = np.zeros((T, A, 2))
    else:
        moves = centroid_translations(centroids[0], centroids[1][:, None, :], ang, raster.limit)
    mu = np.ascontiguousarray(moves[:, :, 0], dtype=dtype)
    mv = np.ascontiguousarray(moves[:, :, 1], dtype=dtype)
    cost = np.empty((T, A))
    for b in _blocks(T, A * P):
        val = raster.sample_moved(ca[b, :, None], sa[b, :, None], mu[b, :, None],
                                  mv[b, :, None], u[b, None, :], v[b, None, :], gradient=False)
        val -= h[b, None, :]
        bad = np.isnan(val)
        cnt = P - np.count_nonzero(bad, axis=2)
        np.copyto(val, 0.0, where=bad)
        ss = np.einsum("tap,tap->ta", val, val)
        if offset:  # the best height offset between the two, in closed form (its mean)
            sm = val.sum(axis=2)
            ss -= sm * sm / np.maximum(cnt, 1)
        cost[b] = np.where(cnt > 0, ss / np.maximum(cnt, 1), np.inf)
    best = np.argmin(cost, axis=1)
    rows = np.arange(T)
    found = np.isfinite(cost[rows, best])
    alphas = np.where(found, ang[rows, best], centre_angles)
    if centroids is None:
        return alphas, cost[rows, best]
    return alphas, cost[rows, best], np.where(found[:, None], moves[rows, best], 0.0)


def _rigid_refine(raster, pts, heights, valid, alphas, iterations=12, damping=1e-3,
                       start_translation=None, offset=False, dtype=np.float64):
    """Gauss-Newton (Levenberg damped) on (alpha, t_u, t_v) per target, all targets at once:
    minimise sum over points of (w_e(R(alpha) p + t) - h_t(p))^2.  The translation absorbs the
    offset between the target centre vertex and the point that corresponds to the exemplar centre
    (vertices of re-triangulated copies never sit at exactly corresponding places).

    A step is kept when it does not raise the cost and keeps the translation within
    ``raster.limit``.  A target whose step was refused would compute the same step again (nothing
    changed), so it leaves the loop; the others are evaluated in blocks of rows, and the normal
    equations of a block come from one batched product of (J, r) with itself.  ``dtype``
    float32 samples the raster and forms (J, r) and their products in single precision (a start
    search: the parameters, the steps and the cost comparisons stay float64; the winner is
    polished in float64)."""
    T, P = pts.shape[0], pts.shape[1]
    a = alphas.astype(np.float64).copy()
    tu = np.zeros(T) if start_translation is None else start_translation[:, 0].astype(np.float64).copy()
    tv = np.zeros(T) if start_translation is None else start_translation[:, 1].astype(np.float64).copy()
    # a point without a target height is moved far off the raster (at least one of its rotated
    # coordinates clamps to the NaN border): its raster value is NaN and its gradient 0, so its
    # Jacobian entries need no masking
    used = valid & np.isfinite(heights)
    u = np.where(used, pts[:, :, 0], 1e3 * raster.radius).astype(dtype)
    v = np.where(used, pts[:, :, 1], 0.0).astype(dtype)
    h = np.where(used, heights, np.nan).astype(dtype)

    def evaluate(rows, a, tu, tv):
        """cost (R,), normal matrix (R, 3, 3) and gradient J^T r (R, 3) at the given parameters."""
        R = rows.shape[0]
        cost, JJ, Jr = np.empty(R), np.empty((R, 3, 3)), np.empty((R, 3))
        ca, sa = np.cos(a).astype(dtype), np.sin(a).astype(dtype)
        tu, tv = tu.astype(dtype), tv.astype(dtype)
        for b in _blocks(R, P):
            r = rows[b]
            val, gx, gy, ru, rv = raster.sample_moved(ca[b, None], sa[b, None], tu[b, None],
                                                      tv[b, None], u[r], v[r])
            val -= h[r]
            bad = np.isnan(val)
            cnt = P - np.count_nonzero(bad, axis=1)
            den = np.maximum(cnt, 1)
            np.copyto(val, 0.0, where=bad)
            if offset:  # height offset eliminated in closed form (variable projection)
                val -= (val.sum(axis=1) / den).astype(dtype)[:, None]
                np.copyto(val, 0.0, where=bad)
            B = np.empty((val.shape[0], 4, P), dtype=dtype)
            np.multiply(gy, ru, out=B[:, 0])
            rv *= gx
            B[:, 0] -= rv
            B[:, 1] = gx
            B[:, 2] = gy
            B[:, 3] = val
            # (gx, gy are 0 where val is NaN, see ``used``: no Jacobian entry to mask)
            G = np.matmul(B, B.transpose(0, 2, 1))
            jj, jr = G[:, :3, :3], G[:, :3, 3]
            if offset:  # the offset's column projected out: J minus its mean over the used points
                sj = B[:, :3].sum(axis=2)
                jj = jj - sj[:, :, None] * sj[:, None, :] / den[:, None, None]
                jr = jr - sj * (val.sum(axis=1) / den)[:, None]
            JJ[b], Jr[b] = jj, jr
            cost[b] = np.where(cnt > 0, G[:, 3, 3] / den, np.inf)
        return cost, JJ, Jr

    rows = np.arange(T)
    cost, JJ, Jr = evaluate(rows, a, tu, tv)
    for _ in range(iterations):
        if not rows.shape[0]:
            break
        # rows whose last step was rejected would repeat it: they are done (frozen)
        jj, jr = JJ[rows], Jr[rows]
        diag = np.einsum("tii->ti", jj)
        A = jj + damping * (diag[:, :, None] * np.eye(3)) + 1e-18 * np.eye(3)
        step = -np.linalg.solve(A, jr[:, :, None])[:, :, 0]
        step = np.where(np.isfinite(step), step, 0.0)
        na, ntu, ntv = a[rows] + step[:, 0], tu[rows] + step[:, 1], tv[rows] + step[:, 2]
        near = np.hypot(ntu, ntv) <= raster.limit
        rows, na, ntu, ntv = rows[near], na[near], ntu[near], ntv[near]
        new_cost, nJJ, nJr = evaluate(rows, na, ntu, ntv)
        better = new_cost <= cost[rows]
        rows = rows[better]
        a[rows], tu[rows], tv[rows], cost[rows] = na[better], ntu[better], ntv[better], new_cost[better]
        JJ[rows], Jr[rows] = nJJ[better], nJr[better]
    return a, np.stack([tu, tv], axis=1), cost
