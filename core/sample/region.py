"""Region-based descriptor: Gaussian-weighted average of Zernike magnitudes (thesis 4.1, eq. 4.4).

z_sigma_i = sum_{j in N(v_i, 2 sigma)} z_j exp(-|v_i - v_j|^2 / (2 sigma^2))
            / sum_{j in N(v_i, 2 sigma)} exp(-|v_i - v_j|^2 / (2 sigma^2))      (4.4)

with sigma = eps / 2 (cut-off 2 sigma = eps, the heightmap radius).  The magnitude vectors are
averaged, not the complex moments: every vertex has its own arbitrary tangent frame, so averaging
complex coefficients would cancel their phases.

The neighbour pairs come from a scipy cKDTree (``query_pairs``: each unordered pair within the
cut-off once, as an ndarray); the weights form a symmetric sparse matrix W (stored once as a COO
upper triangle U, W = U + U^T + I) and the averages are sparse-dense products, normalised by the
row sums of W.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

__all__ = ["gaussian_weights", "region_descriptors"]


def _pair_weights(points, sigma, cutoff, chunk=1 << 20):
    """Unordered pairs (i < j) within cutoff*sigma and their Gaussian weights (float32).

    The points are first put in the kd-tree's leaf order (``perm``; pairs index the permuted
    points), which keeps the gathers and the sparse products cache-friendly.
    """
    pts = np.asarray(points, dtype=np.float64)
    perm = cKDTree(pts).indices
    sorted_pts = pts[perm]
    pairs = cKDTree(sorted_pts, balanced_tree=False).query_pairs(cutoff * sigma,
                                                                  output_type="ndarray")
    pairs = pairs.reshape(-1, 2)
    i = pairs[:, 0].astype(np.int32)
    j = pairs[:, 1].astype(np.int32)
    w = np.empty(len(i), dtype=np.float32)
    p32 = (sorted_pts - sorted_pts.mean(axis=0)).astype(np.float32)
    scale = np.float32(-1.0 / (2.0 * sigma * sigma))
    for s in range(0, len(i), chunk):
        e = min(s + chunk, len(i))
        d = p32[i[s:e]] - p32[j[s:e]]
        w[s:e] = np.exp(np.einsum("ij,ij->i", d, d) * scale)
    return perm, i, j, w


def gaussian_weights(points, sigma: float, cutoff: float = 2.0) -> sp.csr_matrix:
    """Row-normalised (N, N) CSR matrix of exp(-d^2 / (2 sigma^2)) for d <= cutoff * sigma.

    Every point is its own neighbour (distance 0, weight 1 before normalisation), so no row is
    empty.  (For inspection and small meshes; ``region_descriptors`` avoids building it.)
    """
    sigma = float(sigma)
    if not sigma > 0:
        raise ValueError(f"gaussian_weights: sigma must be positive, got {sigma}")
    n = len(points)
    perm, i, j, w = _pair_weights(points, sigma, cutoff)
    i, j = perm[i], perm[j]
    diag = np.arange(n, dtype=np.int32)
    mat = sp.csr_matrix((np.concatenate([w, w, np.ones(n, np.float32)]).astype(np.float64),
                         (np.concatenate([i, j, diag]), np.concatenate([j, i, diag]))),
                        shape=(n, n))
    row_sum = np.asarray(mat.sum(axis=1)).ravel()
    return sp.diags(1.0 / row_sum) @ mat


def region_descriptors(points, values, sigma: float, cutoff: float = 2.0) -> np.ndarray:
    """Gaussian-weighted averages (N, K) float32 of ``values`` (N, K) (equation 4.4)."""
    sigma = float(sigma)
    if not sigma > 0:
        raise ValueError(f"region_descriptors: sigma must be positive, got {sigma}")
    vals = np.asarray(values, dtype=np.float32)
    n = len(vals)
    perm, i, j, w = _pair_weights(points, sigma, cutoff)
    upper = sp.coo_matrix((w, (i, j)), shape=(n, n))
    both = np.hstack([vals[perm], np.ones((n, 1), dtype=np.float32)])  # last column: row sums
    acc = both + upper @ both + upper.T @ both
    out = np.empty_like(vals)
    out[perm] = acc[:, :-1] / acc[:, -1:]
    return out
