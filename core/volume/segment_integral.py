"""Stage 3 of the reference ray caster: the exact emission-absorption integral of ray segments
whose scalar is linear (thesis eq 2.1; 2.1.1 partial pre-integration).

Each segment (front scalar ``sf``, back scalar ``sb``, length ``l``) is split at every
transfer-function entry it crosses, so that attenuation and colour are linear in every piece;
each piece is integrated exactly with :func:`psi_table.psi` (closed form), and the pieces are
composited front to back. With ``step`` the pieces are instead cut to at most ``step`` and
sampled once at their midpoint (a Riemann sum, the cross-check of the exact integration).
"""
from __future__ import annotations

import numpy as np

from .psi_table import psi
from .transfer_function import TF_SIZE, TransferFunction


def _pieces(sf, sb, l, step):
    """Split segments (front scalar, back scalar, length) into pieces.

    Exact mode (step None): at every transfer-function entry crossing. Returns the segment index
    of each piece, and the piece's front/back scalar and length.
    """
    xf = np.clip(sf, 0.0, 1.0) * (TF_SIZE - 1)
    xb = np.clip(sb, 0.0, 1.0) * (TF_SIZE - 1)
    if step is None:
        lo, hi = np.minimum(xf, xb), np.maximum(xf, xb)
        k_lo = np.floor(lo).astype(np.int64) + 1
        k_hi = np.ceil(hi).astype(np.int64) - 1
        ncross = np.maximum(k_hi - k_lo + 1, 0)
    else:
        ncross = np.maximum(np.ceil(l / step).astype(np.int64), 1) - 1
    npieces = ncross + 1
    total = int(npieces.sum())
    seg = np.repeat(np.arange(len(sf)), npieces)
    first = np.cumsum(npieces) - npieces
    j = np.arange(total) - np.repeat(first, npieces)
    xf_s, xb_s, l_s, nc_s = xf[seg], xb[seg], l[seg], ncross[seg]
    if step is None:
        up = xb_s > xf_s
        klo, khi = k_lo[seg], k_hi[seg]
        span = np.where(xb_s != xf_s, xb_s - xf_s, 1.0)

        def boundary(jj):  # x at the jj-th boundary (0 = front end, nc+1 = back end)
            cross = np.where(up, klo + jj - 1, khi - (jj - 1)).astype(np.float64)
            return np.where(jj == 0, xf_s, np.where(jj == nc_s + 1, xb_s, cross))

        x0, x1 = boundary(j), boundary(j + 1)
        f0 = np.where(xb_s != xf_s, (x0 - xf_s) / span, 0.0)
        f1 = np.where(xb_s != xf_s, (x1 - xf_s) / span, 1.0)
        f0 = np.clip(f0, 0.0, 1.0)
        f1 = np.clip(f1, 0.0, 1.0)
    else:
        f0 = j / (nc_s + 1.0)
        f1 = (j + 1) / (nc_s + 1.0)
        x0 = xf_s + (xb_s - xf_s) * f0
        x1 = xf_s + (xb_s - xf_s) * f1
    return seg, first, x0, x1, (f1 - f0) * l_s


def _interp(table, x):
    i0 = np.minimum(np.floor(x).astype(np.int64), TF_SIZE - 2)
    w = (x - i0)[:, None]
    return table[i0] * (1.0 - w) + table[i0 + 1] * w


def integrate_segments(sf, sb, l, tf: TransferFunction, step=None):
    """Exact emission-absorption integral (thesis eq 2.1) of ray segments with linear scalar.

    Returns premultiplied colour (S, 3) and optical depth E (S,) (transparency ``exp(-E)``).
    """
    table = tf.table().astype(np.float64)
    seg, first, x0, x1, length = _pieces(sf, sb, l, step)
    if step is None:
        v0 = _interp(table, x0)
        v1 = _interp(table, x1)
        tfl = v0[:, 3] * length
        tbl = v1[:, 3] * length
        E = 0.5 * (tfl + tbl)
        zeta = np.exp(-E)
        p = psi(tfl, tbl)
        rgb = v1[:, :3] * (p - zeta)[:, None] + v0[:, :3] * (1.0 - p)[:, None]
    else:
        vm = _interp(table, 0.5 * (x0 + x1))
        E = vm[:, 3] * length
        rgb = vm[:, :3] * (-np.expm1(-E))[:, None]
    # front-to-back inside each segment: weight each piece by the transparency in front of it
    cum = np.cumsum(E)
    before = cum - E
    before -= before[first[seg]]
    seg_rgb = np.add.reduceat(rgb * np.exp(-before)[:, None], first, axis=0)
    seg_E = np.add.reduceat(E, first)
    return seg_rgb, seg_E
