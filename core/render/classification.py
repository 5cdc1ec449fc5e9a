"""Projected-tetrahedra classification: the Ternary Truth Table and the thick vertex
(thesis 3.4 "Projection", appendix C (PT classes 1-4, thick vertex), appendix D (the four
cross-product tests and the 81-entry Ternary Truth Table)).

The four tests of appendix D on the projected (post-divide) vertices p0..p3 are

    test1 = sign((p1-p0) x (p2-p0)).z      test2 = sign((p1-p0) x (p3-p0)).z
    test3 = sign((p2-p0) x (p3-p0)).z      test4 = sign((p1-p2) x (p1-p3)).z

and ``idTTT = 27 (test1+1) + 9 (test2+1) + 3 (test3+1) + (test4+1)``.

Derivation of the table from geometry (not copied from the thesis' garbled table): four points
in the plane have an affine dependency ``sum l_i p_i = 0, sum l_i = 0`` whose coefficients are the
signed minors ``l = (D0, -D1, D2, -D3)``, ``D_i`` the orientation of the triangle without vertex
``i``: ``D0 = test4, D1 = test3, D2 = test2, D3 = test1`` (as values). Radon's theorem: the points
with ``l_i > 0`` and those with ``l_i < 0`` have intersecting convex hulls, at the point
``X = sum_{l_i>0} l_i p_i / S = sum_{l_i<0} -l_i p_i / S`` (``S = sum_{l_i>0} l_i``). X is the
*thick vertex*: the projection where the view ray crosses the most material, entering on one
side's simplex and leaving on the other's. Hence:

* 1 positive vs 3 negative (or the reverse), no zero: **class 1**, the lone vertex projects inside
  the triangle of the others; 3 triangles.
* 2 vs 2: **class 2**, the two edges cross at X; 4 triangles.
* 1 vs 2 with one zero: **class 3**, the lone vertex projects onto the edge of the two; 2 triangles.
* 1 vs 1 with two zeros: **class 4**, two vertices project onto each other; 1 triangle.
* all zero (all four projections collinear): nothing is drawn (zero area). All signs of one
  kind (only >= 0 or only <= 0, not all zero) cannot occur (``sum l_i = 0``): 31 impossible
  entries, 50 valid ones (the thesis' 50 cases).

Table entry: ``(class, perm)``; the permutation orders the local vertices for the triangle fan
(see :data:`FAN`):

* class 1 ``perm = (t, a, b, c)``: t the lone (thick) vertex; fan (t; a, b, c) closed.
* class 2 ``perm = (a, b, c, d)``: edges ab and cd cross; silhouette cycle a, c, b, d.
* class 3 ``perm = (t, u, w, z)``: t on edge uw, z the zero vertex; triangles (t,u,z), (t,z,w).
* class 4 ``perm = (t, t2, z1, z2)``: t, t2 coincide; triangle (t, z1, z2).

Packed for GLSL as ``class | perm0 << 4 | perm1 << 6 | perm2 << 8 | perm3 << 10``.

Near-degenerate projections (the GPU stages ``pt_classify.glsl`` and this CPU version agree):
a test whose triangle has a height below :data:`COLLINEAR_PX` pixels (``|D| / longest edge``, in
pixels of the image), and whose Radon weight moves the thick vertex by less than that, counts as
zero, so a vertex within that distance of the line of two others is classified *on* it (class 3)
and two vertices that close coincide (class 4). Otherwise the
rasteriser's sub-pixel snapping (1/256 px on llvmpipe and D3D-class GPUs) can move the thick
vertex across a silhouette edge, folding the fan over itself: pixels covered twice or not at
all, with the thickness extrapolated far beyond the cell's (the bright pixels of fine regular
grids seen nearly edge-on, next to projected vertices). For the same reason the thick vertex of
classes 1, 3 and 4 is the lone vertex ``perm[0]`` itself, at the very clip position its thin
copies and the neighbouring cells use (:func:`thick_vertex` returns ``lone_is_back``), so shared
fan edges are bit-identical.
"""
from __future__ import annotations

import numpy as np

#: Number of triangles per class (index 0: nothing drawn).
TRIANGLES_PER_CLASS = np.array([0, 3, 4, 2, 1], dtype=np.int64)
#: Heights (pixels) below which three projected vertices count as collinear (module docstring):
#: the rasteriser's own snapping step. Measured against the exact reference (HAPT, default view):
#: 1/128 px cost neghip at 512^2 4 dB (61.1-61.5 against 65.2-65.3 dB at 1/256 and below: more
#: snapped cells lose slivers that hold pixel centres), 1/512 let the fans fold again on the
#: 48^3 CT-like grid at 96^2 (56.5 dB, 23/255 brighter) and neghip at 128^2 (61.2 dB);
#: 1/256 is the best of the four on all of them (tests/core/test_cameras.py, test_hapt.py).
COLLINEAR_PX = 1.0 / 256.0


def _entry(signs_lambda: tuple[int, int, int, int]) -> tuple[int, tuple[int, int, int, int]]:
    """(class, perm) for one sign vector of the affine dependency (see module docstring)."""
    pos = [i for i in range(4) if signs_lambda[i] > 0]
    neg = [i for i in range(4) if signs_lambda[i] < 0]
    zero = [i for i in range(4) if signs_lambda[i] == 0]
    if not pos or not neg:
        return 0, (0, 1, 2, 3)  # impossible pattern, or all collinear: nothing drawn
    small, large = (pos, neg) if len(pos) <= len(neg) else (neg, pos)
    if len(small) == 1 and len(large) == 3:
        return 1, (small[0], large[0], large[1], large[2])
    if len(small) == 2 and len(large) == 2:
        return 2, (pos[0], pos[1], neg[0], neg[1])
    if len(small) == 1 and len(large) == 2:
        return 3, (small[0], large[0], large[1], zero[0])
    # 1 vs 1, two zeros
    return 4, (small[0], large[0], zero[0], zero[1])


def tests_to_index(t1, t2, t3, t4):
    """idTTT from the four tests (values in {0, 1, 2} = sign + 1)."""
    return 27 * np.asarray(t1) + 9 * np.asarray(t2) + 3 * np.asarray(t3) + np.asarray(t4)


def _build_table() -> tuple[np.ndarray, np.ndarray]:
    classes = np.zeros(81, dtype=np.int64)
    perms = np.zeros((81, 4), dtype=np.int64)
    for idx in range(81):
        t1, t2, t3, t4 = idx // 27, (idx // 9) % 3, (idx // 3) % 3, idx % 3
        d3, d2, d1, d0 = t1 - 1, t2 - 1, t3 - 1, t4 - 1  # D3 = test1, D2 = test2, D1 = test3, D0 = test4
        lam = (d0, -d1, d2, -d3)
        c, p = _entry(lam)
        classes[idx] = c
        perms[idx] = p
    return classes, perms


#: The Ternary Truth Table: class (0 = nothing drawn) and vertex permutation per idTTT.
TTT_CLASS, TTT_PERM = _build_table()


def packed_table() -> np.ndarray:
    """(81,) int32: ``class | perm0 << 4 | perm1 << 6 | perm2 << 8 | perm3 << 10``."""
    p = TTT_PERM
    return (TTT_CLASS | p[:, 0] << 4 | p[:, 1] << 6 | p[:, 2] << 8 | p[:, 3] << 10).astype(np.int32)


def glsl_table() -> str:
    """The packed table as a GLSL array constructor (for a ``#define``)."""
    return "int[81](" + ",".join(str(int(v)) for v in packed_table()) + ")"


# --------------------------------------------------------------------------- CPU reference
def cross_tests(ndc_xy: np.ndarray) -> np.ndarray:
    """(M, 4) float64 cross-product values ``(c1, c2, c3, c4)`` of appendix D for projected
    vertices ``ndc_xy`` (M, 4, 2)."""
    p = np.asarray(ndc_xy, dtype=np.float64)

    def cz(a, b):
        return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]

    v1, v2, v3 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    v4, v5 = p[:, 1] - p[:, 2], p[:, 1] - p[:, 3]
    return np.stack([cz(v1, v2), cz(v1, v3), cz(v2, v3), cz(v4, v5)], axis=1)


#: The vertices of the triangle each test measures (test k: the triangle without vertex 3 - k).
_TEST_TRIANGLES = ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3))


def snapped_tests(ndc_xy: np.ndarray, half_viewport=None, eps_px: float = COLLINEAR_PX) -> np.ndarray:
    """The four tests of :func:`cross_tests`, in pixels^2 when ``half_viewport`` = (W/2, H/2) is
    given, each set to 0 when its triangle's height ``|D| / longest edge`` is at most ``eps_px``
    pixels *and* dropping its Radon weight moves the thick vertex by at most ``eps_px`` pixels
    (``|D| * R / S``, ``R`` the farthest distance from the weight's vertex to the others, ``S``
    the sum of the positive weights): a near-collinear triple seen in a long needle-like
    projection keeps its sign, its weight is not negligible there (module docstring). Without
    ``half_viewport`` the exact NDC values."""
    p = np.asarray(ndc_xy, dtype=np.float64)
    if half_viewport is None:
        return cross_tests(p)
    q = p * np.asarray(half_viewport, dtype=np.float64)
    c = cross_tests(q)
    edge = {}
    for i in range(4):
        for j in range(i + 1, 4):
            edge[i, j] = edge[j, i] = np.linalg.norm(q[:, i] - q[:, j], axis=1)
    weight_sum = 0.5 * np.abs(c).sum(axis=1)
    out = c.copy()
    for k, (a, b, d) in enumerate(_TEST_TRIANGLES):
        longest = np.maximum(np.maximum(edge[a, b], edge[a, d]), edge[b, d])
        lone = 3 - k  # the vertex whose Radon weight this test is
        reach = np.max([edge[lone, j] for j in range(4) if j != lone], axis=0)
        small = (np.abs(c[:, k]) <= eps_px * longest) & (np.abs(c[:, k]) * reach <= eps_px * weight_sum)
        out[:, k] = np.where(small, 0.0, c[:, k])
    return out


def classify(ndc_xy: np.ndarray, eps: float = 0.0, half_viewport=None):
    """Classify projected tetrahedra (appendix D). Returns ``(index, class, perm)``:
    idTTT (M,), class (M,) in 0..4 and the vertex permutation (M, 4).

    ``half_viewport`` (W/2, H/2): the near-collinear rule of the renderers (:func:`snapped_tests`);
    ``eps``: besides, cross products with ``|c| <= eps`` count as zero (0 = exact signs).
    """
    c = snapped_tests(ndc_xy, half_viewport)
    s = np.where(np.abs(c) <= eps, 0, np.sign(c)).astype(np.int64) + 1
    idx = tests_to_index(s[:, 0], s[:, 1], s[:, 2], s[:, 3])
    return idx, TTT_CLASS[idx], TTT_PERM[idx]


def affine_weights(ndc_xy: np.ndarray, half_viewport=None):
    """Radon weights of the thick vertex: ``(w_pos, w_neg)`` each (M, 4), non-negative, each row
    summing to 1 (0 where degenerate), with ``X = w_pos @ p = w_neg @ p`` (module docstring);
    ``half_viewport``: from the renderers' snapped tests (:func:`snapped_tests`)."""
    c = snapped_tests(ndc_xy, half_viewport)
    lam = np.stack([c[:, 3], -c[:, 2], c[:, 1], -c[:, 0]], axis=1)
    pos = np.maximum(lam, 0.0)
    neg = np.maximum(-lam, 0.0)
    sp = pos.sum(axis=1, keepdims=True)
    sn = neg.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        wp = np.where(sp > 0, pos / np.where(sp > 0, sp, 1), 0.0)
        wn = np.where(sn > 0, neg / np.where(sn > 0, sn, 1), 0.0)
    return wp, wn


def thick_vertex(view_positions: np.ndarray, clip_w: np.ndarray, ndc_xy: np.ndarray,
                 scalars: np.ndarray, half_viewport=None, extra: np.ndarray | None = None):
    """The thick vertex of each projected tetrahedron (appendix C, eq. C.1 generalised).

    Inputs per tetrahedron: view-space vertices (M, 4, 3), clip w (M, 4) (1 for orthographic),
    projected xy (M, 4, 2), scalars (M, 4). The two Radon simplices (a vertex, an edge or a face)
    both project to X; their points on the eye ray through X are found with perspective-correct
    weights ``w_i / clip_w_i`` (normalised), so the thickness is measured along the eye ray in
    view space. Returns ``(x_ndc (M, 2), front_view (M, 3), back_view (M, 3), scalar_front (M,),
    scalar_back (M,), thickness (M,))``; front = nearer the eye (larger view z).
    ``half_viewport``: the renderers' near-collinear rule (:func:`snapped_tests`).

    With ``extra`` (M, 4, K) per-vertex attributes (world positions, gradients), a dict instead,
    with those keys and ``extra_front``, ``extra_back`` (M, K) interpolated the same way, and
    ``lone_is_back`` (M,): the lone vertex ``perm[0]`` of classes 1, 3, 4 is the back end.
    """
    vp = np.asarray(view_positions, dtype=np.float64)
    w = np.asarray(clip_w, dtype=np.float64)
    s = np.asarray(scalars, dtype=np.float64)
    p = np.asarray(ndc_xy, dtype=np.float64)
    wp, wn = affine_weights(p, half_viewport)
    x_ndc = np.einsum("mi,mij->mj", wp, p)

    def on_ray(wts, values):
        q = wts / w
        q = q / np.maximum(q.sum(axis=1, keepdims=True), 1e-300)
        return np.einsum("mi,mi...->m...", q, values)

    pa, pb = on_ray(wp, vp), on_ray(wn, vp)
    a_front = pa[:, 2] >= pb[:, 2]

    def ends(a, b):
        f = a_front.reshape((-1,) + (1,) * (a.ndim - 1))
        return np.where(f, a, b), np.where(f, b, a)

    front, back = ends(pa, pb)
    s_front, s_back = ends(on_ray(wp, s), on_ray(wn, s))
    thickness = np.linalg.norm(front - back, axis=1)
    if extra is None:
        return x_ndc, front, back, s_front, s_back, thickness
    e = np.asarray(extra, dtype=np.float64)
    e_front, e_back = ends(on_ray(wp, e), on_ray(wn, e))
    lone = TTT_PERM[classify(p, half_viewport=half_viewport)[0], 0]
    lone_positive = wp[np.arange(len(p)), lone] > 0
    return {"x_ndc": x_ndc, "front": front, "back": back, "scalar_front": s_front,
            "scalar_back": s_back, "thickness": thickness, "extra_front": e_front,
            "extra_back": e_back, "lone_is_back": lone_positive != a_front}


def fan_triangles(cls: int, perm) -> list[tuple[int, int, int]]:
    """Triangles of one projected tetrahedron as local vertex indices, 4 = the thick vertex X
    (appendix C: 3, 4, 2 or 1 triangles for classes 1-4)."""
    X = 4
    if cls == 1:
        t, a, b, c = perm
        return [(X, a, b), (X, b, c), (X, c, a)]
    if cls == 2:
        a, b, c, d = perm
        return [(X, a, c), (X, c, b), (X, b, d), (X, d, a)]
    if cls == 3:
        t, u, w, z = perm
        return [(X, u, z), (X, z, w)]
    if cls == 4:
        t, t2, z1, z2 = perm
        return [(X, z1, z2)]
    return []
