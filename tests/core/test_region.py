"""SAMPLE region stage and surface samples (thesis 4.1, eq. 4.4; issue 11: memory bounded whatever
the vertex distribution, cost set by the area instead of the vertex count).  Structural checks
and brute-force references, no timing."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

import core.sample.region as region
from core.sample.region import gaussian_weights, region_descriptors
from core.sample.sampling import face_areas, surface_samples


def _brute_average(points, sources, values, sigma, weights=None):
    """Equation 4.4 by direct summation over every (point, source) pair."""
    w_src = np.ones(len(sources)) if weights is None else np.asarray(weights, float)
    d2 = np.sum((points[:, None] - sources[None]) ** 2, axis=2)
    w = np.where(d2 <= (2 * sigma) ** 2, np.exp(-d2 / (2 * sigma ** 2)), 0.0) * w_src
    return (w @ values) / w.sum(axis=1, keepdims=True)


def _clustered_points(seed=0, n_uniform=3000, n_cluster=4000, sigma=0.05):
    """A unit cube of points with a dense cluster (thousands within one cut-off ball)."""
    rng = np.random.default_rng(seed)
    cluster = 0.5 + rng.normal(scale=0.3 * sigma, size=(n_cluster, 3))
    return np.vstack([rng.uniform(0, 1, (n_uniform, 3)), cluster])


@pytest.fixture
def recorded_pairs(monkeypatch):
    """Every neighbour-pair list the region stage materialises, by size."""
    sizes = []
    real = region._pairs_within

    def spy(query_tree, source_tree, radius):
        out = real(query_tree, source_tree, radius)
        sizes.append(len(out[0]))
        return out

    monkeypatch.setattr(region, "_pairs_within", spy)
    return sizes


def test_chunks_never_exceed_the_pair_budget_on_a_cluster(recorded_pairs):
    sigma = 0.05
    p = _clustered_points(sigma=sigma)
    vals = np.random.default_rng(1).normal(size=(len(p), 4)).astype(np.float32)
    # the densest point has thousands of neighbours: all pairs would be ~8M
    counts = cKDTree(p).query_ball_point(p, 2 * sigma, return_length=True)
    assert counts.max() > 3000 and counts.sum() > 5_000_000
    budget = 50_000
    stats = {}
    out = region_descriptors(p, vals, sigma, max_pairs=budget, threads=2, stats=stats)
    assert stats["pairs"] == counts.sum()
    # structurally bounded: no list larger than the budget or than one point's own neighbours
    assert max(recorded_pairs) <= max(budget, counts.max())
    assert stats["largest_chunk_pairs"] == max(recorded_pairs) and len(recorded_pairs) > 100
    # same answer as the direct sum, on a subset of the points
    pick = np.random.default_rng(2).choice(len(p), 400, replace=False)
    ref = _brute_average(p[pick], p, vals.astype(np.float64), sigma)
    assert np.allclose(out[pick], ref, atol=2e-5)
    # and as the whole-matrix path for inspection
    assert np.allclose(gaussian_weights(p[:2000], sigma) @ vals[:2000],
                       _brute_average(p[:2000], p[:2000], vals[:2000].astype(float), sigma),
                       atol=1e-6)


def test_weighted_sources_and_lonely_points():
    rng = np.random.default_rng(3)
    sigma = 0.04
    pts = rng.uniform(0, 1, (1500, 3))
    src = rng.uniform(0, 1, (700, 3))
    w = rng.uniform(0.2, 3.0, 700)
    vals = rng.normal(size=(700, 3))
    out = region_descriptors(pts, vals, sigma, sources=src, weights=w, max_pairs=2000)
    d2 = np.sum((pts[:, None] - src[None]) ** 2, axis=2)
    covered = (d2 <= (2 * sigma) ** 2).any(axis=1)
    assert 0 < (~covered).sum() < len(pts)  # some points have no source within the cut-off
    ref = _brute_average(pts[covered], src, vals, sigma, weights=w)
    assert np.allclose(out[covered], ref, atol=2e-5)
    # those take their nearest source's values
    nearest = np.argmin(d2[~covered], axis=1)
    assert np.allclose(out[~covered], vals[nearest], atol=1e-6)


def _sheet(n=120, seed=0, jitter=0.3):
    """A jittered grid triangulation of a gently curved sheet over [0, 1]^2."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    g = np.linspace(0, 1, n)
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    inner = np.all((xy > 0) & (xy < 1), axis=1)
    xy[inner] += rng.uniform(-jitter, jitter, (inner.sum(), 2)) / (n - 1)
    f = Delaunay(xy).simplices.astype(np.int64)
    z = 0.1 * np.sin(3 * xy[:, 0]) * np.cos(2 * xy[:, 1])
    return np.column_stack([xy, z]), f


def _refined(v, f, centre, radius, levels):
    """Midpoint-subdivide the faces within ``radius`` (xy) of ``centre`` ``levels`` times."""
    import trimesh

    for _ in range(levels):
        near = np.linalg.norm(v[f].mean(axis=1)[:, :2] - centre[:2], axis=1) < radius
        v, f = trimesh.remesh.subdivide(v, f, face_index=np.flatnonzero(near))
    return np.asarray(v, float), np.asarray(f, np.int64)


def test_surface_samples_are_bounded_by_area_not_by_vertices():
    from core.sample.frames import vertex_normals

    v, f = _sheet()
    spacing = 0.02
    s = surface_samples(v, f, vertex_normals(v, f), spacing)
    # at most one sample per cube of side spacing, and every vertex has one in its own cube
    cube = np.floor((s.points - v.min(axis=0)) / spacing).astype(np.int64)
    assert len(np.unique(cube, axis=0)) == len(s)
    vcube = np.floor((v - v.min(axis=0)) / spacing).astype(np.int64)
    assert set(map(tuple, vcube)) <= set(map(tuple, cube))
    # the areas the samples stand for add up to the surface's; normals are unit
    assert np.isclose(s.area.sum(), face_areas(v, f).sum(), rtol=0.02)
    assert np.allclose(np.linalg.norm(s.normals, axis=1), 1.0)
    assert len(s) < 1.5 * face_areas(v, f).sum() / spacing ** 2
    # deterministic
    again = surface_samples(v, f, vertex_normals(v, f), spacing)
    assert np.array_equal(again.points, s.points) and np.array_equal(again.area, s.area)
    # a patch refined to ~16x its vertices keeps (nearly) the same samples
    v2, f2 = _refined(v, f, np.array([0.5, 0.5]), 0.15, 2)
    assert len(v2) > 1.25 * len(v)
    s2 = surface_samples(v2, f2, vertex_normals(v2, f2), spacing)
    assert abs(len(s2) - len(s)) <= 0.02 * len(s)
    assert np.isclose(s2.area.sum(), s.area.sum(), rtol=0.02)


def test_dual_space_build_holds_bounded_lists_on_a_clustered_mesh(recorded_pairs, monkeypatch):
    """The whole build, both samplings, on a mesh with a densely refined patch: neighbour lists
    within the pair budget, heightmaps cast in bounded batches, never all at once."""
    import core.sample.dual_space as ds

    batches = []
    real = ds.compute_heightmaps

    def spy(*args, **kwargs):
        batches.append(len(args[2]))
        return real(*args, **kwargs)

    monkeypatch.setattr(ds, "compute_heightmaps", spy)
    monkeypatch.setattr(ds, "_HEIGHTMAP_BATCH", 4096)
    v, f = _refined(*_sheet(n=60), np.array([0.5, 0.5]), 0.05, 3)
    assert len(v) > 5000
    for sampling in ("surface", "vertex"):
        batches.clear()
        recorded_pairs.clear()
        space = ds.DualSpace.build(v, f, sampling=sampling, radius=0.05)
        assert space.sampling == sampling
        assert max(recorded_pairs) <= region.DEFAULT_MAX_PAIRS
        assert max(batches) <= 4096 and sum(batches) == space.report["heightmaps"]
        if sampling == "surface":  # set by the area (3,600 vertices before the refinement)
            assert space.report["heightmaps"] < 0.75 * len(v)
        else:
            assert space.report["heightmaps"] == space.n_vertices > 4096
        assert np.all(np.isfinite(space.descriptors))
