"""Zernike basis and magnitudes (thesis 4.1, eqs 4.1-4.3) against analytic expectations."""
import numpy as np
import pytest

from core.sample.heightmap import cell_coordinates, disc_mask
from core.sample.zernike import (magnitudes, moments, radial_polynomial, zernike_basis,
                                 zernike_indices, zernike_polynomial)


def test_counts():
    assert len(zernike_indices(8)) == 25
    assert int(disc_mask(16).sum()) == 208
    assert zernike_basis(16, 8).shape == (25, 256)


def test_radial_polynomial_closed_forms():
    rho = np.linspace(0, 1, 11)
    assert np.allclose(radial_polynomial(2, 0, rho), 2 * rho ** 2 - 1)
    assert np.allclose(radial_polynomial(4, 0, rho), 6 * rho ** 4 - 6 * rho ** 2 + 1)
    assert np.allclose(radial_polynomial(3, 1, rho), 3 * rho ** 3 - 2 * rho)
    assert np.allclose(radial_polynomial(8, 8, rho), rho ** 8)
    # R_pq(1) = 1 for every (p, q)
    assert np.allclose([radial_polynomial(p, q, 1.0) for p, q in zernike_indices(8)], 1.0)


def _gram(grid):
    """Discrete <V_a, V_b> * (p_a+1)/pi over the disc cells: identity in the continuum."""
    basis = zernike_basis(grid, 8)  # (p+1)/pi conj(V) dA
    c = cell_coordinates(grid)
    x, y = np.tile(c, grid), np.repeat(c, grid)
    v = np.array([zernike_polynomial(p, q, x, y) for p, q in zernike_indices(8)])
    return basis @ v.T


def test_discrete_orthogonality_bounded():
    # measured max |G - I|: 0.265 on the 16x16 grid (208 cells; the disc's staircase boundary),
    # 0.031 at 64x64, 0.0028 at 256x256: it converges with the grid
    err16 = np.abs(_gram(16) - np.eye(25)).max()
    err64 = np.abs(_gram(64) - np.eye(25)).max()
    err256 = np.abs(_gram(256) - np.eye(25)).max()
    assert err16 < 0.3
    assert err64 < err16 and err256 < err64
    assert err256 < 0.01
    # low orders (p <= 4) are close already at 16x16
    low = [k for k, (p, q) in enumerate(zernike_indices(8)) if p <= 4]
    g = _gram(16)[np.ix_(low, low)]
    assert np.abs(g - np.eye(len(low))).max() < 0.2


def _field(x, y):
    """An asymmetric analytic heightmap (two Gaussians and a tilt), in units of eps."""
    return (0.5 * np.exp(-((x - 0.35) ** 2 + (y - 0.1) ** 2) / 0.08)
            - 0.3 * np.exp(-((x + 0.3) ** 2 + (y + 0.4) ** 2) / 0.05) + 0.1 * x)


def _sampled(grid, angle):
    c = cell_coordinates(grid)
    x, y = np.meshgrid(c, c)  # x along columns (u), y along rows (v)
    ca, sa = np.cos(angle), np.sin(angle)
    f = _field(ca * x + sa * y, -sa * x + ca * y)  # f rotated by +angle
    return np.where(disc_mask(grid), f, np.nan)


@pytest.mark.parametrize("angle", [0.3, 1.0, np.pi / 2, 2.5, 4.0])
def test_rotation_invariance_of_magnitudes(angle):
    basis = zernike_basis(16, 8)
    m0 = magnitudes(_sampled(16, 0.0)[None], basis)[0]
    m1 = magnitudes(_sampled(16, angle)[None], basis)[0]
    rel = np.linalg.norm(m1 - m0) / np.linalg.norm(m0)
    # measured: 0 for a quarter turn (the grid's own symmetry), <= 0.047 over 50 angles
    assert rel < (1e-5 if np.isclose(angle, np.pi / 2) else 0.06)
    # the complex moments themselves rotate: z' = z exp(-i q angle) (continuum identity)
    z0 = moments(_sampled(64, 0.0)[None], zernike_basis(64, 8))[0]
    z1 = moments(_sampled(64, angle)[None], zernike_basis(64, 8))[0]
    q = np.array([q for _, q in zernike_indices(8)])
    assert np.abs(z1 - z0 * np.exp(-1j * q * angle)).max() < 0.02 * np.abs(z0).max()


def test_different_shapes_are_farther_than_rotations():
    basis = zernike_basis(16, 8)
    m0 = magnitudes(_sampled(16, 0.0)[None], basis)[0]
    m1 = magnitudes(_sampled(16, 1.0)[None], basis)[0]
    c = cell_coordinates(16)
    x, y = np.meshgrid(c, c)
    other = np.where(disc_mask(16), 0.5 * np.exp(-(x ** 2 + y ** 2) / 0.1), np.nan)
    m2 = magnitudes(other[None], basis)[0]
    assert np.linalg.norm(m2 - m0) > 5 * np.linalg.norm(m1 - m0)


def test_constant_and_misses():
    basis = zernike_basis(16, 8)
    ones = np.where(disc_mask(16), 1.0, np.nan)
    z = moments(ones[None], basis)[0]
    # z_00 of f = 1: (1/pi) * (disc cell area) = 208 * (2/16)^2 / pi (exact for the discretisation)
    assert np.isclose(z[0].real, 208 * (2 / 16) ** 2 / np.pi, rtol=1e-6)
    # misses (NaN) count as 0 and signed heights keep their sign (no mahotas-style clipping)
    h = _sampled(16, 0.0)
    holed = h.copy()
    holed[2:5, 3:9] = np.nan
    zeroed = np.where(np.isnan(holed) & disc_mask(16), 0.0, holed)
    assert np.allclose(magnitudes(holed[None], basis), magnitudes(zeroed[None], basis))
    assert np.allclose(moments(-h[None], basis), -moments(h[None], basis), atol=1e-6)
    # scale: heights / scale
    assert np.allclose(magnitudes(3 * h[None], basis, scale=3.0), magnitudes(h[None], basis),
                       atol=1e-6)
