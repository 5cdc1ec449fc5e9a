"""Propagation frames on re-triangulated planted copies (thesis 4.1, "Propagating Mesh
Processing"): region frames + height-offset model (core/sample/propagate.py module docstring).

The seeds are the ones where the one-ring (vertex) frames with the per-side plane model mapped a
copy 0.9-1.2 eps off (a wrong rotation) with angle- or area-weighted normals; the ground truth is
the planted rotation and centre of every copy, as in test_propagate's re-triangulated test.
"""
import numpy as np
import pytest

from core.sample.dual_space import DualSpace
from core.sample.propagate import PropagationError, exemplar_region, propagate_attribute
from core.sample.query import similar_regions
from sample_synthetic import planted_surface


def _mapping_errors(seed, weighting, sampling="auto", **options):
    ps = planted_surface(copies=4, distractors=2, seed=seed)
    space = DualSpace.build(ps.vertices, ps.faces, radius=0.025, normal_weighting=weighting,
                            sampling=sampling)
    assert space.report["normal_weighting"] == weighting
    ex = space.vertex_map[ps.centre_vertices[0]]
    targets = similar_regions(space, ex, k=3).centres
    xy = space.vertices[:, :2]
    copy_of = np.argmin(np.linalg.norm(xy[targets][:, None] - ps.centres[None, :, :2], axis=2), axis=1)
    assert sorted(copy_of.tolist()) == [1, 2, 3]
    region = exemplar_region(space, ex, radius=0.8 * space.eps)
    values = np.zeros((space.n_vertices, 2))
    values[region.vertices] = xy[region.vertices]
    out, plan = propagate_attribute(space, region, targets, values, blend=False, **options)
    errs = []
    for t in range(len(targets)):
        vs = plan.vertices[plan.owner == t]
        a = ps.rotations[0] - ps.rotations[copy_of[t]]
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        expected = ps.centres[0, :2] + (xy[vs] - ps.centres[copy_of[t], :2]) @ R.T
        errs.append(np.median(np.linalg.norm(out[vs] - expected, axis=1)) / ps.feature_radius)
    return np.array(errs), space, region, targets


@pytest.mark.parametrize("seed,weighting", [(0, "area"), (2, "angle"), (4, "angle"), (4, "area"),
                                            (6, "angle"), (11, "area")])
def test_region_frames_map_retriangulated_copies(seed, weighting):
    errs, *_ = _mapping_errors(seed, weighting)
    # measured over seeds 0-19, both weightings: largest 0.086 eps, median 0.026
    assert errs.max() < 0.15, errs
    assert np.median(errs) < 0.08, errs


@pytest.mark.parametrize("seed,translation_starts", [(6, True), (16, True), (6, False)])
def test_surface_sampled_copies_far_off_centre(seed, translation_starts):
    """Surface-sampled descriptors put these seeds' target centres 0.39-0.42 feature radii off
    the true copy centres; the motion that maps them needs a translation of ~0.6 region radii.
    Started from zero translation only, the fine search settled on a half-turn fit (1.06 / 0.98
    eps off, the planted truth below refines to a cost 1.9x / 4.9x lower); the centroid
    translation starts find the true motion (propagate module docstring)."""
    errs, *_ = _mapping_errors(seed, "angle", sampling="surface",
                               translation_starts=translation_starts)
    if translation_starts:
        assert errs.max() < 0.15, errs
        assert np.median(errs) < 0.08, errs
    else:  # the failure the translation starts remove is still there without them
        assert errs.max() > 0.5, errs


def test_feature_centroids_and_translations():
    from core.sample.alignment import centroid_translations, feature_centroids
    g = np.linspace(-1.0, 1.0, 81)
    u, v = np.meshgrid(g, g)
    valid = np.hypot(u, v) <= 1.0
    # a bump at (0.3, -0.2) on a tilted plane: the plane is removed, the bump's centre found
    w = 0.4 * u - 0.7 * v + 2.0 + np.exp(-((u - 0.3) ** 2 + (v + 0.2) ** 2) / (2 * 0.08 ** 2))
    c = feature_centroids(u[None], v[None], w[None], valid[None])[0]
    assert np.allclose(c, [0.3, -0.2], atol=0.03), c
    # a dent is found the same way; a flat row has no feature (the origin)
    dent = feature_centroids(u[None], v[None], (w - 2 * (w - 0.4 * u + 0.7 * v - 2.0))[None],
                             valid[None])[0]
    assert np.allclose(dent, [0.3, -0.2], atol=0.03), dent
    flat = feature_centroids(u[None], v[None], (0.4 * u)[None], valid[None])[0]
    assert np.allclose(flat, 0.0, atol=1e-9), flat
    # t = c_e - R(alpha) c_t, shortened to the limit
    ce, ct, alpha = np.array([0.1, 0.2]), np.array([[0.3, -0.1]]), np.array([np.pi / 2])
    t = centroid_translations(ce, ct, alpha, limit=10.0)
    assert np.allclose(t, [[0.1 - 0.1, 0.2 - 0.3]]), t
    t = centroid_translations(ce, ct, alpha, limit=0.05)
    assert np.allclose(np.hypot(*t[0]), 0.05) and np.allclose(t[0] / np.hypot(*t[0]), [0.0, -1.0])


def test_bad_frame_options():
    ps = planted_surface(copies=2, distractors=0, seed=1)
    space = DualSpace.build(ps.vertices, ps.faces, radius=0.025)
    ex = int(space.vertex_map[ps.centre_vertices[0]])
    tgt = [int(space.vertex_map[ps.centre_vertices[1]])]
    for bad in (dict(frame="world"), dict(height_model="none"), dict(align_margin=-1.0)):
        with pytest.raises(PropagationError):
            propagate_attribute(space, ex, tgt, np.zeros(space.n_vertices), **bad)
    # the earlier behaviour stays available
    out, plan = propagate_attribute(space, ex, tgt, np.zeros(space.n_vertices), frame="vertex",
                                    align_margin=0.0, height_model="plane")
    assert plan.alphas.shape == (1,) and np.isfinite(plan.costs).all()
