"""Parameterization of an exemplar patch (thesis 4.2, first application).

The exemplar region is parameterized onto the unit disc with Floater's mean value coordinates
(thesis ref [73]): the boundary loop is mapped to the unit circle by arc length and every interior
vertex is the mean-value-weighted average of its neighbours,

    w_ij = (tan(a_ij / 2) + tan(b_ij / 2)) / |p_j - p_i|,

where a_ij, b_ij are the angles at p_i of the two triangles sharing the edge (i, j).  The sparse
linear system is solved with scipy's spsolve (both coordinates at once).  The weights are
positive, so the map of a disc-topology patch with a convex boundary image is a bijection (Floater
2003, no flipped triangles), and on a planar mesh mean value coordinates reproduce linear functions.

xatlas is offered as the alternative (``xatlas_parameterization``).  The exemplar may also bring
its own UVs (the artist's UV map, thesis 4.2: "any standard procedure"): ``exemplar_uvs_from_corners``
turns per-corner UVs into per-vertex ones where the exemplar has no seam.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .exemplar import ExemplarRegion, exemplar_region
from .propagate import plan_propagation, propagate_attribute

__all__ = ["ParameterizationError", "exemplar_uvs_from_corners", "boundary_loops", "mean_value_weights", "harmonic_solve",
           "mean_value_parameterization", "xatlas_parameterization", "exemplar_parameterization",
           "propagate_parameterization", "propagate_exemplar_uvs"]


class ParameterizationError(ValueError):
    """The patch cannot be parameterized (no boundary, non-manifold boundary, degenerate)."""


def exemplar_uvs_from_corners(n_vertices, exemplar, corner_vertices, corner_uvs,
                              tolerance=1e-6, min_valid=0.9):
    """Per-vertex UVs (n_vertices, 2) of the exemplar region from per-corner UVs (a UV map), NaN
    outside the region, or None when they cannot serve as one UV per vertex:

    * no corner of the region has a UV;
    * a seam inside the region: a vertex whose corners carry UVs further apart than
      ``tolerance`` (in either coordinate);
    * a region triangle with a vertex without UV, or fewer than ``min_valid`` of the region's
      triangles with a non-zero UV area (a collapsed or unset layout).

    ``corner_vertices`` (L,): the (cleaned) vertex of each corner, -1 for corners of dropped
    vertices; ``corner_uvs`` (L, 2).
    """
    cv = np.asarray(corner_vertices, dtype=np.int64).ravel()
    uvl = np.asarray(corner_uvs, dtype=np.float64).reshape(-1, 2)
    if cv.shape[0] != uvl.shape[0]:
        raise ParameterizationError(f"{cv.shape[0]} corner vertices but {uvl.shape[0]} corner UVs")
    inside = np.zeros(int(n_vertices), dtype=bool)
    inside[exemplar.vertices] = True
    keep = (cv >= 0) & np.all(np.isfinite(uvl), axis=1)
    keep[keep] = inside[cv[keep]]
    cv, uvl = cv[keep], uvl[keep]
    if cv.shape[0] == 0:
        return None
    lo = np.full((int(n_vertices), 2), np.inf)
    hi = np.full((int(n_vertices), 2), -np.inf)
    np.minimum.at(lo, cv, uvl)
    np.maximum.at(hi, cv, uvl)
    used = np.isfinite(lo[:, 0])
    if np.any(hi[used] - lo[used] > tolerance):
        return None  # a seam inside the exemplar: one UV per vertex is not defined
    per_vertex = np.full((int(n_vertices), 2), np.nan)
    per_vertex[used] = lo[used]
    tri = per_vertex[exemplar.faces]
    if not np.all(np.isfinite(tri)):
        return None
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    scale = max(float(np.ptp(tri.reshape(-1, 2), axis=0).max()), np.finfo(float).tiny)
    if np.count_nonzero(area > 1e-12 * scale * scale) < min_valid * len(area):
        return None
    return per_vertex


def boundary_loops(faces, n_vertices=None) -> list:
    """Boundary loops of a triangle patch, longest first (each an (L,) int64 array of vertex ids,
    ordered along the boundary with the patch on the left)."""
    f = np.asarray(faces, dtype=np.int64)
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] == 0:
        raise ParameterizationError(f"faces must be a non-empty (F, 3) array, got shape {f.shape}")
    half = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = np.sort(half, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    bnd = half[counts[inv] == 1]
    if bnd.shape[0] == 0:
        return []
    nxt = {}
    for a, b in bnd.tolist():
        if a in nxt:
            raise ParameterizationError(f"non-manifold boundary at vertex {a}: two boundary edges leave it")
        nxt[a] = b
    loops = []
    seen = set()
    for start in list(nxt.keys()):
        if start in seen:
            continue
        loop = [start]
        seen.add(start)
        cur = nxt[start]
        while cur != start:
            if cur in seen or cur not in nxt:
                raise ParameterizationError(f"boundary edges do not form closed loops (at vertex {cur})")
            loop.append(cur)
            seen.add(cur)
            cur = nxt[cur]
        loops.append(np.asarray(loop, dtype=np.int64))
    loops.sort(key=lambda l: -l.shape[0])
    return loops


def mean_value_weights(vertices, faces, n_vertices=None) -> sp.csr_matrix:
    """Floater's mean value weights as a sparse (N, N) matrix W, W[i, j] = w_ij (not normalised).

    Vectorised over triangle corners: the corner of face f at vertex i, with angle theta between the
    edges to j and k, adds tan(theta / 2) / |p_j - p_i| to w_ij and tan(theta / 2) / |p_k - p_i| to w_ik.
    """
    p = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = p.shape[0] if n_vertices is None else int(n_vertices)
    rows, cols, vals = [], [], []
    for c in range(3):
        i, j, k = f[:, c], f[:, (c + 1) % 3], f[:, (c + 2) % 3]
        eij = p[j] - p[i]
        eik = p[k] - p[i]
        lij = np.linalg.norm(eij, axis=1)
        lik = np.linalg.norm(eik, axis=1)
        if np.any(lij <= 0) or np.any(lik <= 0):
            raise ParameterizationError("patch has zero-length edges (duplicate vertices)")
        cos = np.clip(np.einsum("ij,ij->i", eij, eik) / (lij * lik), -1.0, 1.0)
        half_tan = np.tan(0.5 * np.arccos(cos))
        rows += [i, i]
        cols += [j, k]
        vals += [half_tan / lij, half_tan / lik]
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


def harmonic_solve(weights, boundary, boundary_values) -> np.ndarray:
    """Solve x_i = sum_j W_ij x_j / sum_j W_ij for the free vertices, x fixed on ``boundary``.

    weights: (N, N) sparse; boundary: (B,) vertex ids; boundary_values: (B, C).  Returns (N, C).
    Vertices that are not connected to the boundary make the system singular: they are reported.
    """
    W = sp.csr_matrix(weights)
    n = W.shape[0]
    bv = np.asarray(boundary_values, dtype=np.float64)
    if bv.ndim == 1:
        bv = bv[:, None]
    is_b = np.zeros(n, dtype=bool)
    is_b[np.asarray(boundary, dtype=np.int64)] = True
    free = np.flatnonzero(~is_b)
    out = np.zeros((n, bv.shape[1]))
    out[boundary] = bv
    if free.shape[0] == 0:
        return out
    deg = np.asarray(W.sum(axis=1)).ravel()
    if np.any(deg[free] <= 0):
        raise ParameterizationError(f"{int(np.sum(deg[free] <= 0))} patch vertices have no neighbours")
    L = sp.diags(deg) - W
    A = L[free][:, free].tocsc()
    rhs = -(L[free][:, np.flatnonzero(is_b)] @ out[is_b])
    x = spla.spsolve(A, rhs)
    x = np.asarray(x).reshape(free.shape[0], -1)
    if not np.all(np.isfinite(x)):
        raise ParameterizationError("mean value system is singular (a component does not touch the boundary)")
    out[free] = x
    return out


def mean_value_parameterization(vertices, faces) -> np.ndarray:
    """Parameterize a disc-topology patch onto the unit disc (thesis 4.2, Floater [73]).

    The longest boundary loop goes to the unit circle by arc length (starting at its first vertex,
    counter-clockwise when the patch normal points towards the viewer); interior vertices (and the
    vertices of any hole loops) get mean value coordinates.  Unreferenced vertices get NaN.
    Returns (N, 2) float64 disc coordinates.
    """
    p = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ParameterizationError(f"vertices must be (N, 3), got shape {p.shape}")
    used = np.zeros(p.shape[0], dtype=bool)
    used[f.ravel()] = True
    # compact to the used vertices so unreferenced ones do not make the system singular
    idx = np.flatnonzero(used)
    remap = -np.ones(p.shape[0], dtype=np.int64)
    remap[idx] = np.arange(idx.shape[0])
    fc = remap[f]
    pc = p[idx]
    loops = boundary_loops(fc)
    if not loops:
        raise ParameterizationError("patch is closed (no boundary loop): it cannot be mapped to a disc")
    outer = loops[0]
    seg = np.linalg.norm(pc[np.roll(outer, -1)] - pc[outer], axis=1)
    total = seg.sum()
    if total <= 0:
        raise ParameterizationError("boundary loop has zero length")
    t = np.concatenate([[0.0], np.cumsum(seg)[:-1]]) / total * 2.0 * np.pi
    circle = np.stack([np.cos(t), np.sin(t)], axis=1)
    W = mean_value_weights(pc, fc)
    uv = harmonic_solve(W, outer, circle)
    out = np.full((p.shape[0], 2), np.nan)
    out[idx] = uv
    return out


def xatlas_parameterization(vertices, faces):
    """The alternative: xatlas charts of the patch, per original vertex (thesis 4.2 allows any
    "standard procedure").  xatlas may cut seams and split vertices; a split vertex keeps the UV of
    its first copy.  The atlas is rescaled into [-1, 1]^2 so it shares the disc's domain size.

    Returns (uv (N, 2) float64, n_seam_vertices).  NaN for vertices xatlas dropped.
    """
    import xatlas

    p = np.asarray(vertices, dtype=np.float32)
    f = np.asarray(faces, dtype=np.uint32)
    vmapping, _indices, uvs = xatlas.parametrize(p, f)
    uv = np.full((p.shape[0], 2), np.nan)
    order = np.argsort(vmapping, kind="stable")[::-1]  # last write wins -> first copy kept
    uv[vmapping[order]] = uvs[order]
    counts = np.bincount(vmapping, minlength=p.shape[0])
    ok = np.isfinite(uv[:, 0])
    if ok.any():
        lo, hi = uv[ok].min(axis=0), uv[ok].max(axis=0)
        scale = float(np.max(hi - lo))
        if not scale > 0:
            raise ParameterizationError("xatlas returned a degenerate chart (all UVs equal)")
        uv[ok] = (uv[ok] - (lo + hi) / 2) * (2.0 / scale)
    return uv, int(np.sum(counts > 1))


def exemplar_parameterization(space, exemplar, method="mvc"):
    """UVs of the exemplar region (thesis 4.2): (N, 2) with NaN outside the region.

    method "mvc": Floater mean value coordinates onto the unit disc; "xatlas": the alternative.
    The patch is the exemplar's faces; vertices of the region that no face uses stay NaN.
    """
    if not isinstance(exemplar, ExemplarRegion):
        exemplar = exemplar_region(space, exemplar)
    V = np.asarray(space.vertices, dtype=np.float64)
    local = -np.ones(V.shape[0], dtype=np.int64)
    local[exemplar.vertices] = np.arange(exemplar.vertices.shape[0])
    # local coordinates (centre at 0, unit the region radius): xatlas works in float32
    pv = (V[exemplar.vertices] - V[exemplar.centre]) / float(exemplar.radius)
    pf = local[exemplar.faces]
    if method == "mvc":
        uv_local = mean_value_parameterization(pv, pf)
    elif method == "xatlas":
        uv_local, _ = xatlas_parameterization(pv, pf)
    else:
        raise ParameterizationError(f"unknown parameterization method {method!r} (use 'mvc' or 'xatlas')")
    uv = np.full((V.shape[0], 2), np.nan)
    uv[exemplar.vertices] = uv_local
    return uv, exemplar


def propagate_parameterization(space, exemplar, targets, method="mvc", plan=None, **plan_options):
    """Parameterize the exemplar and carry its UVs to every target region, so that all similar
    regions share one parameter domain (one texture covers all; thesis 4.2, figure 4.7).

    Returns (uv (N, 2) disc coordinates, NaN outside the exemplar and target regions; plan).  UVs are
    assigned, not blended (a UV has no value to blend with).  Texture coordinates in [0, 1] are
    (uv + 1) / 2.
    """
    uv, exemplar = exemplar_parameterization(space, exemplar if plan is None else plan.exemplar, method)
    if plan is None:
        plan = plan_propagation(space, exemplar, targets, **plan_options)
    # exemplar vertices unused by faces are NaN and are never corners of a located triangle, except
    # through the nearest-vertex fallback, which only picks vertices used by faces
    out, plan = propagate_attribute(space, exemplar, targets, uv, plan=plan, kind="scalar", blend=False)
    return out, plan


def propagate_exemplar_uvs(space, exemplar, targets, exemplar_uvs, plan=None, **plan_options):
    """The exemplar's own per-vertex UVs (``exemplar_uvs_from_corners``: (N, 2), NaN outside its
    UV-mapped vertices) copied to every target region, unblended (thesis 4.2: the exemplar's UVs,
    however they were made). Returns ``(uvs (N, 2), plan)``: the exemplar keeps its UVs, the
    target regions' vertices get the propagated ones, every other vertex is NaN."""
    uv = np.asarray(exemplar_uvs, dtype=np.float64)
    if plan is None:
        plan = plan_propagation(space, exemplar, targets, **plan_options)
    out, plan = propagate_attribute(space, plan.exemplar, targets, np.where(np.isfinite(uv), uv, 0.0),
                                    plan=plan, kind="scalar", blend=False)
    covered = np.zeros(len(out), dtype=bool)
    covered[plan.exemplar.vertices] = np.isfinite(uv[plan.exemplar.vertices, 0])
    covered[plan.vertices] = True
    out[~covered] = np.nan
    return out, plan
