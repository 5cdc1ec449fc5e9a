"""Keeping the dual space across the add-on's own edits (core/sample/space_update.py; issue 15,
"edits in a row"): the updated space equals a fresh build of the edited mesh with the same eps,
and the next query and propagation work on it."""
from __future__ import annotations

import numpy as np
import pytest

from core.sample.detail import propagate_crater
from core.sample.dual_space import DualSpace, StaleDualSpaceError
from core.sample.propagate import exemplar_region
from core.sample.query import similar_regions
from core.sample.space_update import updated_space
from sample_synthetic import planted_surface


@pytest.fixture(scope="module")
def cratered():
    ps = planted_surface(copies=4, distractors=2, seed=3, spacing=0.4)
    space = DualSpace.build(ps.vertices, ps.faces)
    ex = int(space.vertex_map[ps.centre_vertices[0]])
    found = similar_regions(space, ex, k=3, region_radius=ps.feature_radius)
    region = exemplar_region(space, ex, radius=ps.feature_radius)
    new, disp, _ = propagate_crater(space, region, found.centres, radius=0.75 * ps.feature_radius,
                                    depth=-0.3 * ps.feature_radius)
    moved = np.linalg.norm(disp, axis=1) > 0
    return ps, space, new, moved, found


def test_updated_space_equals_a_fresh_build(cratered):
    ps, space, new, moved, _ = cratered
    assert 0 < moved.sum() < 0.2 * len(new)
    up = updated_space(space, new, ps.faces)
    diag = float(np.linalg.norm(np.ptp(new, axis=0)))
    fresh = DualSpace.build(new, ps.faces, radius=space.eps / diag)
    assert fresh.eps == pytest.approx(space.eps, rel=1e-12) and up.eps == space.eps
    assert up.mesh_hash == fresh.mesh_hash != space.mesh_hash
    np.testing.assert_array_equal(up.vertices, new)
    # only part of the mesh was recomputed
    assert 0 < up.timings["heightmaps_updated"] < 0.6 * len(new)
    np.testing.assert_allclose(up.normals, fresh.normals, atol=1e-9)
    # frames up to the sign of u (both orientations are principal; orient_frames picks one from
    # the heightmap, whose first moment may round either way where it is ~0)
    cos = np.abs(np.einsum("ij,ij->i", up.tangent_u, fresh.tangent_u))
    assert np.mean(cos > 1 - 1e-6) > 0.999
    scale = np.abs(fresh.descriptors).max()
    np.testing.assert_allclose(up.descriptors, fresh.descriptors, rtol=0, atol=1e-3 * scale)
    # the stored space is untouched (undo returns to it)
    assert not np.array_equal(space.vertices, new)


def test_edits_in_a_row(cratered):
    """Crater, then from the updated space a second query and crater, without a rebuild: the
    query gives what a fresh build of the cratered mesh gives (the same centres), the second
    crater moves only vertices of its regions, and the space updates again."""
    ps, space, new, moved, found = cratered
    up = updated_space(space, new, ps.faces)
    diag = float(np.linalg.norm(np.ptp(new, axis=0)))
    fresh = DualSpace.build(new, ps.faces, radius=space.eps / diag)
    ex = int(space.vertex_map[ps.centre_vertices[0]])
    again = similar_regions(up, ex, k=3, region_radius=ps.feature_radius)
    expected = similar_regions(fresh, ex, k=3, region_radius=ps.feature_radius)
    np.testing.assert_array_equal(again.centres, expected.centres)
    np.testing.assert_allclose(again.distances, expected.distances, rtol=1e-3)
    r = ps.feature_radius
    region = exemplar_region(up, ex, radius=r)
    new2, disp2, _ = propagate_crater(up, region, again.centres, radius=0.5 * r, depth=-0.1 * r)
    hit = np.linalg.norm(disp2, axis=1) > 0
    centres = up.vertices[np.concatenate([[ex], again.centres])]
    d = np.linalg.norm(up.vertices[hit][:, None] - centres[None], axis=2).min(axis=1)
    assert hit.any() and np.all(d <= r * (1 + 1e-9))
    up2 = updated_space(up, new2, ps.faces)
    assert up2.mesh_hash not in (space.mesh_hash, up.mesh_hash)
    assert up2.report["updates"] == 2


def test_update_refuses_other_topology_and_keeps_unmoved(cratered):
    ps, space, new, _, _ = cratered
    same = updated_space(space, ps.vertices, ps.faces)
    assert same.mesh_hash == space.mesh_hash and same.timings["heightmaps_updated"] == 0
    with pytest.raises(StaleDualSpaceError, match="topology"):
        updated_space(space, new, ps.faces[:-1])
    with pytest.raises(StaleDualSpaceError, match="topology"):
        updated_space(space, new[:-1], ps.faces[ps.faces.max(axis=1) < len(new) - 1])
