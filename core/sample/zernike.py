"""Zernike moments of heightmaps (thesis 4.1, equations 4.1-4.3).

V_pq(rho, theta) = R_pq(rho) exp(i q theta)                                    (4.1)
R_pq(rho) = sum_{k=q, p-k even}^{p} (-1)^((p-k)/2) ((p+k)/2)! /
            (((p-k)/2)! ((k-q)/2)! ((k+q)/2)!) rho^k                          (4.2)
z_pq = (p+1)/pi  sum_{cells in disc} conj(V_pq(rho, theta)) f dA              (4.3, discretised)

The heightmap square [-eps, eps]^2 maps onto [-1, 1]^2 (x = u/eps along columns, y = v/eps along
rows), cells are evaluated at their centres, dA = (2/G)^2, and only cells whose centre lies in the
unit disc contribute.  The thesis keeps orders p = 0..8 with repetitions q >= 0 (p - q even):
25 moments.  The magnitudes |z_pq| are invariant to rotations of f about the disc centre.

Misses: NaN cells (no surface within range) contribute f = 0, i.e. they are treated as lying on
the tangent plane.  The rule is the same for every heightmap, so a rotated copy of a region with
the same misses (rotated) gives the same magnitudes up to the grid's discretisation.

Heights are divided by ``scale`` before the projection; the dual space uses scale = eps so the
moments are dimensionless (independent of the mesh's size).
"""
from __future__ import annotations

from math import factorial

import numpy as np

from .heightmap import cell_coordinates, disc_mask

__all__ = ["zernike_indices", "radial_polynomial", "zernike_polynomial", "zernike_basis",
           "first_moment_basis", "moments", "magnitudes", "magnitudes_and_first_moment"]


def zernike_indices(order: int = 8):
    """[(p, q)] for p = 0..order, 0 <= q <= p, p - q even (25 pairs for order 8)."""
    return [(p, q) for p in range(order + 1) for q in range(p % 2, p + 1, 2)]


def radial_polynomial(p: int, q: int, rho) -> np.ndarray:
    """R_pq(rho), equation 4.2 (q >= 0, p - q even)."""
    q = abs(q)
    if q > p or (p - q) % 2:
        raise ValueError(f"radial_polynomial: need |q| <= p and p - q even, got p={p}, q={q}")
    rho = np.asarray(rho, dtype=np.float64)
    out = np.zeros_like(rho)
    for k in range(q, p + 1, 2):
        coef = ((-1) ** ((p - k) // 2) * factorial((p + k) // 2)
                / (factorial((p - k) // 2) * factorial((k - q) // 2) * factorial((k + q) // 2)))
        out = out + coef * rho ** k
    return out


def zernike_polynomial(p: int, q: int, x, y) -> np.ndarray:
    """V_pq at Cartesian points (x, y) of the unit disc, equation 4.1 (complex)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    return radial_polynomial(p, q, np.hypot(x, y)) * np.exp(1j * q * np.arctan2(y, x))


def zernike_basis(grid: int = 16, order: int = 8) -> np.ndarray:
    """(K, grid*grid) complex128 matrix B with z = B @ f.ravel() (equation 4.3 discretised).

    B[k] = (p+1)/pi * conj(V_pq(x_j, y_i)) * dA on disc cells, 0 outside; the flattened cell
    index is i * grid + j (row i = y = v, column j = x = u), matching ``heightmaps``.
    """
    c = cell_coordinates(grid)
    x = np.tile(c, grid)
    y = np.repeat(c, grid)
    inside = disc_mask(grid).ravel()
    dA = (2.0 / grid) ** 2
    rows = []
    for p, q in zernike_indices(order):
        rows.append(np.where(inside, (p + 1) / np.pi * np.conj(zernike_polynomial(p, q, x, y)) * dA,
                             0.0))
    return np.array(rows, dtype=np.complex128)


def first_moment_basis(grid: int = 16) -> np.ndarray:
    """(2, grid*grid) real rows: u dA and v dA on the disc cells (0 outside), so that
    ``rows @ f.ravel()`` is the first moment sum f(u, v) (u, v) dA of a heightmap (the direction
    in which its heights rise; (pi / 2) (Re z_11, -Im z_11) when order >= 1)."""
    c = cell_coordinates(grid)
    inside = disc_mask(grid).ravel()
    dA = (2.0 / grid) ** 2
    return np.stack([np.where(inside, np.tile(c, grid) * dA, 0.0),
                     np.where(inside, np.repeat(c, grid) * dA, 0.0)])


def _projection(heightmaps, basis, scale: float, extra=None):
    """Real and imaginary parts (N, K) float32 of the heightmaps (NaN -> 0, heights / scale)
    projected on the conjugate basis, in one matrix product: the basis's real and imaginary parts
    (and the real rows ``extra``, (R, G*G), when given) are stacked into one real matrix.
    Returns (re, im, extra projections (N, R) or None)."""
    basis = np.asarray(basis)
    h = np.asarray(heightmaps, dtype=np.float32).reshape(-1, basis.shape[1])
    f = np.nan_to_num(h, nan=0.0, posinf=0.0, neginf=0.0)
    if scale != 1.0:
        f = f * np.float32(1.0 / scale)
    k = basis.shape[0]
    rows = [basis.real, basis.imag] + ([np.asarray(extra, np.float64)] if extra is not None else [])
    stacked = np.concatenate(rows, axis=0).T.astype(np.float32)
    prod = f @ stacked
    return prod[:, :k], prod[:, k:2 * k], (prod[:, 2 * k:] if extra is not None else None)


def moments(heightmaps, basis, scale: float = 1.0) -> np.ndarray:
    """Complex Zernike moments (N, K) of heightmaps (N, G, G) (NaN -> 0), heights / scale."""
    re, im, _ = _projection(heightmaps, basis, scale)
    return re.astype(np.float64) + 1j * im.astype(np.float64)


def magnitudes(heightmaps, basis, scale: float = 1.0) -> np.ndarray:
    """|z_pq| (N, K) float32: the rotation-invariant per-vertex descriptor (thesis 4.1)."""
    re, im, _ = _projection(heightmaps, basis, scale)
    return np.hypot(re, im).astype(np.float32)


def magnitudes_and_first_moment(heightmaps, basis, scale: float = 1.0):
    """(|z_pq| (N, K) float32, first moments (N, 2) float32) in one matrix product: the
    rotation-invariant descriptor and the direction the heights rise, sum f (u, v) dA
    (``first_moment_basis``; heights / scale), which orients the frames
    (``dual_space.orient_frames``)."""
    grid = int(round(np.sqrt(np.asarray(basis).shape[1])))
    re, im, first = _projection(heightmaps, basis, scale, extra=first_moment_basis(grid))
    return np.hypot(re, im).astype(np.float32), first
