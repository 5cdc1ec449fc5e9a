"""Dual-space queries (thesis 4.1 eq 4.5, 5.2): distances, colours, non-overlapping regions."""
import types

import numpy as np
import pytest

from core.sample.query import QueryError, distance_colours, dual_distances, similar_regions


def fake_space(n=3000, k=25, seed=0):
    rng = np.random.default_rng(seed)
    return types.SimpleNamespace(vertices=rng.uniform(0, 10, (n, 3)),
                                 descriptors=rng.normal(size=(n, k)).astype(np.float32), eps=0.5)


def brute_greedy(pos, dist, exemplar, radius, tau=None, k=None):
    order = [int(i) for i in np.argsort(dist, kind="stable") if i != exemplar and (tau is None or dist[i] < tau)]
    acc = []
    for i in order:
        if np.linalg.norm(pos[i] - pos[exemplar]) < 2 * radius:
            continue
        if any(np.linalg.norm(pos[i] - pos[j]) < 2 * radius for j in acc):
            continue
        acc.append(i)
        if k is not None and len(acc) == k:
            break
    return np.array(acc, dtype=np.int64)


def test_dual_distances_are_euclidean():
    s = fake_space()
    d = dual_distances(s, 17)
    ref = np.array([np.sqrt(np.sum((s.descriptors[j].astype(float) - s.descriptors[17]) ** 2)) for j in range(len(d))])
    assert np.allclose(d, ref, rtol=1e-5) and d[17] == 0


@pytest.mark.parametrize("mode", ["threshold", "k"])
def test_regions_match_brute_force_and_do_not_overlap(mode):
    s = fake_space()
    ex, radius = 5, 0.7
    d = dual_distances(s, ex)
    if mode == "threshold":
        tau = float(np.quantile(d, 0.2))
        res = similar_regions(s, ex, threshold=tau, region_radius=radius)
        ref = brute_greedy(s.vertices, d, ex, radius, tau=tau)
        assert np.all(res.distances < tau)
    else:
        res = similar_regions(s, ex, k=40, region_radius=radius)
        ref = brute_greedy(s.vertices, d, ex, radius, k=40)
        assert len(res) == 40
    assert np.array_equal(res.centres, ref)
    assert np.all(np.diff(res.distances) >= 0)
    allc = np.concatenate([[ex], res.centres])
    pd = np.linalg.norm(s.vertices[allc][:, None] - s.vertices[allc][None], axis=2)
    assert np.all(pd[np.triu_indices(len(allc), 1)] >= 2 * radius)


def test_k_larger_than_the_prefix_chunk():
    s = fake_space(n=6000)
    res = similar_regions(s, 0, k=150, region_radius=0.25)
    ref = brute_greedy(s.vertices, dual_distances(s, 0), 0, 0.25, k=150)
    assert np.array_equal(res.centres, ref)


def test_k_query_walks_past_the_first_chunk():
    # descriptors that follow the position: the most similar vertices crowd around the exemplar
    # and suppress each other, so the greedy has to read far past the first sorted chunk
    rng = np.random.default_rng(3)
    pos = rng.uniform(0, 10, (60000, 3))
    desc = np.concatenate([pos, 0.05 * rng.normal(size=(60000, 5))], axis=1).astype(np.float32)
    s = types.SimpleNamespace(vertices=pos, descriptors=desc, eps=1.0)
    res = similar_regions(s, 0, k=80)
    d = dual_distances(s, 0)
    order = np.argsort(np.where(np.arange(len(d)) == 0, np.inf, d), kind="stable")
    acc = [0]
    for i in order:
        if np.min(np.linalg.norm(pos[acc] - pos[i], axis=1)) >= 2.0:
            acc.append(int(i))
            if len(acc) == 81:
                break
    assert np.array_equal(res.centres, acc[1:])
    assert np.max(np.searchsorted(np.sort(d), res.distances)) > 5 * 64 * 80  # past the first chunk


def test_k_query_with_many_equal_descriptors():
    # a flat sheet's vertices share one descriptor: the ties take the partition path
    s = fake_space(n=30000)
    s.descriptors[:25000] = 0.0
    res = similar_regions(s, 10, k=30, region_radius=0.3)
    assert len(res) == 30 and np.all(np.diff(res.distances) >= 0)
    allc = np.concatenate([[10], res.centres])
    pd = np.linalg.norm(s.vertices[allc][:, None] - s.vertices[allc][None], axis=2)
    assert np.all(pd[np.triu_indices(len(allc), 1)] >= 2 * 0.3)
    assert np.all(res.distances == 0.0)  # the equal ones come first


def test_colours_blue_to_red():
    d = np.array([0.0, 1.0, 2.0, 3.0, np.nan, 4.0])
    c = distance_colours(d)
    assert np.allclose(c[0], [0, 0, 1]) and np.allclose(c[5], [1, 0, 0]) and np.allclose(c[4], 0.5)
    lin = distance_colours(np.array([0.0, 2.0, 4.0]), mode="linear")
    assert np.allclose(lin[1], [0, 1, 0])
    assert np.all((c >= 0) & (c <= 1))


def test_bad_queries():
    s = fake_space(n=100)
    with pytest.raises(QueryError):
        similar_regions(s, 100, k=3)
    with pytest.raises(QueryError):
        similar_regions(s, 1)
    with pytest.raises(QueryError):
        similar_regions(s, 1, k=0)
    with pytest.raises(QueryError):
        similar_regions(s, 1, threshold=1.0, k=2)


def test_planted_copies_are_found():
    from core.sample.dual_space import DualSpace
    from sample_synthetic import planted_surface

    ps = planted_surface(copies=5, distractors=5, seed=4)
    space = DualSpace.build(ps.vertices, ps.faces, radius=0.025)
    vm = space.vertex_map
    ex = vm[ps.centre_vertices[0]]
    res = similar_regions(space, ex, k=4, region_radius=space.eps)
    found = space.vertices[res.centres]
    # each returned centre lies on a different planted copy (within one feature radius)
    dist = np.linalg.norm(found[:, None, :2] - ps.centres[None, 1:, :2], axis=2)
    assert np.all(dist.min(axis=1) < ps.feature_radius)
    assert len(set(np.argmin(dist, axis=1).tolist())) == 4
