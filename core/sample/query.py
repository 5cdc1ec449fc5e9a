"""Queries in the SAMPLE dual space (thesis 4.1 "Establishing the Dual Space", eq 4.5; 5.2).

The dual space embeds every vertex by its Gaussian-weighted Zernike magnitudes (the
``descriptors`` of a :class:`~core.sample.dual_space.DualSpace`).  The similarity distance is the
Euclidean distance between embeddings, s(v_i, v_j) = d(z_i, z_j) (eq 4.5).  The dual neighbours of a
vertex are the vertices with s < tau (threshold) or its k nearest; for propagation only dual
neighbours "whose primal regions do not overlap each other" are kept (4.1, "Propagating Mesh
Processing"): centres are accepted greedily by increasing dual distance, and a candidate is rejected
when its Euclidean (primal) distance to the exemplar centre or to any accepted centre is below
2 * region_radius (two balls of radius region_radius overlap).  The Euclidean test is a documented
choice: it is cheap and conservative (the geodesic distance is never shorter than the Euclidean one,
so a rejected pair may in rare cases be geodesically apart, never the converse).

Everything here works on any object with ``vertices`` (N, 3) and ``descriptors`` (N, K) (and
``eps`` for the default region radius), so it accepts a DualSpace or a stand-in.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "QueryError", "SimilarRegions", "dual_distances", "distance_colours",
    "non_overlapping_centres", "similar_regions", "default_region_radius",
]


class QueryError(ValueError):
    """A query asked for something the dual space cannot answer (bad vertex, bad parameters)."""


@dataclass
class SimilarRegions:
    """Result of a similar-region query.

    centres: (R,) int64 cleaned-mesh vertex indices of the accepted region centres, by increasing
        dual distance (the exemplar itself is not included).
    distances: (R,) float64 dual distances s(exemplar, centre) (eq 4.5).
    exemplar: the query vertex; region_radius: the primal radius used for the overlap test.
    """
    exemplar: int
    centres: np.ndarray
    distances: np.ndarray
    region_radius: float

    def __len__(self) -> int:
        return int(self.centres.shape[0])


def _check_vertex(space, vertex) -> int:
    n = int(np.asarray(space.descriptors).shape[0])
    try:
        v = int(vertex)
    except (TypeError, ValueError):
        raise QueryError(f"vertex index {vertex!r} is not an integer") from None
    if not 0 <= v < n:
        raise QueryError(f"vertex index {v} out of range: the dual space has {n} vertices")
    return v


def default_region_radius(space) -> float:
    """The exemplar region size by default: the heightmap disc radius eps (thesis 4.1: the region
    size "is directly related to the size of the heightmap descriptor")."""
    eps = getattr(space, "eps", None)
    if eps is None or not np.isfinite(eps) or eps <= 0:
        raise QueryError("the dual space has no positive eps; give region_radius explicitly")
    return float(eps)


def _squared_distances(space, v) -> np.ndarray:
    """s(v, v_j)^2 for every vertex j, float32, clamped at 0 (``dual_distances`` without the square
    root: the same order, since the float64 square root of distinct float32 values stays
    distinct).  NaN where a descriptor is NaN."""
    d = np.asarray(space.descriptors)
    sq_norms = getattr(space, "descriptor_sq_norms", None)
    norms = sq_norms() if callable(sq_norms) else np.einsum("ij,ij->i", d, d)
    q = d[v]
    d2 = d @ q  # one (N,) temporary, the rest in place
    d2 *= -2.0
    d2 += norms
    d2 += np.dot(q, q)
    return np.maximum(d2, 0.0, out=d2)


def dual_distances(space, vertex) -> np.ndarray:
    """s(vertex, v_j) for every vertex j (thesis eq 4.5): Euclidean distance of the descriptors.

    Computed as sqrt(|z_j|^2 - 2 z_j . z + |z|^2): one matrix-vector product (float32) with the
    squared norms cached by the space (``descriptor_sq_norms``) when it offers them; the
    rounding is ~1e-7 of |z|^2 (at most ~3e-4 |z| for identical descriptors, far below any
    threshold), the query vertex itself gets exactly 0.  Returns (N,) float64.  Descriptors
    containing NaN give NaN distances (they are never selected).
    """
    v = _check_vertex(space, vertex)
    out = np.sqrt(_squared_distances(space, v), dtype=np.float64)
    out[v] = 0.0
    return out


# Blue -> cyan -> green -> yellow -> red: most similar to least similar (thesis figures 5.10, 5.11).
_RAMP = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [1.0, 0.0, 0.0]])


def distance_colours(distances, mode: str = "rank") -> np.ndarray:
    """Map dual distances to RGB colours in [0, 1]: blue = most similar, red = least similar.

    mode "rank" colours by the distance order (the thesis colours "by the distance order in the dual
    space", 5.2), so the ramp is used evenly; mode "linear" maps [min, max] linearly.  NaN distances
    get grey (0.5, 0.5, 0.5).  Returns (N, 3) float32.
    """
    d = np.asarray(distances, dtype=np.float64).ravel()
    finite = np.isfinite(d)
    t = np.zeros(d.shape[0])
    if finite.any():
        df = d[finite]
        if mode == "rank":
            order = np.argsort(df, kind="stable")
            ranks = np.empty(df.shape[0])
            ranks[order] = np.arange(df.shape[0])
            t[finite] = ranks / max(df.shape[0] - 1, 1)
        elif mode == "linear":
            lo, hi = df.min(), df.max()
            t[finite] = (df - lo) / (hi - lo) if hi > lo else 0.0
        else:
            raise QueryError(f"unknown colour mode {mode!r} (use 'rank' or 'linear')")
    x = t * (_RAMP.shape[0] - 1)
    k = np.minimum(np.floor(x).astype(np.int64), _RAMP.shape[0] - 2)
    f = (x - k)[:, None]
    rgb = _RAMP[k] * (1.0 - f) + _RAMP[k + 1] * f
    rgb[~finite] = 0.5
    return rgb.astype(np.float32)


def non_overlapping_centres(positions, order, region_radius, exclude=(), limit=None) -> np.ndarray:
    """Greedy primal non-overlap (thesis 4.1): walk the candidate vertices ``order`` (already sorted
    by increasing dual distance) and accept a candidate unless it lies within 2 * region_radius
    (Euclidean) of an accepted centre or of a vertex in ``exclude`` (the exemplar, or centres
    accepted earlier).  Stops after ``limit`` accepted centres when given.  Returns the accepted
    indices (a subset of order, in order).

    Vectorised as non-maximum suppression: the excluded centres remove their candidates in one
    matrix product per 256 of them; then each accepted centre removes the remaining candidates
    within its 2 * radius ball in one pass over the live candidates after it (contiguous
    coordinates that shrink with every acceptance), so the Python loop runs once per accepted
    region, not per candidate, and each pass is shorter than the last.
    """
    positions = np.asarray(positions, dtype=np.float64)
    order = np.asarray(order, dtype=np.int64)
    r2 = (2.0 * float(region_radius)) ** 2 * (1 - 1e-12)
    ex = np.atleast_1d(np.asarray(exclude, dtype=np.int64))
    if order.shape[0] == 0:
        return order[:0]
    pts = positions[order]
    centre = pts.mean(axis=0)
    pts -= centre
    alive = np.ones(order.shape[0], dtype=bool)
    # excluded centres, many at once: |p|^2 - 2 p.e + |e|^2 in blocks (one matrix product each)
    pp = np.einsum("ij,ij->i", pts, pts)
    for block in range(0, ex.shape[0], 256):
        e = positions[ex[block:block + 256]] - centre
        d2 = pp[:, None] - 2.0 * (pts @ e.T) + np.einsum("ij,ij->i", e, e)[None, :]
        alive &= np.all(d2 >= r2, axis=1)
    # accepted centres one by one, each suppressing the candidates after it within its ball:
    # the live candidates' coordinates are kept contiguous and shrink with every acceptance
    live = np.flatnonzero(alive)
    x, y, z = (np.ascontiguousarray(pts[live, a]) for a in range(3))
    accepted = []
    while live.shape[0] and (limit is None or len(accepted) < limit):
        accepted.append(live[0])
        d2 = np.square(x[1:] - x[0])
        d2 += np.square(y[1:] - y[0])
        d2 += np.square(z[1:] - z[0])
        keep = np.flatnonzero(d2 >= r2) + 1
        live, x, y, z = live[keep], x[keep], y[keep], z[keep]
    return order[np.asarray(accepted, dtype=np.int64)]


def _sorted_chunks(key, first):
    """The indices of the finite entries of ``key`` in increasing key order, as successive sorted
    chunks.  The first holds about ``first`` of them: those at most the first-th smallest of a
    strided sample of 4,096 keys (one comparison pass instead of a partition of every key);
    the rest follow in chunks four times larger each, each from one argpartition of what is
    left."""
    n = key.shape[0]
    step = max(1, n // 4096)
    sample = key[::step]
    r = min(sample.shape[0] - 1, -(-int(first) // step))
    t = np.partition(sample, r)[r]
    head = np.flatnonzero(key <= t)
    if head.shape[0] > 4 * first:  # many equal keys (flat parts): partition instead
        head = np.argpartition(key, first - 1)[:first] if n > first else np.arange(n)
        rest = None if n <= first else np.setdiff1d(np.arange(n), head, assume_unique=True)
    else:
        rest = False  # everything above t, found when needed
    size = 4 * max(int(first), head.shape[0])
    while True:
        head = head[np.argsort(key[head])]
        finite = np.count_nonzero(np.isfinite(key[head]))
        yield head[:finite]
        if finite < head.shape[0]:
            return
        if rest is False:
            rest = np.flatnonzero(key > t)
        if rest is None or not rest.shape[0]:
            return
        if rest.shape[0] > size:
            part = np.argpartition(key[rest], size - 1)
            head, rest = rest[part[:size]], rest[part[size:]]
        else:
            head, rest = rest, None
        size *= 4


def similar_regions(space, vertex, threshold=None, k=None, region_radius=None) -> SimilarRegions:
    """Dual neighbours of ``vertex`` whose primal regions do not overlap (thesis 4.1, 5.2).

    threshold: keep dual neighbours with s < threshold (eq 4.5); k: return the k most similar
    non-overlapping regions (the thesis's k-nearest special case, e.g. k = 1 pairs the Armadillo's
    eyes).  Exactly one of threshold / k must be given.  region_radius: primal radius of a region
    (absolute units), default the heightmap radius eps.  Centres are accepted greedily by increasing
    dual distance; a centre overlaps when closer than 2 * region_radius to the exemplar or to an
    accepted centre.
    """
    v = _check_vertex(space, vertex)
    if (threshold is None) == (k is None):
        raise QueryError("give exactly one of threshold (tau) or k")
    radius = default_region_radius(space) if region_radius is None else float(region_radius)
    if not np.isfinite(radius) or radius <= 0:
        raise QueryError(f"region radius must be positive, got {region_radius!r}")
    positions = np.asarray(space.vertices)
    if threshold is not None:
        tau = float(threshold)
        if not np.isfinite(tau) or tau < 0:
            raise QueryError(f"threshold must be a non-negative number, got {threshold!r}")
        dist = dual_distances(space, v)
        dist[v] = np.inf
        cand = np.flatnonzero(dist < tau)
        cand = cand[np.argsort(dist[cand], kind="stable")]
        centres = non_overlapping_centres(positions, cand, radius, exclude=[v])
        distances = dist[centres]
    else:
        k = int(k)
        if k < 1:
            raise QueryError(f"k must be at least 1, got {k}")
        # the candidates in increasing dual distance (squared: the same order, no square root
        # over every vertex), as sorted chunks (only the prefix that is needed gets sorted),
        # walked in blocks that carry the accepted centres: each acceptance then passes over one
        # block, not over a whole chunk
        d2 = _squared_distances(space, v)
        d2[v] = np.inf
        d2[np.isnan(d2)] = np.inf
        centres = np.zeros(0, dtype=np.int64)
        block = max(1024, 16 * k)  # doubled after each block: most acceptances come early
        for head in _sorted_chunks(d2, 5 * max(4096, 64 * k)):
            b0 = 0
            while b0 < head.shape[0] and centres.shape[0] < k:
                more = non_overlapping_centres(positions, head[b0:b0 + block], radius,
                                               exclude=np.concatenate([[v], centres]),
                                               limit=k - centres.shape[0])
                centres = np.concatenate([centres, more])
                b0, block = b0 + block, 2 * block
            if centres.shape[0] >= k:
                break
        distances = np.sqrt(d2[centres], dtype=np.float64)  # = dual_distances(space, v)[centres]
    return SimilarRegions(exemplar=v, centres=centres.astype(np.int64),
                          distances=distances.astype(np.float64), region_radius=radius)
