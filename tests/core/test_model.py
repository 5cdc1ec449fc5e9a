"""core.volume.model: validation, degenerate/inverted cells, adjacency and boundary orientation."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import Delaunay

from core.volume.model import TET_FACES, RegularVolume, TetVolume, TimeSeries, VolumeError, signed_volumes


def _random_mesh(n=60, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.random((n, 3))
    return p, Delaunay(p).simplices, rng.random(n)


def test_faces_point_outward_for_positive_tets():
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    assert signed_volumes(p, np.array([[0, 1, 2, 3]]))[0] > 0
    for i, f in enumerate(TET_FACES):
        a, b, c = p[f]
        normal = np.cross(b - a, c - a)
        assert np.dot(normal, p[i] - a) < 0, f"face {i} points towards its opposite vertex"


def test_boundary_of_convex_hull_is_outward_and_closed():
    p, t, s = _random_mesh()
    v = TetVolume.from_arrays(p, t, s)
    hull = Delaunay(p).convex_hull
    assert {tuple(sorted(f)) for f in v.boundary_faces.tolist()} == {tuple(sorted(f)) for f in hull.tolist()}
    centre = p.mean(axis=0)
    tri = v.positions[v.boundary_faces].astype(float)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(np.einsum("ij,ij->i", normal, tri.mean(axis=1) - centre) > 0)
    # every boundary triangle belongs to the tet that owns it
    own = v.tets[v.boundary_face_tets]
    assert all(set(f) <= set(o) for f, o in zip(v.boundary_faces.tolist(), own.tolist()))


def test_adjacency_is_symmetric_and_matches_shared_faces():
    p, t, s = _random_mesh(seed=1)
    v = TetVolume.from_arrays(p, t, s)
    adj = v.face_adjacency
    for ti in range(v.n_tets):
        for i in range(4):
            n = adj[ti, i]
            if n < 0:
                continue
            shared = set(v.tets[ti]) - {v.tets[ti, i]}
            assert shared <= set(v.tets[n])
            assert ti in adj[n]


def test_degenerate_dropped_inverted_reoriented_and_counted():
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]], float)
    tets = np.array([[0, 1, 2, 3], [1, 2, 4, 3], [0, 1, 4, 2]])  # ok, inverted, flat
    v = TetVolume.from_arrays(p, tets, np.arange(5.0))
    assert v.n_tets == 2 and v.degenerate_removed == 1 and v.reoriented == 1
    assert np.all(signed_volumes(v.positions, v.tets) > 0)


@pytest.mark.parametrize("bad, match", [
    (dict(tets=[[0, 1, 2, 9]]), "out of range"),
    (dict(scalars=[0.0, 1.0, np.nan, 0.0]), "NaN"),
    (dict(scalars=[0.0, 1.0]), "expected 4 scalars"),
    (dict(positions=[[0, 0, 0], [1, 0, 0], [0, 1, 0]]), "out of range"),
])
def test_bad_input_names_the_file(bad, match):
    args = dict(positions=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], tets=[[0, 1, 2, 3]], scalars=[0, 1, 2, 3.0])
    args.update(bad)
    with pytest.raises(VolumeError, match=match) as err:
        TetVolume.from_arrays(args["positions"], args["tets"], args["scalars"], source="bad.vtk")
    assert "bad.vtk" in str(err.value)


def test_masking_nonfinite_scalars_on_request():
    with pytest.warns(UserWarning):
        v = TetVolume.from_arrays(np.eye(4)[:, :3], [[0, 1, 2, 3]], [1.0, np.inf, 2.0, 3.0], mask_nonfinite=True)
    assert v.scalars[1] == 1.0


def test_normalized_maps_back_to_data():
    p, t, s = _random_mesh(seed=2)
    v = TetVolume.from_arrays(p * 7 + 3, t, s)
    n = v.normalized()
    assert np.abs(n.positions).max() <= 1.0 + 1e-6 and np.isclose(np.abs(n.positions).max(axis=0).max(), 1.0, atol=1e-5)
    np.testing.assert_allclose(n.positions * n.scale + n.center, v.positions, atol=1e-5)


def test_regular_volume_and_time_series():
    r = RegularVolume((3, 4, 5), (1.0, 2.0, 0.5), (0.0, 0.0, 0.0), np.arange(60.0))
    assert r.values.shape == (5, 4, 3) and r.values[4, 3, 2] == 59
    pts = r.point_positions()
    np.testing.assert_allclose(pts[59], [2.0, 6.0, 2.0])
    with pytest.raises(VolumeError, match="needs 60 values"):
        RegularVolume((3, 4, 5), (1, 1, 1), (0, 0, 0), np.arange(59.0), source="x.raw")
    p, t, s = _random_mesh(seed=3)
    mesh = TetVolume.from_arrays(p, t, s)
    series = TimeSeries(mesh=mesh, scalars=[s, s * 2, s * 3])
    assert len(series) == 3 and series.scalar_range == (float(s.min()), float(3 * s.max()))
    f2 = series.frame(2)
    np.testing.assert_allclose(f2.scalars, s * 3, rtol=1e-6)
    assert f2.scalar_range == series.scalar_range
