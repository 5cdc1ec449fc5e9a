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


def _mapping_errors(seed, weighting, **options):
    ps = planted_surface(copies=4, distractors=2, seed=seed)
    space = DualSpace.build(ps.vertices, ps.faces, radius=0.025, normal_weighting=weighting)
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
