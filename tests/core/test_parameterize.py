"""Parameterization (thesis 4.2, Floater mean value coordinates) and its propagation."""
import numpy as np
import pytest
from scipy.spatial import Delaunay

from core.sample.parameterize import (ParameterizationError, boundary_loops, harmonic_solve,
                                      mean_value_parameterization, mean_value_weights,
                                      propagate_parameterization, xatlas_parameterization)
from core.sample.propagate import exemplar_region
from sample_exact import exact_space


def planar_disc(n=400, seed=0):
    rng = np.random.default_rng(seed)
    k = 40
    t = np.linspace(0, 2 * np.pi, k, endpoint=False)
    bnd = np.stack([np.cos(t), 0.7 * np.sin(t)], axis=1)  # an ellipse: boundary is not a circle
    inner = rng.uniform(-1, 1, (n * 2, 2))
    inner = inner[(inner[:, 0] ** 2 + (inner[:, 1] / 0.7) ** 2) < 0.85][:n]
    pts = np.concatenate([bnd, inner])
    tri = Delaunay(pts).simplices
    a, b, c = pts[tri[:, 0]], pts[tri[:, 1]], pts[tri[:, 2]]
    cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    tri[cross < 0] = tri[cross < 0][:, [0, 2, 1]]
    return np.column_stack([pts, np.zeros(len(pts))]), tri


def signed_areas(uv, faces):
    a, b, c = uv[faces[:, 0]], uv[faces[:, 1]], uv[faces[:, 2]]
    return (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]


def test_mvc_reproduces_linear_functions_on_planar_meshes():
    V, F = planar_disc()
    loop = boundary_loops(F)[0]
    A = np.array([[0.8, -0.3], [0.2, 1.1]])
    b = np.array([0.4, -0.7])
    target = V[:, :2] @ A.T + b
    out = harmonic_solve(mean_value_weights(V, F), loop, target[loop])
    assert np.abs(out - target).max() < 1e-9


def test_mvc_disc_boundary_on_circle_and_no_flips():
    V, F = planar_disc(seed=3)
    # lift into a curved patch (still a disc), so the check is not only planar
    V = V.copy()
    V[:, 2] = 0.3 * np.sin(2 * V[:, 0]) * np.cos(V[:, 1])
    uv = mean_value_parameterization(V, F)
    loop = boundary_loops(F)[0]
    assert np.allclose(np.linalg.norm(uv[loop], axis=1), 1.0, atol=1e-12)
    inner = np.setdiff1d(np.arange(len(V)), loop)
    assert np.all(np.linalg.norm(uv[inner], axis=1) < 1.0)
    assert np.all(signed_areas(uv, F) > 0)
    # arc length: boundary parameter gaps proportional to boundary edge lengths
    seg = np.linalg.norm(V[np.roll(loop, -1)] - V[loop], axis=1)
    ang = np.diff(np.unwrap(np.arctan2(uv[loop, 1], uv[loop, 0])))
    assert np.allclose(ang / (2 * np.pi), seg[:-1] / seg.sum(), atol=1e-9)


def test_closed_mesh_is_rejected():
    import trimesh
    m = trimesh.creation.icosphere(2)
    with pytest.raises(ParameterizationError):
        mean_value_parameterization(m.vertices, m.faces)


def test_xatlas_alternative_runs():
    V, F = planar_disc(n=150)
    uv, seams = xatlas_parameterization(V, F)
    assert np.all(np.isfinite(uv)) and np.abs(uv).max() <= 1.0 + 1e-9


@pytest.fixture(scope="module")
def scene():
    return exact_space(n_copies=5, seed=2)


def test_propagated_uvs_on_exact_copies_match_exemplar(scene):
    space, g, info = scene
    cm = info["copy_map"]
    ex = exemplar_region(space, info["centres"][0], radius=info["region_radius"])
    uv, plan = propagate_parameterization(space, ex, info["centres"][1:])
    inside = np.isin(cm[0], ex.vertices)
    ref = uv[cm[0][inside]]
    assert np.all(np.isfinite(ref)) and np.abs(np.linalg.norm(ref, axis=1)).max() <= 1 + 1e-9
    worst = 0.0
    for c in range(1, cm.shape[0]):
        got = uv[cm[c][inside]]
        worst = max(worst, float(np.linalg.norm(got - ref, axis=1).max()))
    assert worst < 0.05, worst
    # vertices outside every region have no UV
    covered = np.zeros(space.n_vertices, dtype=bool)
    covered[ex.vertices] = True
    covered[plan.vertices] = True
    assert np.all(np.isnan(uv[~covered]))


def test_exemplar_uvs_from_corners_seams_and_degenerate_layouts():
    """Per-corner UVs of a planar disc (corner = one entry per face corner, as a UV map stores
    them): without a seam they become the per-vertex UVs written; a seam (one vertex given two
    UVs), a corner without UV or a collapsed layout give None (the operator then parameterizes)."""
    from types import SimpleNamespace

    from core.sample.parameterize import exemplar_uvs_from_corners

    V, F = planar_disc(n=200)
    n = len(V)
    exemplar = SimpleNamespace(vertices=np.arange(n), faces=F)
    truth = V[:, :2] * [0.5, 0.25] + [0.5, 0.5]  # any injective per-vertex layout
    corners = F.ravel()
    uv = truth[corners]
    got = exemplar_uvs_from_corners(n, exemplar, corners, uv)
    np.testing.assert_array_equal(got, truth)
    # a vertex outside the region gets NaN, and corners of dropped vertices (-1) are ignored
    part = SimpleNamespace(vertices=np.unique(F[:50]), faces=F[:50])
    got = exemplar_uvs_from_corners(n, part, np.where(np.arange(len(corners)) % 7 == 0, -1,
                                                      corners), uv)
    outside = np.setdiff1d(np.arange(n), part.vertices)
    assert got is not None and np.all(np.isnan(got[outside]))
    # a seam: one corner of vertex F[0, 0] moved far away in UV
    seam = uv.copy()
    seam[0] += 0.3
    assert exemplar_uvs_from_corners(n, exemplar, corners, seam) is None
    # within the tolerance it is not a seam
    seam = uv.copy()
    seam[0] += 1e-8
    assert exemplar_uvs_from_corners(n, exemplar, corners, seam) is not None
    # a corner without UV (NaN) leaves a region triangle without UV at one vertex only if that
    # vertex has no other corner: drop all corners of one vertex
    missing = uv.copy()
    missing[corners == F[0, 0]] = np.nan
    assert exemplar_uvs_from_corners(n, exemplar, corners, missing) is None
    # a collapsed layout (every UV the same, as a fresh unwrapped map can be) is not usable
    assert exemplar_uvs_from_corners(n, exemplar, corners, np.zeros_like(uv)) is None
    # no UV at all for the region
    assert exemplar_uvs_from_corners(n, exemplar, np.full(len(corners), -1), uv) is None
    with pytest.raises(ParameterizationError):
        exemplar_uvs_from_corners(n, exemplar, corners, uv[:-1])
