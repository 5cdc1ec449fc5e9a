"""Detail transfer (thesis 4.2): crater mask and arbitrary edits on exact rotated copies."""
import numpy as np
import pytest

from core.sample.detail import (crater_displacement, edit_displacement, propagate_crater,
                                propagate_edit)
from core.sample.propagate import PropagationError, exemplar_region
from sample_exact import exact_space


@pytest.fixture(scope="module")
def scene():
    return exact_space(n_copies=5, seed=3)


def test_crater_profile_is_the_gaussian_mask():
    V = np.column_stack([np.linspace(0, 2, 41), np.zeros(41), np.zeros(41)])
    N = np.tile([0.0, 0.0, 1.0], (41, 1))
    d = crater_displacement(V, N, np.zeros(3), radius=1.0, depth=0.5)
    s = 1.0 / 3.0
    floor = np.exp(-1 / (2 * s * s))
    expected = np.where(V[:, 0] < 1, 0.5 * (np.exp(-V[:, 0] ** 2 / (2 * s * s)) - floor) / (1 - floor), 0)
    assert np.allclose(d[:, 2], expected) and np.all(d[:, :2] == 0)
    assert d[0, 2] == pytest.approx(0.5)


def test_propagated_crater_equals_cratering_each_copy(scene):
    space, g, info = scene
    cm = info["copy_map"]
    diag = float(np.linalg.norm(space.vertices.max(0) - space.vertices.min(0)))
    ex = exemplar_region(space, info["centres"][0], radius=info["region_radius"])
    radius, depth = 0.6, 0.2
    new, disp, plan = propagate_crater(space, ex, info["centres"][1:], radius=radius, depth=depth)
    # ground truth: the crater applied directly at every copy's own centre (radius 0.6 < the
    # unblended inner part 0.8 * 0.8 of the region, so the falloff does not touch it)
    direct = np.zeros_like(space.vertices)
    for c in range(cm.shape[0]):
        centre = info["centres"][c]
        region = exemplar_region(space, centre, radius=info["region_radius"])
        direct += crater_displacement(space.vertices, space.normals, space.vertices[centre], radius,
                                      depth, vertex_set=region.vertices)
    err = np.linalg.norm(disp - direct, axis=1).max()
    assert err < 1e-3 * diag, (err, diag)
    assert np.abs(direct).max() > 0.1  # the crater is really there


def test_propagated_edit_reproduces_the_edit_on_each_copy(scene):
    space, g, info = scene
    cm = info["copy_map"]
    diag = float(np.linalg.norm(space.vertices.max(0) - space.vertices.min(0)))
    ex = exemplar_region(space, info["centres"][0], radius=info["region_radius"])
    # an arbitrary, anisotropic edit of the exemplar copy in the tile's own coordinates: a twist
    # plus a sideways push, confined to the inner part of the region
    tv = g.tile_vertices
    r = np.linalg.norm(tv[:, :2], axis=1)
    fade = np.clip(1 - r / 0.6, 0, None) ** 2
    tile_edit = np.column_stack([0.1 * fade * tv[:, 1], -0.05 * fade, 0.08 * fade * np.sin(4 * tv[:, 0])])
    edited = space.vertices.copy()
    edited[cm[0]] += tile_edit  # copy 0 is the tile itself (identity motion)
    new, disp, plan = propagate_edit(space, ex, info["centres"][1:], edited)
    worst = 0.0
    for c in range(1, cm.shape[0]):
        expected = space.vertices[cm[c]] + tile_edit @ g.rotations[c].T
        worst = max(worst, float(np.linalg.norm(new[cm[c]] - expected, axis=1).max()))
    assert worst < 1e-3 * diag, worst
    assert np.allclose(new[cm[0]], edited[cm[0]])


def test_edit_must_keep_topology():
    with pytest.raises(PropagationError):
        edit_displacement(np.zeros((4, 3)), np.zeros((5, 3)), [0])


def test_caller_edit_moves_every_copy_and_keeps_the_rest(scene):
    """Propagate Edit on the caller's indices (the add-on's mesh): each copy gets the exemplar's
    edit rotated with it, the exemplar keeps the artist's edit, a vertex edited outside the
    exemplar region is reported and left where the artist put it, the rest is untouched."""
    from core.sample.detail import most_moved_vertex, propagate_caller_edit
    from core.sample.propagate import plan_propagation

    space, g, info = scene
    diag = float(np.linalg.norm(space.vertices.max(0) - space.vertices.min(0)))
    ex = exemplar_region(space, info["centres"][0], radius=info["region_radius"])
    plan = plan_propagation(space, ex, info["centres"][1:])
    tv = g.tile_vertices
    fade = np.clip(1 - np.linalg.norm(tv[:, :2], axis=1) / 0.6, 0, None) ** 2
    tile_edit = np.column_stack([0.1 * fade * tv[:, 1], -0.05 * fade, 0.08 * fade * np.sin(4 * tv[:, 0])])
    before = g.vertices.copy()  # the caller's positions (the space was built from them)
    after = before.copy()
    after[g.copy_vertices(0)] += tile_edit
    far = int(g.copy_vertices(0)[np.argmax(np.linalg.norm(tv[:, :2], axis=1))])  # the tile's corner
    after[far] += (0.0, 0.0, 0.3)
    assert most_moved_vertex(before, after) == far and most_moved_vertex(before, before) == -1
    result, outside = propagate_caller_edit(space, plan, info["centres"][1:], before, after)
    for c in range(1, len(g.rotations)):
        expected = before[g.copy_vertices(c)] + tile_edit @ g.rotations[c].T
        assert np.linalg.norm(result[g.copy_vertices(c)] - expected, axis=1).max() < 1e-3 * diag
    assert np.array_equal(result[g.copy_vertices(0)], after[g.copy_vertices(0)])
    assert np.flatnonzero(outside).tolist() == [far]
    with pytest.raises(PropagationError):
        propagate_caller_edit(space, plan, info["centres"][1:], before, after[:-1])
