"""Ray-cast heightmaps (thesis 4.1) against analytic surfaces."""
import numpy as np
import pytest
import trimesh

from core.sample.heightmap import (EmbreeIntersector, cell_coordinates, disc_mask, heightmaps)


def grid_mesh(n, half, height=lambda x, y: 0 * x):
    """(n+1)^2-vertex height field z = height(x, y) on [-half, half]^2, split into triangles."""
    g = np.linspace(-half, half, n + 1)
    x, y = np.meshgrid(g, g)
    v = np.column_stack([x.ravel(), y.ravel(), height(x, y).ravel()])
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a = (i * (n + 1) + j).ravel()
    b, c, d = a + 1, a + n + 1, a + n + 2
    f = np.vstack([np.column_stack([a, b, d]), np.column_stack([a, d, c])])
    return v, f


def frame(normal, angle=0.0):
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    u = a - a.dot(n) * n
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    u, v = np.cos(angle) * u + np.sin(angle) * v, -np.sin(angle) * u + np.cos(angle) * v
    return n, u, v


def cell_points(c, u, v, eps, grid=16):
    k = cell_coordinates(grid) * eps
    jj, ii = np.meshgrid(k, k)  # column j -> u, row i -> v
    return c + jj[..., None] * u + ii[..., None] * v


def test_plane_through_centre_gives_zero_heights():
    v, f = grid_mesh(40, 1.0)
    n, u, w = frame([0, 0, 1], 0.4)
    c = np.array([0.123, -0.05, 0.0])  # on the plane: the cell centres lie on the surface
    for side in (1.0, -1.0):
        h = heightmaps(v, f, c[None], n[None], u[None], w[None], eps=0.2, side=[side])[0]
        mask = disc_mask(16)
        assert np.all(np.isnan(h[~mask]))
        assert np.all(np.isfinite(h[mask]))
        assert np.abs(h[mask]).max() < 1e-6


@pytest.mark.parametrize("side", [1.0, -1.0])
@pytest.mark.parametrize("tilt", [0.3, -0.7])
def test_tilted_frame_over_plane(tilt, side):
    v, f = grid_mesh(20, 2.0)
    n, u, w = frame([np.sin(tilt), 0.2, np.cos(tilt)], 1.1)
    c = np.array([0.1, 0.2, 0.05])
    eps = 0.3
    h = heightmaps(v, f, c[None], n[None], u[None], w[None], eps=eps, side=[side])[0]
    p = cell_points(c, u, w, eps)
    expected = -p[..., 2] / n[2]  # p + t n hits z = 0
    mask = disc_mask(16)
    inrange = mask & (np.abs(expected) <= eps)
    assert inrange.sum() > 100
    assert np.allclose(h[inrange], expected[inrange], atol=1e-5 * eps)
    assert np.all(np.isnan(h[mask & (np.abs(expected) > eps * 1.001)]))


def test_paraboloid_heights():
    k = 1.5
    v, f = grid_mesh(400, 0.5, lambda x, y: k * (x * x + y * y))
    eps = 0.2
    h = heightmaps(v, f, np.zeros((1, 3)), np.array([[0, 0, 1.0]]), np.array([[1.0, 0, 0]]),
                   np.array([[0, 1.0, 0]]), eps=eps)[0]
    kk = cell_coordinates(16) * eps
    uu, vv = np.meshgrid(kk, kk)
    expected = k * (uu ** 2 + vv ** 2)
    mask = disc_mask(16)
    # linear interpolation error of the triangulation <= k * h^2 / 2 with h the grid step
    step = 1.0 / 400
    assert np.abs(h[mask] - expected[mask]).max() <= k * step ** 2 / 2 * 2 + 1e-7
    # row i = v, column j = u: an asymmetric surface checks the axes
    v2, f2 = grid_mesh(200, 0.5, lambda x, y: 0.5 * x + 0.1 * y)
    h2 = heightmaps(v2, f2, np.zeros((1, 3)), np.array([[0, 0, 1.0]]),
                    np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]), eps=eps)[0]
    assert np.allclose(h2[mask], (0.5 * uu + 0.1 * vv)[mask], atol=1e-5)


def test_misses_are_nan_not_zero():
    v, f = grid_mesh(10, 0.05)  # a small patch: most of the disc of radius 0.2 misses it
    h = heightmaps(v, f, np.zeros((1, 3)), np.array([[0, 0, 1.0]]), np.array([[1.0, 0, 0]]),
                   np.array([[0, 1.0, 0]]), eps=0.2)[0]
    p = cell_points(np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), 0.2)
    over = np.all(np.abs(p[..., :2]) < 0.05 - 1e-9, axis=-1)
    mask = disc_mask(16)
    assert np.all(np.isnan(h[mask & ~over]))
    assert np.all(h[over] == pytest.approx(0.0, abs=1e-7))
    # a plane farther than the range (eps) is a miss too
    vf, ff = grid_mesh(4, 1.0, lambda x, y: 0 * x + 0.25)
    far = heightmaps(vf, ff, np.zeros((1, 3)), np.array([[0, 0, 1.0]]), np.array([[1.0, 0, 0]]),
                     np.array([[0, 1.0, 0]]), eps=0.2)[0]
    assert np.all(np.isnan(far))
    near = heightmaps(vf, ff, np.zeros((1, 3)), np.array([[0, 0, 1.0]]), np.array([[1.0, 0, 0]]),
                      np.array([[0, 1.0, 0]]), eps=0.3)[0]
    assert np.allclose(near[mask], 0.25, atol=1e-6)


@pytest.mark.parametrize("side", [1.0, -1.0])
@pytest.mark.parametrize("above,below", [(0.3, -0.1), (0.1, -0.3), (0.05, -0.05001)])
def test_closest_of_two_sheets(above, below, side):
    va, fa = grid_mesh(4, 1.0, lambda x, y: 0 * x + above)
    vb, fb = grid_mesh(4, 1.0, lambda x, y: 0 * x + below)
    v = np.vstack([va, vb])
    f = np.vstack([fa, fb + len(va)])
    h = heightmaps(v, f, np.zeros((1, 3)), np.array([[0, 0, 1.0]]), np.array([[1.0, 0, 0]]),
                   np.array([[0, 1.0, 0]]), eps=0.5, side=[side])[0]
    expected = above if abs(above) <= abs(below) else below
    assert np.allclose(h[disc_mask(16)], expected, atol=1e-6)


def test_embree_intersector_is_required_and_reused():
    v, f = grid_mesh(10, 1.0)
    mesh = trimesh.Trimesh(v, f, process=False)
    from trimesh.ray.ray_pyembree import RayMeshIntersector
    from trimesh.ray.ray_triangle import RayMeshIntersector as PurePython

    args = (v, f, np.array([[0, 0, 0.05]]), np.array([[0, 0, 1.0]]), np.array([[1.0, 0, 0]]),
            np.array([[0, 1.0, 0]]))
    h1 = heightmaps(*args, eps=0.2, intersector=RayMeshIntersector(mesh))
    h2 = heightmaps(*args, eps=0.2, intersector=EmbreeIntersector(v, f))
    assert np.allclose(h1[np.isfinite(h1)], -0.05, atol=1e-6)
    assert np.array_equal(np.isnan(h1), np.isnan(h2))
    with pytest.raises(TypeError, match="embree"):
        heightmaps(*args, eps=0.2, intersector=PurePython(mesh))


def test_many_frames_match_single_frames():
    v, f = grid_mesh(60, 1.0, lambda x, y: 0.2 * np.sin(3 * x) * np.cos(2 * y))
    rng = np.random.default_rng(3)
    c = np.column_stack([rng.uniform(-0.5, 0.5, (50, 2)), np.zeros(50)])
    frames = [frame(rng.normal(size=3) * [0.3, 0.3, 1] + [0, 0, 2], rng.uniform(0, 6))
              for _ in range(50)]
    n, u, w = (np.array(a) for a in zip(*frames))
    h_all = heightmaps(v, f, c, n, u, w, eps=0.15, batch=7, threads=2)
    h_one = np.array([heightmaps(v, f, c[k:k + 1], n[k:k + 1], u[k:k + 1], w[k:k + 1],
                                 eps=0.15, threads=1)[0] for k in range(0, 50, 10)])
    assert np.array_equal(np.isnan(h_all[::10]), np.isnan(h_one))
    assert np.allclose(np.nan_to_num(h_all[::10]), np.nan_to_num(h_one))


def _brute_force_lines(p, d, tri):
    """Signed line parameters t (rays x faces; NaN where the line misses), Moller-Trumbore."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    e1, e2 = b - a, c - a
    pv = np.cross(d[:, None, :], e2[None])
    det = np.einsum("fk,rfk->rf", e1, pv)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = p[:, None, :] - a[None]
        uu = np.einsum("rfk,rfk->rf", s, pv) * inv
        q = np.cross(s, e1[None])
        vv = np.einsum("rk,rfk->rf", d, q) * inv
        t = np.einsum("fk,rfk->rf", e2, q) * inv
    ok = (np.abs(det) > 1e-12) & (uu >= 0) & (vv >= 0) & (uu + vv <= 1)
    return np.where(ok, t, np.nan)


def test_against_brute_force_ray_caster_on_curved_surface():
    """Closest hit within range from an all-pairs line/triangle intersection (no embree)."""
    v, f = grid_mesh(30, 1.0, lambda x, y: 0.25 * np.sin(4 * x) * np.cos(3 * y))
    rng = np.random.default_rng(5)
    c = np.column_stack([rng.uniform(-0.5, 0.5, (4, 2)), rng.uniform(-0.1, 0.1, 4)])
    frames = [frame(rng.normal(size=3) * [0.4, 0.4, 1] + [0, 0, 2], rng.uniform(0, 6))
              for _ in range(4)]
    n, u, w = (np.array(a) for a in zip(*frames))
    eps = 0.2
    h = heightmaps(v, f, c, n, u, w, eps=eps)
    # the side guess only orders the rays: the opposite guess gives the same heights
    h_other = heightmaps(v, f, c, n, u, w, eps=eps, side=-np.ones(4))
    assert np.array_equal(np.isnan(h), np.isnan(h_other))
    assert np.allclose(np.nan_to_num(h), np.nan_to_num(h_other), atol=1e-6)
    mask = disc_mask(16)
    checked = 0
    for k in range(4):
        p = cell_points(c[k], u[k], w[k], eps)[mask]
        t = _brute_force_lines(p, np.repeat(n[k][None], len(p), axis=0), v[f])
        t = np.where(np.abs(t) <= eps, t, np.nan)
        best = np.full(len(p), np.nan)
        has = np.any(np.isfinite(t), axis=1)
        best[has] = t[has, np.nanargmin(np.abs(np.where(np.isfinite(t), t, np.inf)[has]), axis=1)]
        got = h[k][mask]
        both = np.isfinite(got) & np.isfinite(best)
        # the same hit/miss pattern, except rays grazing a hit exactly at the range limit
        assert np.count_nonzero(np.isfinite(got) != np.isfinite(best)) <= 1
        assert np.allclose(got[both], best[both], atol=1e-5)
        checked += both.sum()
    assert checked > 400
