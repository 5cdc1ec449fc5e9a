"""Partial pre-integration (thesis 2.1.1; notes.md): psi against brute-force quadrature, the
table's corner values and axis order, and one cell's colour/opacity against direct numerical
integration of the emission-absorption integral (thesis eq 2.1)."""
import numpy as np
from scipy import integrate

from core.volume.psi_table import integrate_segment, lookup_psi, psi, psi_table
from core.volume.transfer_function import TransferFunction


def quad_psi(tf, tb):
    f = lambda s: np.exp(-(tf * s + (tb - tf) * s * s / 2))  # noqa: E731
    return integrate.quad(f, 0, 1, epsabs=1e-14, epsrel=1e-12, limit=400, points=[0.001, 0.01, 0.1])[0]


def test_psi_against_quadrature():
    rng = np.random.default_rng(0)
    scale = rng.choice([1e-8, 1e-4, 0.1, 1, 10, 100, 1000], 400)
    tf = rng.exponential(1, 400) * scale
    tb = rng.exponential(1, 400) * rng.choice([1e-8, 1e-4, 0.1, 1, 10, 100, 1000], 400)
    tb[:40] = tf[:40]  # equal attenuations
    tb[40:80] = tf[40:80] * (1 + 1e-9)  # nearly equal
    tf[80:90] = 0
    tb[90:100] = 0
    got = psi(tf, tb)
    ref = np.array([quad_psi(a, b) for a, b in zip(tf, tb)])
    assert np.abs(got - ref).max() <= 1e-5
    assert np.abs(got - ref).max() <= 1e-9  # in fact near machine precision
    # limits: psi(t, t) = (1 - e^-t) / t; large values stay finite and positive
    t = np.array([1e-12, 1e-3, 1.0, 50.0, 1e6])
    np.testing.assert_allclose(psi(t, t), -np.expm1(-t) / t, rtol=1e-10)
    big = psi(np.array([1e8, 0, 1e8, 3e5]), np.array([0, 1e8, 1e8, 1e9]))
    assert np.all(np.isfinite(big)) and np.all(big > 0)
    np.testing.assert_allclose(big[:3], [1e-8, np.sqrt(np.pi / 2e8), 1e-8], rtol=1e-6)


def test_psi_table_corners_and_axes():
    T = psi_table(512)
    assert T.shape == (512, 512) and T.dtype == np.float32
    assert abs(T[0, 0] - 1.0) < 1e-7
    # row = gamma_back, column = gamma_front (notes.md corner facts)
    assert abs(T[511, 0] - 0.0554) < 5e-4  # gamma_f = 0, gamma_b = 511/512
    assert abs(T[0, 511] - 0.00196) < 2e-5  # gamma_f = 511/512, gamma_b = 0
    rng = np.random.default_rng(2)
    jb, jf = rng.integers(0, 512, 50), rng.integers(0, 512, 50)
    t = lambda g: g / (1 - g)  # noqa: E731
    ref = [quad_psi(t(f / 512), t(b / 512)) for f, b in zip(jf, jb)]
    np.testing.assert_allclose(T[jb, jf], ref, atol=1e-6)
    # the GPU-style lookup reproduces exact psi closely between texels
    tf = rng.exponential(2, 2000)
    tb = rng.exponential(2, 2000)
    assert np.abs(lookup_psi(T, tf, tb) - psi(tf, tb)).max() < 2e-3


def brute_segment(sf, sb, l, tf, n=200001):
    """Direct quadrature of L = int tau C exp(-int tau) dx along the segment (thesis eq 2.1)."""
    x = np.linspace(0, l, n)
    s = sf + (sb - sf) * x / l
    rgb, tau = tf.sample(s)
    depth = integrate.cumulative_trapezoid(tau, x, initial=0)
    trans = np.exp(-depth)
    L = integrate.simpson(tau[:, None] * rgb * trans[:, None], x=x, axis=0)
    return np.append(L, 1 - trans[-1])


def test_single_cell_against_emission_absorption_integral():
    # a TF whose colour and attenuation are linear in the scalar (alpha chosen per entry so that
    # tau = -ln(1 - a) / unit_distance is linear: a = 1 - exp(-tau * unit_distance))
    base = TransferFunction.from_points([(0.0, (1.0, 0.2, 0.0), 0.0), (1.0, (0.0, 0.6, 1.0), 0.0)])
    s = np.arange(256) / 255
    rgba = base.rgba.copy()
    rgba[:, 3] = 1 - np.exp(-(0.5 + 5.0 * s) * 0.5)
    tf = TransferFunction(rgba, unit_distance=0.5)
    for sf, sb, l in [(0.25, 0.75, 0.4), (0.75, 0.25, 0.4), (0.3, 0.31, 2.0), (0.5, 0.5, 0.7), (0.7, 0.3, 0.05)]:
        got = integrate_segment(sf, sb, l, tf)
        ref = brute_segment(sf, sb, l, tf)
        np.testing.assert_allclose(got, ref, atol=1e-5)
    # vectorised, and with the table lookup as the GPU does it
    sf = np.array([0.25, 0.6])
    sb = np.array([0.7, 0.3])
    l = np.array([0.3, 1.2])
    got = integrate_segment(sf, sb, l, tf, psi_tab=psi_table(512))
    ref = np.stack([brute_segment(a, b, c, tf) for a, b, c in zip(sf, sb, l)])
    np.testing.assert_allclose(got, ref, atol=3e-3)
    # empty segment and transparent TF
    np.testing.assert_allclose(integrate_segment(0.5, 0.5, 0.0, tf), 0, atol=1e-12)
