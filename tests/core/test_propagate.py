"""Propagation (thesis 4.1 "Propagating Mesh Processing"): planted rotations, exact copies."""
import numpy as np
import pytest

from core.sample.propagate import (PatchLocator, coarse_rotation, exemplar_region, falloff_weight,
                                   plan_propagation, propagate_attribute, rotated_heightmaps)
from sample_exact import exact_space


@pytest.fixture(scope="module")
def scene():
    return exact_space(n_copies=5, seed=1)


def _angle_error(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi)


def test_rotation_search_finds_planted_angles(scene):
    space, g, info = scene
    ex = exemplar_region(space, info["centres"][0], radius=info["region_radius"])
    plan = plan_propagation(space, ex, info["centres"][1:])
    err = np.rad2deg(_angle_error(plan.alphas, info["betas"][1:]))
    assert err.max() < 0.2, err


def test_coarse_rotation_of_a_rotated_analytic_heightmap():
    # analytic asymmetric field sampled on the grid, and the same field rotated by a known angle
    G = 16
    c = (np.arange(G) + 0.5) / G * 2 - 1
    uu, vv = np.meshgrid(c, c)
    f = lambda u, v: np.exp(-((u - 0.3) ** 2 + v ** 2) / 0.1) + 0.5 * np.exp(-((u + 0.2) ** 2 + (v - 0.4) ** 2) / 0.05)
    disc = uu ** 2 + vv ** 2 <= 1
    ex = np.where(disc, f(uu, vv), np.nan)
    angles = np.deg2rad([17.0, 123.0, 250.0])
    targets = []
    for a in angles:  # target f_t(u, v) = f_e(R(a)(u, v))
        ru, rv = np.cos(a) * uu - np.sin(a) * vv, np.sin(a) * uu + np.cos(a) * vv
        targets.append(np.where(disc, f(ru, rv), np.nan))
    best, cost, _ = coarse_rotation(ex, np.array(targets), step_degrees=1.0)
    assert np.rad2deg(_angle_error(best, angles)).max() <= 2.0
    # the template at angle 0 is the heightmap itself
    assert np.allclose(rotated_heightmaps(ex, np.array([0.0]))[0][disc & np.isfinite(ex)],
                       ex[disc & np.isfinite(ex)], equal_nan=True)


def test_attribute_on_exact_copies_equals_exemplar(scene):
    space, g, info = scene
    cm = info["copy_map"]
    colours = np.zeros((space.n_vertices, 3))
    # paint the exemplar copy with a smooth field, so interpolation at tiny rotation errors stays
    # exact to 1e-3
    colours[cm[0]] = np.stack([np.sin(3 * space.vertices[cm[0], 0]), np.cos(2 * space.vertices[cm[0], 1]),
                               space.vertices[cm[0], 2]], axis=1)
    ex = exemplar_region(space, info["centres"][0], radius=info["region_radius"])
    out, plan = propagate_attribute(space, ex, info["centres"][1:], colours, blend=False)
    tile_in_region = np.isin(cm[0], ex.vertices)
    for c in range(1, cm.shape[0]):
        tgt = cm[c][tile_in_region]
        assert np.abs(out[tgt] - colours[cm[0][tile_in_region]]).max() < 2e-3
    # with blending, the region border fades to the base values (zero here)
    out_b, _ = propagate_attribute(space, ex, info["centres"][1:], colours, plan=plan, blend=True)
    d = np.linalg.norm(space.vertices[plan.vertices] - space.vertices[info["centres"][1:]][plan.owner], axis=1)
    w = falloff_weight(d, ex.radius)
    assert np.allclose(out_b[plan.vertices], w[:, None] * out[plan.vertices], atol=1e-9)
    # the exemplar keeps its own values and untouched vertices stay as they were
    assert np.array_equal(out[ex.vertices], colours[ex.vertices])
    others = np.setdiff1d(np.arange(space.n_vertices), np.concatenate([plan.vertices, ex.vertices]))
    assert np.array_equal(out[others], colours[others])


def test_vector_attribute_rotates_with_the_copy(scene):
    space, g, info = scene
    cm = info["copy_map"]
    vec = np.zeros((space.n_vertices, 3))
    vec[cm[0]] = space.normals[cm[0]] * 0.1 + np.array([0.05, -0.02, 0.0])
    ex = exemplar_region(space, info["centres"][0], radius=info["region_radius"])
    out, plan = propagate_attribute(space, ex, info["centres"][1:], vec, kind="vector", blend=False)
    inside = np.isin(cm[0], ex.vertices)
    for c in range(1, cm.shape[0]):
        expected = vec[cm[0][inside]] @ g.rotations[c].T  # rigid copy: vectors rotate with it
        assert np.abs(out[cm[c][inside]] - expected).max() < 1e-3


def test_patch_locator_against_brute_force():
    rng = np.random.default_rng(0)
    from scipy.spatial import Delaunay
    pts = rng.uniform(-1, 1, (300, 2))
    tri = Delaunay(pts).simplices
    loc = PatchLocator(pts, tri)
    q = rng.uniform(-1.2, 1.2, (2000, 2))
    corners, bary, hit = loc.weights(q)
    inside = Delaunay(pts).find_simplex(q) >= 0
    assert np.array_equal(hit, inside)
    # reconstructs the query point (barycentric coordinates are right) and a linear function
    rec = np.einsum("mk,mkd->md", bary, pts[corners])
    assert np.abs(rec[hit] - q[hit]).max() < 1e-12
    lin = 2 * pts[:, 0] - 3 * pts[:, 1] + 0.5
    val, _ = loc.interpolate(lin, q)
    assert np.abs(val[hit] - (2 * q[hit, 0] - 3 * q[hit, 1] + 0.5)).max() < 1e-12
    # misses take the nearest vertex
    miss = ~hit
    nearest = np.argmin(np.linalg.norm(q[miss][:, None] - pts[None], axis=2), axis=1)
    assert np.array_equal(corners[miss, 0], nearest)


def test_falloff_weight_shape():
    d = np.linspace(0, 1.2, 13)
    w = falloff_weight(d, 1.0, 0.2)
    assert np.all(w[d <= 0.8] == 1.0) and np.all(w[d >= 1.0] == 0.0)
    assert np.all(np.diff(w) <= 0)


def test_bad_inputs(scene):
    space, g, info = scene
    from core.sample.propagate import PropagationError
    with pytest.raises(PropagationError):
        exemplar_region(space, space.n_vertices + 3)
    with pytest.raises(PropagationError):
        plan_propagation(space, info["centres"][0], [space.n_vertices])
    with pytest.raises(PropagationError):
        propagate_attribute(space, info["centres"][0], info["centres"][1:], np.zeros(5))


def test_retriangulated_copies_map_to_corresponding_points():
    # planted copies with their own triangulations, target centres from the dual-space query: a
    # target vertex p of copy c must land on the exemplar point c0 + Rz(theta0 - theta_c) (p - c_c)
    # (ground-truth rotations and centres of the copies)
    from core.sample.dual_space import DualSpace
    from core.sample.query import similar_regions
    from sample_synthetic import planted_surface

    errs = []
    for seed in (7, 8):
        ps = planted_surface(copies=4, distractors=2, seed=seed)
        space = DualSpace.build(ps.vertices, ps.faces, radius=0.025)
        ex = space.vertex_map[ps.centre_vertices[0]]
        targets = similar_regions(space, ex, k=3).centres
        xy = space.vertices[:, :2]
        copy_of = np.argmin(np.linalg.norm(xy[targets][:, None] - ps.centres[None, :, :2], axis=2), axis=1)
        assert sorted(copy_of.tolist()) == [1, 2, 3]
        region = exemplar_region(space, ex, radius=0.8 * space.eps)
        values = np.zeros((space.n_vertices, 2))
        values[region.vertices] = xy[region.vertices]
        out, plan = propagate_attribute(space, region, targets, values, blend=False)
        for t in range(len(targets)):
            vs = plan.vertices[plan.owner == t]
            a = ps.rotations[0] - ps.rotations[copy_of[t]]
            R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
            expected = ps.centres[0, :2] + (xy[vs] - ps.centres[copy_of[t], :2]) @ R.T
            errs.append(np.median(np.linalg.norm(out[vs] - expected, axis=1)) / ps.feature_radius)
    # the exemplar's own centre vertex is up to half a vertex spacing (0.1 eps) off its copy's
    # centre, which bounds what any alignment can reach; a wrong rotation gives 0.3-1 eps
    assert max(errs) < 0.2, errs


def test_region_parts_match_per_region_connectivity(scene):
    from core.sample.propagate import _balls, _connected_part, _region_parts, vertex_adjacency

    space, g, info = scene
    adjacency = vertex_adjacency(space.faces, space.n_vertices)
    rng = np.random.default_rng(3)
    for radius, count in ((0.3, 4), (1.5, 6)):  # 1.5: balls overlap -> per-region fallback
        centres = rng.choice(space.n_vertices, count, replace=False)
        balls = _balls(space.vertices, space.vertices[centres], radius)
        brute = [np.flatnonzero(np.linalg.norm(space.vertices - space.vertices[c], axis=1) <= radius) for c in centres]
        assert all(np.array_equal(a, b) for a, b in zip(balls, brute))
        got = _region_parts(space.faces, space.n_vertices, balls, centres)
        for b, c, part in zip(balls, centres, got):
            assert np.array_equal(part, np.sort(_connected_part(adjacency, b, c)))


def test_region_parts_follow_edges_not_whole_faces():
    """A ball vertex joined to the centre only by an edge whose triangle leaves the ball belongs
    to the region in both code paths (one global labelling, and per-region connectivity)."""
    from core.sample.propagate import _connected_part, _region_parts, vertex_adjacency

    # 0 centre; 1, 2 form a triangle with 0 inside the ball; 3 is in the ball, joined to 0 by the
    # edge (0, 3) of triangle (0, 3, 4) whose corner 4 is outside the ball
    faces = np.array([[0, 1, 2], [0, 3, 4]])
    ball = np.array([0, 1, 2, 3])
    adjacency = vertex_adjacency(faces, 5)
    assert np.array_equal(np.sort(_connected_part(adjacency, ball, 0)), [0, 1, 2, 3])
    assert np.array_equal(_region_parts(faces, 5, [ball], [0])[0], [0, 1, 2, 3])


def test_exemplar_uvs_go_to_every_copy_unblended(scene):
    """The exemplar's own UVs (a linear map of the tile's coordinates) land on every copy's
    corresponding vertices; vertices outside the exemplar and the copies' regions get none."""
    from core.sample.parameterize import propagate_exemplar_uvs

    space, g, info = scene
    cm = info["copy_map"]
    ex = exemplar_region(space, info["centres"][0], radius=info["region_radius"])
    tile_uv = 0.5 + 0.3 * g.tile_vertices[:, :2] @ np.array([[0.8, -0.6], [0.6, 0.8]])
    uv = np.full((space.n_vertices, 2), np.nan)
    uv[cm[0]] = tile_uv
    uv[np.setdiff1d(np.arange(space.n_vertices), ex.vertices)] = np.nan  # only the exemplar's
    out, plan = propagate_exemplar_uvs(space, ex, info["centres"][1:], uv)
    inside = np.isin(cm[0], ex.vertices)
    for c in range(1, cm.shape[0]):
        got = out[cm[c][inside]]
        assert np.abs(got - tile_uv[inside]).max() < 2e-3
    assert np.array_equal(out[ex.vertices], uv[ex.vertices])
    mapped = np.zeros(space.n_vertices, dtype=bool)
    mapped[ex.vertices] = True
    mapped[plan.vertices] = True
    assert np.all(np.isnan(out[~mapped])) and np.all(np.isfinite(out[mapped]))
