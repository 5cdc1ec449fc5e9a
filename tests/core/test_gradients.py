"""Per-vertex gradients (thesis 2.1, 3.4): exact for linear fields, on meshes and grids."""
import numpy as np
import pytest

from core.volume.gradients import grid_gradients, tet_gradients, vertex_gradients, with_gradients
from core.volume.io import load_tet_volume
from core.volume.model import RegularVolume, TetVolume, VolumeError
from core.volume.tetrahedralize import grid_to_tets

DATA = __import__("pathlib").Path(__file__).resolve().parents[2] / "sample_data"
G = np.array([0.7, -1.3, 2.1])


def test_linear_field_on_a_jittered_grid_is_exact():
    rng = np.random.default_rng(0)
    dims = (5, 4, 6)
    nx, ny, nz = dims
    z, y, x = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    p = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1) + rng.uniform(-0.2, 0.2, (nx * ny * nz, 3))
    s = p @ G + 3.0
    vol = TetVolume.from_arrays(p, grid_to_tets(dims), s)
    # scalars are stored as float32: the expected error is float32 rounding over unit edges
    g = vertex_gradients(vol)
    assert g.shape == (vol.n_vertices, 3) and g.dtype == np.float32
    assert np.allclose(g, G, atol=2e-4)
    gt, det = tet_gradients(vol.positions, vol.tets, vol.scalars)
    assert np.allclose(gt, G, atol=2e-4) and np.all(det > 0)


def test_linear_field_on_a_real_mesh():
    vol = load_tet_volume(DATA / "spx.vtk")
    p = vol.positions.astype(np.float64)
    lin = TetVolume.from_arrays(p, vol.tets, p @ G)
    g = with_gradients(lin).gradients
    assert np.allclose(g, G, atol=1e-3)


def test_weighting_is_by_volume():
    """Two tetrahedra sharing vertex 0 with different constant gradients."""
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -3]], float)
    tets = np.array([[0, 1, 2, 3], [0, 2, 1, 4]])
    s = np.array([0.0, 0.0, 0.0, 1.0, 1.0])  # gradient (0,0,1) in tet 0, (0,0,-1/3) in tet 1
    g = vertex_gradients(positions=p, tets=tets, scalars=s)
    v0, v1 = 1 / 6, 3 / 6
    expect = (v0 * 1.0 + v1 * (-1 / 3)) / (v0 + v1)
    assert np.allclose(g[0], [0, 0, expect])
    assert np.allclose(g[3], [0, 0, 1]) and np.allclose(g[4], [0, 0, -1 / 3])


def test_grid_gradients_linear():
    dims, spacing = (4, 5, 3), (0.5, 2.0, 1.5)
    vol = RegularVolume(dims, spacing, (1.0, 2.0, 3.0), np.zeros(60))
    s = vol.point_positions().astype(np.float64) @ G
    vol = RegularVolume(dims, spacing, (1.0, 2.0, 3.0), s)
    assert np.allclose(grid_gradients(vol), G, atol=1e-4)


def test_missing_input():
    with pytest.raises(VolumeError):
        vertex_gradients(positions=np.zeros((4, 3)))
