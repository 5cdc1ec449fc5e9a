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


def dual_distances(space, vertex) -> np.ndarray:
    """s(vertex, v_j) for every vertex j (thesis eq 4.5): Euclidean distance of the descriptors.

    Returns (N,) float64.  Descriptors containing NaN give NaN distances (they are never selected).
    """
    v = _check_vertex(space, vertex)
    d = np.asarray(space.descriptors)
    diff = d - d[v]
    # einsum keeps float32 arithmetic for speed, accumulate in float64 at the end
    return np.sqrt(np.einsum("ij,ij->i", diff, diff)).astype(np.float64)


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

    Vectorised as non-maximum suppression: each accepted centre removes all remaining candidates
    within its 2 * radius ball in one array operation, and removed candidates are dropped from the
    working array, so the Python loop runs once per accepted region, not once per candidate.
    """
    positions = np.asarray(positions, dtype=np.float64)
    order = np.asarray(order, dtype=np.int64)
    r2 = (2.0 * float(region_radius)) ** 2
    pts = positions[order]
    alive = np.ones(order.shape[0], dtype=bool)
    ex = np.atleast_1d(np.asarray(exclude, dtype=np.int64))
    for block in range(0, ex.shape[0], 256):
        e = positions[ex[block:block + 256]]
        q, e = pts - e[0], e - e[0]  # about a local origin: keeps its digits far from the origin
        d2 = (np.einsum("ij,ij->i", q, q)[:, None] - 2.0 * q @ e.T
              + np.einsum("ij,ij->i", e, e)[None, :])
        alive &= np.all(d2 >= r2 * (1 - 1e-12), axis=1) if e.shape[0] else True
    live = np.flatnonzero(alive)
    accepted = []
    while live.shape[0] and (limit is None or len(accepted) < limit):
        i = live[0]
        accepted.append(i)
        rest = live[1:]
        diff = pts[rest] - pts[i]
        live = rest[np.einsum("ij,ij->i", diff, diff) >= r2]
    return order[np.asarray(accepted, dtype=np.int64)]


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
    dist = dual_distances(space, v)
    dist[v] = np.inf
    if threshold is not None:
        tau = float(threshold)
        if not np.isfinite(tau) or tau < 0:
            raise QueryError(f"threshold must be a non-negative number, got {threshold!r}")
        cand = np.flatnonzero(dist < tau)
        cand = cand[np.argsort(dist[cand], kind="stable")]
        centres = non_overlapping_centres(positions, cand, radius, exclude=[v])
    else:
        k = int(k)
        if k < 1:
            raise QueryError(f"k must be at least 1, got {k}")
        finite = np.flatnonzero(np.isfinite(dist))
        # walk the candidates in sorted, geometrically growing chunks, carrying the accepted
        # centres: only the prefix that is needed gets sorted (argpartition)
        centres = np.zeros(0, dtype=np.int64)
        chunk = max(1024, 16 * k)
        remaining = finite
        while centres.shape[0] < k and remaining.shape[0]:
            take = min(chunk, remaining.shape[0])
            if take < remaining.shape[0]:
                part = np.argpartition(dist[remaining], take - 1)
                head, remaining = remaining[part[:take]], remaining[part[take:]]
            else:
                head, remaining = remaining, remaining[:0]
            head = head[np.argsort(dist[head], kind="stable")]
            more = non_overlapping_centres(positions, head, radius,
                                           exclude=np.concatenate([[v], centres]),
                                           limit=k - centres.shape[0])
            centres = np.concatenate([centres, more])
            chunk *= 4
    return SimilarRegions(exemplar=v, centres=centres.astype(np.int64),
                          distances=dist[centres].astype(np.float64), region_radius=radius)
