"""The Ternary Truth Table and the thick vertex (thesis appendices C, D) against geometry:
exhaustive small-integer point sets (exact zeros, so every degenerate class occurs), convex hulls,
point-in-triangle and segment-crossing tests, and brute-force ray/tetrahedron clipping."""
import itertools

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from core.render.classification import (
    TRIANGLES_PER_CLASS, TTT_CLASS, TTT_PERM, affine_weights, classify, fan_triangles,
    packed_table, thick_vertex,
)


def _orient(a, b, c):
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _hull_area(p):
    if np.linalg.matrix_rank(p[1:] - p[0]) < 2:
        return 0.0
    return ConvexHull(p).volume


@pytest.fixture(scope="module")
def configs():
    grid = np.array(list(itertools.product(range(3), range(3))), dtype=np.float64)  # 9 points
    idx = np.array(list(itertools.product(range(9), repeat=4)))
    return grid[idx]  # (6561, 4, 2)


def test_table_counts():
    assert TTT_CLASS.shape == (81,) and TTT_PERM.shape == (81, 4)
    assert np.bincount(TTT_CLASS, minlength=5).tolist() == [31, 8, 6, 24, 12]
    for p in TTT_PERM[TTT_CLASS > 0]:
        assert sorted(p.tolist()) == [0, 1, 2, 3]
    packed = packed_table()
    assert np.all((packed & 15) == TTT_CLASS)
    assert np.all(((packed >> 4) & 3) == TTT_PERM[:, 0])
    assert np.all(((packed >> 10) & 3) == TTT_PERM[:, 3])


def test_all_81_patterns_against_geometry(configs):
    idx, cls, perm = classify(configs)
    seen = set(idx.tolist())
    # every realisable pattern occurs on the grid; the table's empty entries are exactly those
    # that never occur, plus the all-collinear pattern (index 40: all tests 0)
    assert seen == set(np.flatnonzero(TTT_CLASS > 0).tolist()) | {40}
    assert TTT_CLASS[40] == 0
    for entry in range(81):
        members = np.flatnonzero(idx == entry)
        if entry not in seen:
            assert TTT_CLASS[entry] == 0
            continue
        for m in members[:: max(1, len(members) // 25)]:  # up to ~25 configurations per entry
            p = configs[m]
            c, q = int(cls[m]), perm[m]
            hull = _hull_area(p)
            if c == 0:
                assert hull == 0.0
                continue
            if c == 1:  # lone vertex strictly inside the triangle of the others
                t, a, b, d = q
                o = [_orient(p[a], p[b], p[t]), _orient(p[b], p[d], p[t]), _orient(p[d], p[a], p[t])]
                assert all(x > 0 for x in o) or all(x < 0 for x in o)
            elif c == 2:  # edges ab and cd cross properly
                a, b, cc, d = q
                assert _orient(p[a], p[b], p[cc]) * _orient(p[a], p[b], p[d]) < 0
                assert _orient(p[cc], p[d], p[a]) * _orient(p[cc], p[d], p[b]) < 0
            elif c == 3:  # t strictly inside segment uw, z off the line
                t, u, w, z = q
                assert _orient(p[u], p[w], p[t]) == 0
                assert np.dot(p[t] - p[u], p[t] - p[w]) < 0
                assert _orient(p[u], p[w], p[z]) != 0
            else:  # t over t2, the triangle t z1 z2 non-degenerate
                t, t2, z1, z2 = q
                assert np.array_equal(p[t], p[t2])
                assert _orient(p[t], p[z1], p[z2]) != 0
            # the fan from the thick vertex tiles the silhouette (convex hull) without overlap
            wp, wn = affine_weights(p[None])
            x = wp[0] @ p
            assert np.allclose(x, wn[0] @ p)
            pts = np.vstack([p, x])
            tris = fan_triangles(c, q)
            assert len(tris) == TRIANGLES_PER_CLASS[c]
            areas = [_orient(pts[i], pts[j], pts[k]) / 2 for i, j, k in tris]
            assert all(a > 0 for a in areas) or all(a < 0 for a in areas)
            assert np.isclose(sum(abs(a) for a in areas), hull)


def _clip_ray(origin, direction, verts):
    """Entry/exit parameters of a ray through a tetrahedron by clipping against its 4 planes."""
    t0, t1 = -np.inf, np.inf
    for i in range(4):
        f = [j for j in range(4) if j != i]
        a, b, c = verts[f]
        n = np.cross(b - a, c - a)
        if np.dot(n, verts[i] - a) > 0:
            n = -n  # outward
        denom = np.dot(n, direction)
        num = np.dot(n, a - origin)
        if abs(denom) < 1e-15:
            continue
        t = num / denom
        if denom < 0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
    return t0, t1


@pytest.mark.parametrize("perspective", [False, True])
def test_thick_vertex_is_the_longest_ray(perspective):
    rng = np.random.default_rng(7)
    m = 300
    verts = rng.normal(size=(m, 4, 3)) * 0.5
    if perspective:
        verts[:, :, 2] -= 4.0  # in front of an eye at the origin looking down -z
        w = -verts[:, :, 2]
    else:
        w = np.ones((m, 4))
    ndc = verts[:, :, :2] / w[:, :, None]
    s = rng.uniform(size=(m, 4))
    x, front, back, sf, sb, l = thick_vertex(verts, w, ndc, s)
    for k in range(m):
        if perspective:
            d = np.array([x[k, 0], x[k, 1], -1.0])
            d /= np.linalg.norm(d)
            o = np.zeros(3)
        else:
            d = np.array([0.0, 0.0, -1.0])
            o = np.array([x[k, 0], x[k, 1], 10.0])
        t0, t1 = _clip_ray(o, d, verts[k])
        assert t1 >= t0 - 1e-9
        assert l[k] == pytest.approx(t1 - t0, abs=1e-7)
        assert np.allclose(front[k], o + t0 * d, atol=1e-7)
        assert np.allclose(back[k], o + t1 * d, atol=1e-7)
        # scalars by barycentric interpolation of the entry / exit points
        M = np.vstack([verts[k].T, np.ones(4)])
        bf = np.linalg.solve(M, np.append(o + t0 * d, 1.0))
        bb = np.linalg.solve(M, np.append(o + t1 * d, 1.0))
        assert sf[k] == pytest.approx(bf @ s[k], abs=1e-7)
        assert sb[k] == pytest.approx(bb @ s[k], abs=1e-7)
        # no other ray through the tetrahedron is longer (sampled)
        if not perspective:
            for _ in range(5):
                bc = rng.dirichlet(np.ones(4))
                y = bc @ verts[k]
                u0, u1 = _clip_ray(np.array([y[0], y[1], 10.0]), d, verts[k])
                assert u1 - u0 <= l[k] + 1e-9
