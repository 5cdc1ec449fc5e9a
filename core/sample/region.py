"""Region-based descriptor: Gaussian-weighted average of Zernike magnitudes (thesis 4.1, eq. 4.4).

z_sigma_i = sum_{j in N(x_i, 2 sigma)} a_j z_j exp(-|x_i - y_j|^2 / (2 sigma^2))
            / sum_{j in N(x_i, 2 sigma)} a_j exp(-|x_i - y_j|^2 / (2 sigma^2))        (4.4)

with sigma = eps / 2 (cut-off 2 sigma = eps, the heightmap radius).  The sources y_j carry the
magnitudes z_j: either the vertices themselves with a_j = 1 (equation 4.4 as the thesis prints it,
``sources=None``) or surface samples with the area a_j each one stands for
(``core.sample.sampling``).  The magnitude vectors are averaged, not the complex moments: every
heightmap has its own arbitrary tangent frame, so averaging complex coefficients would cancel
their phases.

Memory bound, whatever the vertex distribution: the pairs within the cut-off are never all held
at once.  The query points are sorted into cubes of side ``cutoff * sigma``; the sources in the
27 cubes around a cube bound the neighbours of every point in it (``_neighbour_bounds``), and
consecutive points are grouped into chunks whose bounds add up to at most ``max_pairs`` (a point
whose bound alone is larger forms its own chunk).  Each chunk's pairs come from one
``cKDTree.sparse_distance_matrix`` call against the sources' tree, become a sparse
(chunk x sources) weight matrix multiplied with the values, and are dropped.  Peak: about
max(max_pairs, largest single row) pairs of 24 bytes; time linear in the number of pairs, so
linear in N when the sources have a bounded density (surface samples: at most one per cube of the
sample spacing).  With the vertices as sources it grows where vertices cluster (N x vertices per
ball), but the memory stays bounded.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

__all__ = ["DEFAULT_MAX_PAIRS", "gaussian_weights", "gaussian_average", "region_descriptors",
           "pair_bound"]

#: Neighbour pairs materialised at once (24 bytes each from the kd-tree, plus the weights).
DEFAULT_MAX_PAIRS = 1 << 21

# cubes per axis at most (keys of three axes then fit an int64); larger cubes only loosen the bound
_MAX_CUBES_PER_AXIS = 1 << 20


def _neighbour_bounds(points, sources, radius):
    """(order, bound): the query points in cube order, and for each of them (in that order) an
    upper bound of the sources within ``radius``: the sources in the 27 cubes (side >= radius)
    around its cube."""
    lo = np.minimum(points.min(axis=0), sources.min(axis=0))
    hi = np.maximum(points.max(axis=0), sources.max(axis=0))
    size = max(float(radius), float(np.max(hi - lo)) / _MAX_CUBES_PER_AXIS, 1e-300)
    dims = np.floor((hi - lo) / size).astype(np.int64) + 3  # one cube of padding on each side

    def keys(p):
        g = np.floor((p - lo) / size).astype(np.int64) + 1
        np.clip(g, 1, dims - 2, out=g)
        return (g[:, 0] * dims[1] + g[:, 1]) * dims[2] + g[:, 2]

    source_keys = np.sort(keys(sources))
    point_keys = keys(points)
    order = np.argsort(point_keys, kind="stable")
    cubes, first = np.unique(point_keys[order], return_index=True)
    per_cube = np.zeros(len(cubes), dtype=np.int64)
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            row = cubes + (dx * dims[1] + dy) * dims[2]
            lo_k = np.searchsorted(source_keys, row - 1, side="left")
            hi_k = np.searchsorted(source_keys, row + 1, side="right")
            per_cube += hi_k - lo_k  # the three cubes dz = -1, 0, 1 are consecutive keys
    counts = np.diff(np.append(first, len(order)))
    return order, np.repeat(per_cube, counts)


def pair_bound(points, radius) -> int:
    """An upper bound (3-8x on meshes) of the point pairs within ``radius`` (each ordered pair, self
    included) that ``region_descriptors`` with the points as their own sources would visit: the
    cost of the region stage, found in one sort of the points' cube keys."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return 0
    return int(_neighbour_bounds(pts, pts, float(radius))[1].sum())


def _chunks(bound, max_pairs):
    """[(start, end)] over the sorted points: each chunk's bounds sum to <= max_pairs, or it is a
    single point."""
    csum = np.cumsum(bound)
    out = []
    start, n = 0, len(bound)
    while start < n:
        base = csum[start - 1] if start else 0
        end = int(np.searchsorted(csum, base + max_pairs, side="right"))
        end = min(max(end, start + 1), n)
        out.append((start, end))
        start = end
    return out


def _pairs_within(query_tree, source_tree, radius):
    """(i, j, distance) of every query point i and source j within ``radius`` (one chunk)."""
    res = query_tree.sparse_distance_matrix(source_tree, radius, output_type="ndarray")
    return res["i"], res["j"], res["v"]


def gaussian_average(points, sources, values, sigma: float, cutoff: float = 2.0, weights=None,
                     max_pairs: int = DEFAULT_MAX_PAIRS, threads: int = 2, missing="nearest",
                     stats=None) -> np.ndarray:
    """Gaussian averages (N, K) float32 at ``points`` (N, 3) of ``values`` (M, K) given at
    ``sources`` (M, 3), with source weights ``weights`` (M,) (default 1): equation 4.4.

    Bounded memory (module docstring); ``threads`` chunks are processed at once (each holds at
    most ``max_pairs`` pairs).  ``stats``: a dict that receives ``chunks``, ``pairs`` (all pairs
    found), ``largest_chunk_pairs`` and ``max_pairs``.  A point without any source
    within the cut-off takes the nearest source's values (``missing="nearest"``) or NaN
    (``missing="nan"``).
    """
    if missing not in ("nearest", "nan"):
        raise ValueError(f"gaussian_average: unknown missing {missing!r} (use 'nearest' or 'nan')")
    sigma = float(sigma)
    if not sigma > 0:
        raise ValueError(f"gaussian_average: sigma must be positive, got {sigma}")
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    src = np.asarray(sources, dtype=np.float64).reshape(-1, 3)
    vals = np.asarray(values, dtype=np.float32)
    vals = vals.reshape(len(vals), -1)
    if len(vals) != len(src):
        raise ValueError(f"gaussian_average: {len(vals)} values for {len(src)} sources")
    n, m, k = len(pts), len(src), vals.shape[1]
    out = np.empty((n, k), dtype=np.float32)
    info = {"chunks": 0, "pairs": 0, "largest_chunk_pairs": 0, "max_pairs": int(max_pairs)}
    if n == 0 or m == 0:
        out[:] = np.nan
        if stats is not None:
            stats.update(info)
        return out
    radius = float(cutoff) * sigma
    # centre both sets (float precision of the squared distances far from the origin)
    centre = src.mean(axis=0)
    pts_c, src_c = pts - centre, src - centre
    source_tree = cKDTree(src_c)
    extended = np.empty((m, k + 1), dtype=np.float32)  # last column: the normaliser
    wts = np.ones(m, dtype=np.float32) if weights is None else np.asarray(weights, np.float32)
    extended[:, :k] = vals
    extended[:, k] = 1.0
    order, bound = _neighbour_bounds(pts_c, src_c, radius)
    scale = np.float32(-0.5 / (sigma * sigma))

    def run(chunk):
        s, e = chunk
        ids = order[s:e]
        i, j, d = _pairs_within(cKDTree(pts_c[ids], balanced_tree=False, compact_nodes=False),
                                source_tree, radius)
        pairs = len(i)
        d = d.astype(np.float32)
        w = np.exp(d * d * scale)
        w *= wts[j]
        # COO times dense: scipy multiplies the unsorted triples directly (no CSR conversion)
        acc = sp.coo_matrix((w, (i, j)), shape=(e - s, m)) @ extended
        del i, j, d, w
        norm = acc[:, k:]
        with np.errstate(invalid="ignore", divide="ignore"):
            out[ids] = acc[:, :k] / norm
        return pairs, ids[norm[:, 0] <= 0]

    chunks = _chunks(bound, int(max_pairs))
    if threads > 1 and len(chunks) > 1:  # the kd-tree, exp and sparse kernels release the GIL
        with ThreadPoolExecutor(int(threads)) as pool:
            results = list(pool.map(run, chunks))
    else:
        results = [run(c) for c in chunks]
    info["chunks"] = len(chunks)
    info["pairs"] = int(sum(r[0] for r in results))
    info["largest_chunk_pairs"] = int(max(r[0] for r in results))
    empty = [r[1] for r in results if len(r[1])]
    if empty:  # no source within the cut-off: the nearest one's values, or NaN
        lonely = np.concatenate(empty)
        if missing == "nan":
            out[lonely] = np.nan
        else:
            _, nearest = source_tree.query(pts_c[lonely])
            out[lonely] = vals[nearest]
    if stats is not None:
        stats.update(info)
    return out


def region_descriptors(points, values, sigma: float, cutoff: float = 2.0, sources=None,
                       weights=None, max_pairs: int = DEFAULT_MAX_PAIRS, threads: int = 2,
                       stats=None) -> np.ndarray:
    """Region descriptors (N, K) float32 at ``points`` (equation 4.4).

    ``sources=None``: the values are per point (the thesis: vertices averaging vertices); else
    ``values`` (M, K) belong to ``sources`` (M, 3) with optional ``weights`` (the surface area
    each source sample stands for).  See ``gaussian_average``.
    """
    sigma = float(sigma)
    if not sigma > 0:
        raise ValueError(f"region_descriptors: sigma must be positive, got {sigma}")
    return gaussian_average(points, points if sources is None else sources, values, sigma,
                            cutoff=cutoff, weights=weights, max_pairs=max_pairs,
                            threads=threads, stats=stats)


def gaussian_weights(points, sigma: float, cutoff: float = 2.0) -> sp.csr_matrix:
    """Row-normalised (N, N) CSR matrix of exp(-d^2 / (2 sigma^2)) for d <= cutoff * sigma.

    Every point is its own neighbour (distance 0, weight 1 before normalisation), so no row is
    empty.  For inspection and small meshes only: it holds every pair (``region_descriptors``
    never does).
    """
    sigma = float(sigma)
    if not sigma > 0:
        raise ValueError(f"gaussian_weights: sigma must be positive, got {sigma}")
    pts = np.asarray(points, dtype=np.float64)
    tree = cKDTree(pts)
    i, j, d = _pairs_within(tree, tree, float(cutoff) * sigma)
    mat = sp.csr_matrix((np.exp(-d * d / (2.0 * sigma * sigma)), (i, j)),
                        shape=(len(pts), len(pts)))
    row_sum = np.asarray(mat.sum(axis=1)).ravel()
    return sp.diags(1.0 / row_sum) @ mat
