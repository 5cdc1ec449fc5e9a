"""Local frame per vertex for the SAMPLE heightmap (thesis 4.1, Figure 4.2).

The heightmap grid lies on the vertex tangent plane (position + normal) and is aligned with the two
principal curvature directions.  The thesis notes that these directions are not robust, which does
not matter for the descriptor (Zernike magnitudes are rotation invariant) but gives the
propagation a starting alignment (thesis 4.1, "Propagating Mesh Processing").

* normal ``w``: angle-weighted average of the incident unit face normals (Thurmer & Wuthrich;
  area-weighted as an option; fallback where they cancel: the normal of the largest incident
  face);
* ``tangent_u``: the maximal-curvature direction of a least-squares shape operator over each one
  ring (``shape_operator_directions``), projected onto the tangent plane; where it is undefined
  (flat or umbilic regions, degenerate fits, nearly parallel to the normal) a stable fallback:
  the world axis least aligned with the normal, projected onto the tangent plane;
* ``tangent_v = w x u`` so that (u, v, w) is right-handed (u x v = w).

Why not pymeshlab's quadric fitting (``compute_curvature_principal_directions_per_vertex``, the
default until issue 11): it aborts the whole process with "double free or corruption" -- no
exception; inside Blender the user's session dies with its unsaved work -- on open jittered
sheets, folds and meshes scaled to 1e-30 or 1e30 (issue 11's measurement; reproduced here on a
sphere at both scales, not on the sheets of tests/core/hostile_meshes.py), and
measured against the shape operator (``bench/sample_frames.py``, each case in its own process,
pymeshlab 2025.7, docs/benchmarks.md) it is nowhere better where it works:
* exact principal directions (Monge patch z = f(x, y) on regular, stretched and jittered
  triangulations; a cylinder on a regular and a jittered one): angle to the maximal-|k|
  direction median 0.4-0.5 degrees (p90 1.0-1.5) with the shape operator, 44-47 degrees (p90
  ~90: it often returns the other principal direction) with pymeshlab, whose directions are also
  33-37 degrees off the nearest principal direction at the 90th percentile (34 on the jittered
  cylinder);
* planted copies (tests/core/sample_synthetic.py, seeds 1-2, every copy centre queried; the
  re-triangulated propagation test, seeds 0-9, 30 copies mapped): query precision and recall
  1.0 with both; propagation mapping error median 0.028 eps, largest 0.086 eps with both;
* real meshes: bumpy-cube, every bump's 5 nearest regions on the other bumps with both;
  cycloidal gear lobes (tests/core/test_real_meshes.py's metric) precision p10 / median
  0.27 / 0.89 and lobe recall 0.42 / 0.69 with the shape operator, 0.30 / 0.90 and 0.44 / 0.71
  with pymeshlab -- whose fitting returns nothing on the gear, so all 21,384 vertices took the
  fallback axis frame: that row compares the shape operator with world-axis frames, within the
  test's bars either way; on the 220 x 220 sheets pymeshlab leaves 10% of the vertices (the
  whole plain sheet) without a direction, the shape operator none where the sheet is curved;
* time (loaded machine): 0.6 s (bumpy-cube, 20K vertices) and 2.3 s (armadillo, 43K) vs 2.5 s
  and 4.8 s.
So the shape operator is the only estimate; pymeshlab stays in ``bench/sample_frames.py`` as the
peer of that measurement, run in child processes.
"""
from __future__ import annotations

import numpy as np

__all__ = ["NORMAL_WEIGHTINGS", "vertex_normals", "shape_operator_directions", "vertex_frames",
           "fallback_tangent"]


NORMAL_WEIGHTINGS = ("angle", "area")


def vertex_normals(vertices, faces, weighting: str = "angle") -> np.ndarray:
    """Vertex normals, unit length, (N, 3) float64 (the heightmap's w axis, thesis 4.1, Fig. 4.2).

    ``weighting="angle"`` (default): each incident face contributes its unit normal times its
    corner angle at the vertex (Thurmer & Wuthrich 1998), independent of how the surface around
    the vertex is split into triangles; ``"area"``: the face normal times the face area (long,
    thin CAD triangles then pull the normal towards themselves: on the cycloidal gear's rims
    12-37 degrees between otherwise identical vertices, tests/core/test_real_meshes.py).
    Degenerate faces contribute nothing.
    """
    if weighting not in NORMAL_WEIGHTINGS:
        raise ValueError(f"vertex_normals: unknown weighting {weighting!r} "
                         f"(use one of {', '.join(NORMAL_WEIGHTINGS)})")
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # |fn| = 2 * area
    normals = np.zeros_like(v)
    if weighting == "area":
        for c in range(3):
            normals[:, c] = sum(np.bincount(f[:, k], weights=fn[:, c], minlength=len(v))
                                for k in range(3))
    else:
        face_len = np.linalg.norm(fn, axis=1)
        unit = np.zeros_like(fn)
        nz = face_len > 0
        unit[nz] = fn[nz] / face_len[nz, None]
        for k in range(3):
            a = v[f[:, (k + 1) % 3]] - v[f[:, k]]
            b = v[f[:, (k + 2) % 3]] - v[f[:, k]]
            # corner angle at corner k: atan2(|a x b|, a . b) (stable for small and large angles)
            angle = np.arctan2(face_len, np.einsum("ij,ij->i", a, b))
            for c in range(3):
                normals[:, c] += np.bincount(f[:, k], weights=unit[:, c] * angle,
                                             minlength=len(v))
    length = np.linalg.norm(normals, axis=1)
    face_len = np.linalg.norm(fn, axis=1)
    # cancelled: relative to the largest face (area) / to a full turn of corner angles (angle)
    bad = length <= 1e-9 * (face_len.max(initial=0.0) if weighting == "area" else 1.0)
    if np.any(bad):
        # normals cancelled (inconsistent orientation, non-manifold fins): largest incident face
        best = np.full(len(v), -1.0)
        best_face = np.full(len(v), -1, dtype=np.int64)
        for k in range(3):
            idx = f[:, k]
            order = np.lexsort((face_len, idx))  # per vertex, largest face last
            last = np.r_[np.flatnonzero(np.diff(idx[order])), len(order) - 1]
            cand = order[last]
            upd = face_len[cand] > best[idx[cand]]
            best[idx[cand][upd]] = face_len[cand][upd]
            best_face[idx[cand][upd]] = cand[upd]
        fix = bad & (best_face >= 0)
        normals[fix] = fn[best_face[fix]]
        length = np.linalg.norm(normals, axis=1)
    out = np.zeros_like(v)
    ok = length > 0
    out[ok] = normals[ok] / length[ok, None]
    out[~ok] = (0.0, 0.0, 1.0)
    return out


def fallback_tangent(normals) -> np.ndarray:
    """The world axis least aligned with each normal, projected onto the tangent plane."""
    n = np.asarray(normals, dtype=np.float64)
    axis = np.zeros_like(n)
    axis[np.arange(len(n)), np.argmin(np.abs(n), axis=1)] = 1.0
    t = axis - np.sum(axis * n, axis=1, keepdims=True) * n
    return t / np.linalg.norm(t, axis=1, keepdims=True)


def shape_operator_directions(vertices, faces, normals, smoothing: int = 1):
    """First principal direction (N, 3) from a least-squares shape operator per vertex.

    For every edge (i, j) the change of normal n_j - n_i, expressed in vertex i's tangent basis,
    is fitted by S (p_j - p_i) with S symmetric 2x2 (the shape operator / Weingarten map,
    Rusinkiewicz 2004 style, solved per vertex over its one ring).  S is taken to 3-D as the
    tensor B S B^T and averaged over the one ring ``smoothing`` times; the eigenvector of the
    largest |eigenvalue| (the maximal-curvature direction) of the tangential part is returned.
    Zero rows where the fit is degenerate (fewer than two independent edge directions).
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    n = np.asarray(normals, np.float64)
    nv = len(v)
    e1 = fallback_tangent(n)
    e2 = np.cross(n, e1)
    src = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    dst = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    dp = v[dst] - v[src]
    dn = n[dst] - n[src]
    a = np.einsum("ij,ij->i", dp, e1[src])
    b = np.einsum("ij,ij->i", dp, e2[src])
    c = np.einsum("ij,ij->i", dn, e1[src])
    d = np.einsum("ij,ij->i", dn, e2[src])
    # rows [a, b, 0] -> c and [0, a, b] -> d for x = (s11, s12, s22)
    def acc(w):
        return np.bincount(src, weights=w, minlength=nv)
    ata = np.empty((nv, 3, 3))
    ata[:, 0, 0] = acc(a * a)
    ata[:, 0, 1] = ata[:, 1, 0] = acc(a * b)
    ata[:, 1, 1] = acc(b * b + a * a)
    ata[:, 1, 2] = ata[:, 2, 1] = acc(a * b)
    ata[:, 0, 2] = ata[:, 2, 0] = 0.0
    ata[:, 2, 2] = acc(b * b)
    aty = np.stack([acc(a * c), acc(b * c + a * d), acc(b * d)], axis=1)
    scale = np.trace(ata, axis1=1, axis2=2)
    ok = scale > 0
    ata[ok] /= scale[ok, None, None]
    aty[ok] /= scale[ok, None]
    good = ok & (np.linalg.det(ata) > 1e-9)
    x = np.zeros((nv, 3))
    x[good] = np.linalg.solve(ata[good], aty[good][..., None])[..., 0]
    # 3-D tensor T = s11 e1e1 + s12 (e1e2 + e2e1) + s22 e2e2
    t = (x[:, 0, None, None] * e1[:, :, None] * e1[:, None, :]
         + x[:, 1, None, None] * (e1[:, :, None] * e2[:, None, :] + e2[:, :, None] * e1[:, None, :])
         + x[:, 2, None, None] * e2[:, :, None] * e2[:, None, :])
    t[~good] = 0.0
    for _ in range(int(smoothing)):
        flat = t.reshape(nv, 9)
        summed = flat + np.stack([np.bincount(src, weights=flat[dst, k], minlength=nv)
                                  for k in range(9)], axis=1)
        count = 1.0 + np.bincount(src, minlength=nv)
        t = (summed / count[:, None]).reshape(nv, 3, 3)
    # back to each vertex's own tangent basis
    s11 = np.einsum("ni,nij,nj->n", e1, t, e1)
    s12 = np.einsum("ni,nij,nj->n", e1, t, e2)
    s22 = np.einsum("ni,nij,nj->n", e2, t, e2)
    # eigenvector of the largest |eigenvalue| of [[s11, s12], [s12, s22]]
    half = 0.5 * (s11 + s22)
    rad = np.hypot(0.5 * (s11 - s22), s12)
    lam = np.where(half >= 0, half + rad, half - rad)
    vx, vy = s12, lam - s11
    alt = np.abs(vx) + np.abs(vy) < 1e-12 * (np.abs(lam) + 1e-300)
    vx = np.where(alt, lam - s22, vx)
    vy = np.where(alt, s12, vy)
    direction = vx[:, None] * e1 + vy[:, None] * e2
    length = np.linalg.norm(direction, axis=1)
    defined = (rad > 1e-6 * (np.abs(half) + rad + 1e-300)) & (length > 0) & good
    out = np.zeros_like(v)
    out[defined] = direction[defined] / length[defined, None]
    return out


def vertex_frames(vertices, faces, min_projection: float = 0.1, method="shape_operator",
                  normal_weighting: str = "angle"):
    """Local frames: (normals, tangent_u, tangent_v, curvature_used), each (N, 3) / (N,) bool.

    ``method``: "shape_operator" (``shape_operator_directions``, the only built-in estimate, see
    the module docstring) or a callable ``(vertices, faces, normals) -> (N, 3)`` first principal
    directions (None or zero rows where undefined), e.g. a peer estimate in a benchmark.
    ``normal_weighting``: "angle" (default) or "area", see ``vertex_normals``.

    ``curvature_used[i]`` is False where the fallback tangent was taken (principal direction
    missing, non-finite, or its tangential part shorter than ``min_projection``).
    """
    normals = vertex_normals(vertices, faces, weighting=normal_weighting)
    if method == "shape_operator":
        d1 = shape_operator_directions(vertices, faces, normals)
    elif callable(method):
        d1 = method(vertices, faces, normals)
    else:
        raise ValueError(f"vertex_frames: unknown method {method!r} (use 'shape_operator' or a "
                         "callable)")
    tangent_u = fallback_tangent(normals)
    used = np.zeros(len(normals), dtype=bool)
    if d1 is not None:
        d1 = np.where(np.isfinite(d1), d1, 0.0)
        proj = d1 - np.sum(d1 * normals, axis=1, keepdims=True) * normals
        plen = np.linalg.norm(proj, axis=1)
        dlen = np.linalg.norm(d1, axis=1)
        used = (dlen > 0) & (plen > min_projection * np.maximum(dlen, 1e-300))
        tangent_u[used] = proj[used] / plen[used, None]
    tangent_v = np.cross(normals, tangent_u)
    tangent_v /= np.linalg.norm(tangent_v, axis=1, keepdims=True)
    return normals, tangent_u, tangent_v, used


def orient_frames(tangent_u, tangent_v, heightmaps):
    """Fix the sign ambiguity of principal directions (u and -u are both principal) intrinsically:
    turn each frame by 180 degrees (u, v -> -u, -v, heightmap rotated by 180 degrees, exact on
    the symmetric grid) where the heightmap's first moment along u, sum h(u, v) u, is negative.
    Rigid copies of a region then get the same frame relative to the surface.
    Returns (tangent_u, tangent_v, heightmaps) (new arrays where flipped).
    """
    grid = heightmaps.shape[-1]
    coord = (np.arange(grid) + 0.5) / grid * 2.0 - 1.0  # column j -> u
    moment = np.einsum("nij,j->n", np.nan_to_num(heightmaps, nan=0.0), coord)
    flip = moment < 0
    if np.any(flip):
        tangent_u = tangent_u.copy()
        tangent_v = tangent_v.copy()
        heightmaps = heightmaps.copy()
        tangent_u[flip] *= -1.0
        tangent_v[flip] *= -1.0
        heightmaps[flip] = heightmaps[flip][:, ::-1, ::-1]
    return tangent_u, tangent_v, heightmaps


#: Smallest region-averaged first moment (in units of eps^3 / eps, i.e. about pi/4 x the slope
#: of the heights) that defines a rising direction; below it the frame keeps its fallback tangent.
RISING_MIN_MOMENT = 1e-3


def rising_frames(normals, rising, fallback):
    """Intrinsic tangent frames for surface sampling: u along ``rising`` (N, 3), the
    region-averaged direction in which the samples' heights rise (their heightmaps' first moments
    sum h (u, v) dA as 3-D tangent vectors), projected onto each vertex's tangent plane; the
    ``fallback`` tangent where that projection is shorter than ``RISING_MIN_MOMENT``.
    Like principal directions the frame turns with the surface (rigid copies get the same frame
    relative to their shape), and it is oriented: the first moment along u is positive
    (``orient_frames``'s rule).  Returns (tangent_u, tangent_v, defined) float64 / bool."""
    n = np.asarray(normals, np.float64)
    r = np.asarray(rising, np.float64)
    r = r - np.einsum("ij,ij->i", r, n)[:, None] * n
    length = np.linalg.norm(r, axis=1)
    defined = length > RISING_MIN_MOMENT
    tu = np.array(fallback, dtype=np.float64)
    tu[defined] = r[defined] / length[defined, None]
    tv = np.cross(n, tu)
    tv /= np.linalg.norm(tv, axis=1, keepdims=True)
    return tu, tv, defined
