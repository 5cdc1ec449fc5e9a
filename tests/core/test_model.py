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


# ---------------------------------------------------------------------------- regular grids
def test_regular_grid_counts_and_box_without_tetrahedra():
    """info() and the box are computed; they agree with the tetrahedra when those are built."""
    dims, spacing, origin = (6, 5, 4), (0.5, 2.0, 1.5), (-1.0, 2.0, 0.25)
    g = RegularVolume(dims, spacing, origin, np.arange(120.0), field_name="f")
    d = g.info()
    nx, ny, nz = dims
    assert (d["vertices"], d["cells"], d["tetrahedra"]) == (120, 5 * 4 * 3, 5 * 5 * 4 * 3)
    assert d["boundary_faces"] == 6 and d["grid_dims"] == list(dims) and d["spacing"] == list(spacing)
    tv = g.to_tets()
    assert tv.n_tets == g.n_tets and tv.degenerate_removed == 0 and tv.reoriented == 0
    quads = 2 * ((nx - 1) * (ny - 1) + (ny - 1) * (nz - 1) + (nx - 1) * (nz - 1))
    assert len(tv.boundary_faces) == 2 * quads  # each boundary quad of the split is 2 triangles
    np.testing.assert_allclose(g.bbox, tv.bbox)
    verts, faces = g.boundary_surface()
    assert verts.shape == (8, 3) and faces.shape == (6, 4)
    p = verts.astype(np.float64)
    ext = np.array(spacing) * (np.array(dims) - 1)
    area = 0.0
    centre = p.mean(axis=0)
    for q in faces:  # planar, outward, the box's faces
        a, b, c, e = p[q]
        n = np.cross(b - a, c - a)
        assert np.dot(n, (a + c) / 2 - centre) > 0 and abs(np.dot(np.cross(c - a, e - a), n)) > 0
        area += np.linalg.norm(n)
    assert np.isclose(area, 2 * (ext[0] * ext[1] + ext[1] * ext[2] + ext[0] * ext[2]))


def test_regular_grid_normalized_matches_its_tetrahedra():
    g = RegularVolume((5, 4, 3), (0.3, 0.7, 1.1), (10.0, -4.0, 2.0), np.arange(60.0) ** 1.5)
    n = g.normalized()
    t = g.to_tets().normalized()
    np.testing.assert_allclose(n.center, t.center) and np.isclose(n.scale, t.scale)
    np.testing.assert_allclose(n.point_positions(), t.positions, atol=1e-6)  # float32 data rounding
    np.testing.assert_allclose(n.normalized_scalars, t.normalized_scalars)
    assert np.abs(n.bbox).max() == pytest.approx(1.0)
    tn = n.to_tets()  # a normalised grid's tetrahedra keep the map back to the data
    np.testing.assert_allclose(tn.center, n.center) and tn.scale == n.scale
    s2 = g.with_scalars(np.zeros(60), scalar_range=(0.0, 5.0))
    assert s2.scalar_range == (0.0, 5.0) and s2.same_grid(g) and not s2.same_grid(n)
    with pytest.raises(VolumeError, match="expected 60 scalars"):
        g.with_scalars(np.zeros(59))


def test_time_series_of_grids_and_meshes():
    g = RegularVolume((3, 3, 3), (1, 1, 1), (0, 0, 0), np.zeros(27), name="g")
    frames = [g.with_scalars(np.full(27, float(k))) for k in range(3)]
    ts = TimeSeries.from_volumes(frames)
    assert isinstance(ts.mesh, RegularVolume) and len(ts) == 3 and ts.scalar_range == (0.0, 2.0)
    f2 = ts.frame(2)
    assert isinstance(f2, RegularVolume) and f2.scalars[0] == 2.0 and f2.scalar_range == (0.0, 2.0)
    moved = RegularVolume((3, 3, 3), (1, 1, 1), (0.5, 0, 0), np.zeros(27))
    ts2 = TimeSeries.from_volumes([g, moved])
    assert ts2.mesh is None and len(ts2.volumes) == 2
    p, t, s = _random_mesh(seed=5)
    a, b = TetVolume.from_arrays(p, t, s), TetVolume.from_arrays(p, t, 2 * s)
    assert TimeSeries.from_volumes([a, b]).mesh is a
    c = TetVolume.from_arrays(p + 1, t, s)
    assert TimeSeries.from_volumes([a, c]).mesh is None


def test_grids_without_cells_name_the_file():
    for dims in ((1, 1, 1), (2, 2, 1), (5, 1, 4)):
        with pytest.raises(VolumeError, match=r"^g\.raw: a grid of .* has no cells"):
            RegularVolume(dims, (1, 1, 1), (0, 0, 0), np.zeros(int(np.prod(dims))), source="g.raw")
    from core.volume.model import CurvilinearVolume

    with pytest.raises(VolumeError, match=r"^c\.vts: a grid of 2x2x1 points has no cells"):
        CurvilinearVolume((2, 2, 1), np.zeros((4, 3)), np.zeros(4), source="c.vts")


# ---------------------------------------------------------------------------- valid values
def test_float32_rules_for_coordinates_and_scalars():
    """Valid: finite in float32 and, once normalised, cells that float32 can still resolve;
    magnitudes above sqrt(float32 max) warn (suspicious), beyond float32 are refused."""
    from core.volume.model import FLOAT32_SUSPICIOUS

    s = np.arange(27.0)
    with pytest.raises(VolumeError, match=r"^a\.vti: grid corners reach .*beyond float32"):
        RegularVolume((3, 3, 3), (2e38, 1, 1), (0, 0, 0), s, source="a.vti")
    with pytest.warns(UserWarning, match="grid corners reach 2e\\+30: suspicious"):
        RegularVolume((3, 3, 3), (1e30, 1e30, 1e30), (0, 0, 0), s, source="a.vti")
    with pytest.raises(VolumeError, match="NaN or infinite, or beyond float32"):
        RegularVolume((3, 3, 3), (1, 1, 1), (0, 0, 0), np.where(s == 3, 1e39, s), source="a.vti")
    with pytest.warns(UserWarning, match="scalar values reach 3e\\+38: suspicious"):
        g = RegularVolume((3, 3, 3), (1, 1, 1), (0, 0, 0), np.where(s == 3, 3e38, s), source="a.vti")
    ns = g.normalized_scalars  # computed in float64: no overflow of s - lo
    assert np.all(np.isfinite(ns)) and ns.max() == 1.0 and ns.min() == 0.0
    with pytest.raises(VolumeError, match="below float32's resolution"):
        RegularVolume((3, 3, 3), (1, 1, 1), (1e30, 0, 0), s, source="a.vti")
    p, t, sc = _random_mesh(seed=2)
    q = p.copy()
    q[7] = [1e30, 0, 0]  # one corrupt coordinate: the others collapse once normalised
    with pytest.raises(VolumeError, match=r"^m\.vtk: .* tetrahedra are smaller than .*a coordinate is probably corrupt"):
        TetVolume.from_arrays(q, t, sc, source="m.vtk")
    # a cell 1e-7 across near 0 (where float32 resolves it) in a volume 1 across: it collapses
    # once the volume is centred and scaled into [-1, 1]
    big = np.vstack([p, 1e-3 + 1e-7 * np.vstack([np.zeros(3), np.eye(3)])])
    tt = np.vstack([t, [[60, 61, 62, 63]]])
    with pytest.warns(UserWarning, match="1 of .* tetrahedra are smaller .*; dropped"):
        v = TetVolume.from_arrays(big, tt, np.append(sc, [0, 0, 0, 0]), source="m.vtk")
    assert v.n_tets == len(t) and v.degenerate_removed >= 1
    with pytest.raises(VolumeError, match="vertex positions reach .*beyond float32"):
        TetVolume.from_arrays(np.where(p == p[0, 0], 1e39, p), t, sc)
    assert FLOAT32_SUSPICIOUS == pytest.approx(1.8446743e19, rel=1e-6)


def test_folded_structured_grid_is_refused():
    """A curvilinear grid read with its dimensions in the wrong order (same point count) folds
    over itself; a grid with one folded cell loads with a warning."""
    from core.volume.model import CurvilinearVolume

    dims = (6, 5, 4)
    g = RegularVolume(dims, (1, 1, 1), (0, 0, 0), np.zeros(120))
    pts = g.point_positions().astype(np.float64)
    pts[:, 1] += 0.3 * np.sin(pts[:, 0])  # curvilinear
    with pytest.raises(VolumeError, match=r"^x\.bin: the 5x6x4 grid folds over itself: .*dimensions in the right order"):
        CurvilinearVolume((5, 6, 4), pts, np.zeros(120), source="x.bin").to_tets()
    assert CurvilinearVolume(dims, pts, np.zeros(120)).to_tets().reoriented == 0
    big = RegularVolume((30, 30, 30), (1, 1, 1), (0, 0, 0), np.zeros(27000)).point_positions().astype(np.float64)
    i = 15 + 30 * (15 + 30 * 15)
    big[i] += [1.6, 0, 0]  # one point pushed through its neighbour: a few cells invert
    with pytest.warns(UserWarning, match="folds over itself: .*; rendered as they are"):
        CurvilinearVolume((30, 30, 30), big, np.zeros(27000), source="y.vts").to_tets()


def test_memory_is_checked_before_tetrahedralizing(monkeypatch):
    import core.volume.memory as memory

    monkeypatch.setattr(memory, "available_memory", lambda: 10_000_000)
    g = RegularVolume((120, 120, 130), (1, 1, 1), (0, 0, 0), np.zeros(120 * 120 * 130, np.float32), source="ct.nhdr")
    assert g.info()["tetrahedra"] == 9133845  # the grid itself is fine
    with pytest.raises(VolumeError, match=r"^ct\.nhdr: splitting the 120x120x130 grid into 9,133,845 "
                                          r"tetrahedra needs 3\.3 GB, more than the 10\.0 MB of memory available"):
        g.to_tets()


def test_available_memory_sees_the_address_space_limit():
    import subprocess
    import sys

    code = ("import resource, sys; sys.path.insert(0, %r)\n"
            "from core.volume.memory import available_memory, _proc_kb\n"
            "vm = _proc_kb('/proc/self/status', ('VmSize',)).get('VmSize', 0)\n"
            "resource.setrlimit(resource.RLIMIT_AS, (vm + (300 << 20), resource.RLIM_INFINITY))\n"
            "print(available_memory())" % str(__import__("pathlib").Path(__file__).resolve().parents[2]))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    if not sys.platform.startswith("linux"):
        pytest.skip("the address-space accounting reads /proc")
    assert out.returncode == 0, out.stderr
    left = int(out.stdout)
    assert 200 << 20 < left <= 300 << 20
