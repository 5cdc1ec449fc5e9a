"""Partial pre-integration (Moreland & Angel 2004; thesis 2.1.1, eqs 2.2-2.3, and 3.2-3.4).

For a ray segment of thickness ``l`` whose attenuation varies linearly from ``tau_f`` (front, the
end nearer the eye) to ``tau_b`` and whose colour varies linearly from ``C_f`` to ``C_b``, the
emission-absorption integral of thesis eq 2.1 (glow proportional to attenuation) is exactly

    zeta  = exp(-(tau_f + tau_b) l / 2)                       (transparency)
    alpha = 1 - zeta
    C     = C_b (psi - zeta) + C_f (1 - psi)                   (premultiplied colour)
    psi(tf, tb) = int_0^1 exp(-(tf s + (tb - tf) s^2 / 2)) ds,  tf = tau_f l, tb = tau_b l

(integrate ``L = int C (-dT/dx) dx`` by parts: ``L = C_f - C_b zeta + (C_b - C_f) psi``).

:func:`psi` evaluates the integral in closed form; :func:`psi_table` builds the 2-D texture the
GPU renderers sample, indexed by ``gamma = t / (1 + t)``; :func:`integrate_segment` is the CPU
version of what the fragment shaders do.
"""
from __future__ import annotations

import numpy as np
from scipy import special

from .transfer_function import TransferFunction

_SQRT_PI = float(np.sqrt(np.pi))
#: Below this |a| = |tb - tf| / 2 a two-term series in ``a`` replaces the erf/Dawson forms.
_SMALL_A = 1e-6


def _e0(b):
    """int_0^1 exp(-b s) ds, stable for b -> 0."""
    out = np.ones_like(b)
    nz = b > 1e-12
    out[nz] = -np.expm1(-b[nz]) / b[nz]
    out[~nz] = 1.0 - b[~nz] / 2.0
    return out


def _e2(b):
    """int_0^1 s^2 exp(-b s) ds, stable for b -> 0 (series below b = 0.5)."""
    out = np.empty_like(b)
    small = b < 0.5
    bs = b[small]
    acc = np.zeros_like(bs)
    term = np.ones_like(bs)
    for n in range(0, 30):  # sum (-b)^n / (n! (n + 3))
        acc += term / (n + 3)
        term = term * (-bs) / (n + 1)
    out[small] = acc
    bl = b[~small]
    out[~small] = (2.0 - np.exp(-bl) * (bl * bl + 2 * bl + 2)) / bl**3
    return out


def psi(tf, tb) -> np.ndarray:
    """psi(tf, tb) = int_0^1 exp(-(tf s + (tb - tf) s^2 / 2)) ds for tf, tb >= 0 (vectorised,
    float64; thesis 2.1.1, Moreland & Angel's partial pre-integration).

    With ``a = (tb - tf) / 2``, ``b = tf``, ``zeta = exp(-(a + b))``:

    * ``a > 0``:  psi = sqrt(pi) / (2 sqrt a) [erfcx(y0) - zeta erfcx(y0 + sqrt a)],
      ``y0 = b / (2 sqrt a)`` (scaled complementary error function, no overflow);
    * ``a < 0``:  psi = [zeta D(u0 + sqrt|a|) - D(u0)] / sqrt|a| with Dawson's function
      ``D(x) = exp(-x^2) int_0^x exp(t^2) dt`` and ``u0 = -b / (2 sqrt|a|)`` (both terms bounded);
    * ``|a|`` tiny: psi = E0(b) - a E2(b) with E_k(b) = int_0^1 s^k e^{-bs} ds.
    """
    tf = np.asarray(tf, dtype=np.float64)
    tb = np.asarray(tb, dtype=np.float64)
    tf, tb = np.broadcast_arrays(tf, tb)
    shape = tf.shape
    tf = np.maximum(tf.ravel(), 0.0)
    tb = np.maximum(tb.ravel(), 0.0)
    a = (tb - tf) / 2.0
    b = tf
    out = np.empty_like(a)
    zeta = np.exp(-(tf + tb) / 2.0)

    pos = a > _SMALL_A
    if pos.any():
        sa = np.sqrt(a[pos])
        y0 = b[pos] / (2.0 * sa)
        out[pos] = _SQRT_PI / (2.0 * sa) * (special.erfcx(y0) - zeta[pos] * special.erfcx(y0 + sa))
    neg = a < -_SMALL_A
    if neg.any():
        sa = np.sqrt(-a[neg])
        u0 = -b[neg] / (2.0 * sa)
        u1 = u0 + sa
        # int_{u0}^{u1} e^{u^2} du * e^{-u0^2} / sqrt|a| = (e^{u1^2-u0^2} D(u1) - D(u0)) / sqrt|a|
        out[neg] = (zeta[neg] * special.dawsn(u1) - special.dawsn(u0)) / sa
    mid = ~(pos | neg)
    if mid.any():
        bm = b[mid]
        out[mid] = _e0(bm) - a[mid] * _e2(bm)
    return out.reshape(shape)


def gamma_to_thickness(gamma):
    """t(gamma) = gamma / (1 - gamma): the table's axis mapping (gamma = t / (1 + t))."""
    g = np.asarray(gamma, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return g / (1.0 - g)


def psi_table(resolution: int = 512) -> np.ndarray:
    """(R, R) float32 table ``T[jb, if] = psi(t(if / R), t(jb / R))`` (row = gamma_back,
    column = gamma_front), ``t(gamma) = gamma / (1 - gamma)``.

    As a GL texture (width = columns) it is sampled at ``(gamma_f + .5/R, gamma_b + .5/R)``.
    """
    r = int(resolution)
    if r < 2:
        raise ValueError(f"psi table resolution must be >= 2, got {resolution}")
    t = gamma_to_thickness(np.arange(r) / r)
    tb, tf = np.meshgrid(t, t, indexing="ij")
    return psi(tf, tb).astype(np.float32)


def lookup_psi(table: np.ndarray, tf, tb) -> np.ndarray:
    """Bilinear lookup in :func:`psi_table` as a GL ``LINEAR``/``CLAMP_TO_EDGE`` texture."""
    r = table.shape[0]
    gf = np.asarray(tf, dtype=np.float64)
    gb = np.asarray(tb, dtype=np.float64)
    gf = gf / (1.0 + gf)
    gb = gb / (1.0 + gb)
    # texcoord u = gamma + 0.5/R -> texel space u*R - 0.5 = gamma * R
    x = np.clip(gf * r, 0.0, r - 1.0)
    y = np.clip(gb * r, 0.0, r - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.int64), r - 2)
    y0 = np.minimum(np.floor(y).astype(np.int64), r - 2)
    wx, wy = x - x0, y - y0
    t = table.astype(np.float64)
    return ((t[y0, x0] * (1 - wx) + t[y0, x0 + 1] * wx) * (1 - wy)
            + (t[y0 + 1, x0] * (1 - wx) + t[y0 + 1, x0 + 1] * wx) * wy)


def integrate_segment(scalar_front, scalar_back, thickness, tf: TransferFunction, psi_tab=None) -> np.ndarray:
    """Premultiplied RGBA (..., 4) of ray segments by partial pre-integration (thesis 2.1.1).

    ``scalar_front`` / ``scalar_back`` are normalised scalars at the segment's ends (front =
    nearer the eye), ``thickness`` its length. Colour and attenuation are taken from the transfer
    function at the two ends (linear in between). ``psi_tab`` (a :func:`psi_table`) emulates
    the GPU lookup; without it psi is exact.
    """
    sf = np.asarray(scalar_front, dtype=np.float64)
    sb = np.asarray(scalar_back, dtype=np.float64)
    l = np.asarray(thickness, dtype=np.float64)
    sf, sb, l = np.broadcast_arrays(sf, sb, l)
    cf, tau_f = tf.sample(sf)
    cb, tau_b = tf.sample(sb)
    tfl = tau_f * l
    tbl = tau_b * l
    zeta = np.exp(-(tfl + tbl) / 2.0)
    p = psi(tfl, tbl) if psi_tab is None else lookup_psi(psi_tab, tfl, tbl)
    rgb = cb * (p - zeta)[..., None] + cf * (1.0 - p)[..., None]
    return np.concatenate([rgb, (1.0 - zeta)[..., None]], axis=-1)
