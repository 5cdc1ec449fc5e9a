"""The exact CPU reference ray caster (thesis 3.1 and appendix B: Bunyk / VF-Ray cell walking;
thesis 2.1, eq 2.1: the emission-absorption integral; 2.1.1: partial pre-integration).

One ray per pixel centre (``Camera.pixel_rays``), integrated from the camera's near plane on
(:meth:`Camera.ray_start`; the far plane cuts nothing), the same part of the volume the GPU
renderers draw. The rays, all at once as numpy arrays of state:

1. *Where rays start.* Visible faces (VF-Ray): every boundary face that faces the eye is
   "rasterised" over the pixels of its screen bounding box (a face reaching behind a perspective
   eye is first clipped to the eye's front half-space) and intersected exactly (float64, inclusive
   barycentric test with a small tolerance, so a ray through an edge or vertex hits both/all
   faces there); the hits of each pixel, sorted by ray parameter, are the places where its ray
   enters the mesh (several for a non-convex mesh). Orthographic rays are extended backwards past
   every cell the near plane hides and start at their last entry before the plane. A perspective
   eye inside the mesh is located (the cells that contain it, by their face planes) and its rays
   start there, each in the one its direction runs into.
2. *Cell walk* (Bunyk): in the current tetrahedron the exit face is the face, among those the ray
   leaves through (``n . d > 0``), whose plane is hit first; ties within a tolerance (rays through
   edges or vertices) go to the most frontal face, and the face leading back to the previous
   tetrahedron is excluded. Across an interior face the walk continues in ``face_adjacency``;
   through a boundary face the ray resumes at its next entry hit beyond the exit point
   (non-convex meshes). A step that does not advance the ray (through an edge or vertex, into a
   zero-volume cell or a sliver the ray only touches) is replaced by a jump to the cell, among
   those sharing a vertex with the current one (VF-Ray's "Use set", thesis 3.1 "Handling
   Degeneracies"), that contains the ray just beyond its position and reaches farthest along it;
   without one the ray has left the mesh there. Every step therefore advances the ray or uses up
   an entry hit: the walk cannot cycle.
3. *Integration*: the scalar is linear along each segment (clamped to its cell's scalar range:
   near-flat cells have ill-conditioned gradients); the segment is split at every
   transfer-function entry it crosses, so that in every piece attenuation and colour are linear
   and the piece is integrated exactly by partial pre-integration (:func:`psi_table.psi`, closed
   form). Pieces and segments are composited front to back in transmittance space.

With ``step`` the pieces are instead cut to at most ``step`` and each is sampled once at its
midpoint (a Riemann sum, as a cross-check of the exact integration).

Result: (H, W, 4) float32 premultiplied RGBA, row 0 = bottom (the house image convention).
"""
from __future__ import annotations

import warnings

import numpy as np

from .camera import Camera
from .model import TET_FACES, TetVolume, signed_volumes
from .psi_table import psi
from .transfer_function import TF_SIZE, TransferFunction

#: Rays stop once their transmittance falls below this (error < 1e-7 in [0, 1] units).
MIN_TRANSMITTANCE = 1e-7


def tet_planes(volume: TetVolume):
    """Per-tetrahedron face planes: outward normals (M, 4, 3) float64 (length = twice the face
    area) and offsets (M, 4) with ``n . x = offset`` on face ``i`` (opposite vertex ``i``)."""
    p = volume.positions.astype(np.float64)
    tv = p[volume.tets]  # (M, 4, 3)
    fa = tv[:, TET_FACES[:, 0]]
    fb = tv[:, TET_FACES[:, 1]]
    fc = tv[:, TET_FACES[:, 2]]
    n = np.cross(fb - fa, fc - fa)
    # outward: away from the opposite vertex, whatever the winding of TET_FACES
    side = np.einsum("mij,mij->mi", n, fa - tv)
    n *= np.where(side < 0, -1.0, 1.0)[..., None]
    off = np.einsum("mij,mij->mi", n, fa)
    return n, off


def tet_linear_scalars(volume: TetVolume, flat: np.ndarray | None = None):
    """The linear scalar function of each tetrahedron: ``s(x) = g . x + c`` (normalised
    scalars), returned as gradients (M, 3) and constants (M,), float64. A cell of zero volume
    (:func:`flat_cells`, or ``flat`` when given; normalisation's rounding can leave some behind)
    gets ``g = 0`` and its mean scalar: rays cross it with zero length."""
    p = volume.positions.astype(np.float64)
    s = volume.normalized_scalars.astype(np.float64)
    tv = p[volume.tets]
    ts = s[volume.tets]
    e = tv[:, 1:] - tv[:, :1]  # (M, 3, 3) rows = edges
    ds = ts[:, 1:] - ts[:, :1]
    ok = ~(flat_cells(volume) if flat is None else flat)
    g = np.zeros((len(e), 3))
    g[ok] = np.linalg.solve(e[ok], ds[ok][..., None])[..., 0]
    c = np.where(ok, ts[:, 0] - np.einsum("mj,mj->m", g, tv[:, 0]), ts.mean(axis=1))
    return g, c


def flat_cells(volume: TetVolume) -> np.ndarray:
    """(M,) bool: cells of (numerically) zero volume, ``|6 V| <= 1e-12 e^3`` with ``e`` the
    cell's longest edge (normalisation's float32 rounding can flatten a sliver that the
    volume's own 1e-10 test kept)."""
    p = volume.positions.astype(np.float64)
    longest2 = np.zeros(volume.n_tets)
    for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)):
        e = p[volume.tets[:, i]] - p[volume.tets[:, j]]
        np.maximum(longest2, np.einsum("ij,ij->i", e, e), out=longest2)
    return np.abs(signed_volumes(p, volume.tets)) <= 1e-12 * longest2 ** 1.5


def _pixel_boxes(camera, a, b, c, w_min):
    """Screen bounding boxes (col0, col1, row0, row1) of the triangles (a, b, c) (K, 3) each;
    in perspective of the part of each triangle in front of the eye (clip ``w >= w_min``): the
    rest is never hit by a ray leaving the eye (an empty box when no part is)."""
    W, H = camera.width, camera.height
    pts = np.stack([a, b, c], axis=1)  # (K, 3, 3)
    k = len(a)
    clip = np.concatenate([pts, np.ones((k, 3, 1))], axis=2) @ camera.view_projection.T  # (K, 3, 4)
    if camera.is_perspective:
        w = clip[..., 3]
        corners = [np.where((w >= w_min)[..., None], clip, np.nan)]
        for i, j in ((0, 1), (1, 2), (2, 0)):  # where the edges cross w = w_min
            wi, wj = w[:, i], w[:, j]
            cross = (wi - w_min) * (wj - w_min) < 0
            t = np.where(cross, (w_min - wi) / np.where(cross, wj - wi, 1.0), 0.0)
            q = clip[:, i] + t[:, None] * (clip[:, j] - clip[:, i])
            corners.append(np.where(cross[:, None], q, np.nan)[:, None])
        clip = np.concatenate(corners, axis=1)  # (K, 6, 4), NaN rows: not a corner
    visible = np.isfinite(clip[..., 3])
    w = np.where(visible, clip[..., 3], 1.0)
    col = (clip[..., 0] / w + 1.0) * 0.5 * W - 0.5
    row = (clip[..., 1] / w + 1.0) * 0.5 * H - 0.5
    big = np.inf
    pad = 1e-6
    c0 = np.ceil(np.where(visible, col, big).min(axis=1) - pad)
    c1 = np.floor(np.where(visible, col, -big).max(axis=1) + pad)
    r0 = np.ceil(np.where(visible, row, big).min(axis=1) - pad)
    r1 = np.floor(np.where(visible, row, -big).max(axis=1) + pad)
    # (a box with no corner in front of the eye is (W, -1, H, -1): empty)
    return tuple(np.clip(x, lo, hi).astype(np.int64)
                 for x, lo, hi in ((c0, 0, W), (c1, -1, W - 1), (r0, 0, H), (r1, -1, H - 1)))


def _boundary_hits(volume, camera, normals, origins, dirs, w_min):
    """All entries of pixel rays into the mesh through front-facing boundary faces.

    Returns (pixel, t, tet) arrays sorted by pixel then t.
    """
    adj = volume.face_adjacency
    flat = np.flatnonzero(adj.reshape(-1) < 0)
    btet, bface = flat // 4, flat % 4
    n = normals[btet, bface]
    p = volume.positions.astype(np.float64)
    tri = volume.tets[btet[:, None], TET_FACES[bface]]
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    if camera.is_perspective:
        facing = np.einsum("ij,ij->i", n, a - camera.eye[None, :]) < 0
    else:
        facing = n @ camera.view_direction < 0
    btet, a, b, c = btet[facing], a[facing], b[facing], c[facing]
    W = camera.width
    empty = (np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64))
    if len(btet) == 0:
        return empty
    c0, c1, r0, r1 = _pixel_boxes(camera, a, b, c, w_min)
    nc = np.maximum(c1 - c0 + 1, 0)
    nr = np.maximum(r1 - r0 + 1, 0)
    cnt = nc * nr
    keep = cnt > 0
    pix_all, t_all, tet_all = [], [], []
    idx_tri = np.flatnonzero(keep)
    # process in chunks of triangles to bound memory
    csum = np.cumsum(cnt[idx_tri])
    chunk = 4_000_000
    start = 0
    while start < idx_tri.size:
        base = csum[start - 1] if start else 0
        stop = int(np.searchsorted(csum, base + chunk, side="right"))
        stop = max(stop, start + 1)
        sel = idx_tri[start:stop]
        cs = cnt[sel]
        total = int(cs.sum())
        f = np.repeat(np.arange(sel.size), cs)
        local = np.arange(total) - np.repeat(np.cumsum(cs) - cs, cs)
        ncs = nc[sel][f]
        rr = r0[sel][f] + local // ncs
        cc = c0[sel][f] + local % ncs
        pix = rr * W + cc
        o = origins[pix]
        d = dirs[pix]
        ti = sel[f]
        A, B, C = a[ti], b[ti], c[ti]
        e1, e2 = B - A, C - A
        pv = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, pv)
        ok = np.abs(det) > 1e-300
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = o - A
        u = np.einsum("ij,ij->i", tv, pv) * inv
        qv = np.cross(tv, e1)
        v = np.einsum("ij,ij->i", d, qv) * inv
        t = np.einsum("ij,ij->i", e2, qv) * inv
        eps = 1e-9
        hit = ok & (u >= -eps) & (v >= -eps) & (u + v <= 1.0 + eps) & (t > 0)
        pix_all.append(pix[hit])
        t_all.append(t[hit])
        tet_all.append(btet[ti[hit]])
        start = stop
    if not pix_all:
        return empty
    pix = np.concatenate(pix_all)
    t = np.concatenate(t_all)
    tet = np.concatenate(tet_all)
    order = np.lexsort((t, pix))
    return pix[order], t[order], tet[order]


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


def _cell_intervals(normals, offsets, flat, cells, o, d, tol):
    """Parameter intervals ``[enter, exit]`` (K,) of the rays ``o + t d`` (K, 3) in ``cells``
    (K,), clipped by the cells' four planes; empty (exit = -inf) for flat cells."""
    n = normals[cells]
    den = np.einsum("kij,kj->ki", n, d)
    num = offsets[cells] - np.einsum("kij,kj->ki", n, o)
    nl = np.linalg.norm(n, axis=2)
    small = np.abs(den) <= 1e-12 * nl
    with np.errstate(divide="ignore", invalid="ignore"):
        t = num / np.where(small, 1.0, den)
    enter = np.where(~small & (den < 0), t, -np.inf).max(axis=1)
    leave = np.where(~small & (den > 0), t, np.inf).min(axis=1)
    outside = (small & (num < -tol * nl)).any(axis=1) | flat[cells]
    return enter, np.where(outside, -np.inf, leave)


def _vertex_cells(volume: TetVolume):
    """CSR of the cells around each vertex: (start (N + 1,), cells)."""
    flat = volume.tets.reshape(-1).astype(np.int64)
    order = np.argsort(flat, kind="stable")
    start = np.concatenate([[0], np.cumsum(np.bincount(flat, minlength=volume.n_vertices))])
    return start, order // 4


def _farthest_cells(pair_ray, pair_cell, t0, origins, dirs, normals, offsets, flat, tol, n_rays):
    """For rays ``0..n_rays-1`` at parameters ``t0`` and candidate (ray, cell) pairs: the cell
    that contains each ray just beyond ``t0`` and reaches farthest along it (-1: none)."""
    enter, leave = _cell_intervals(normals, offsets, flat, pair_cell, origins[pair_ray], dirs[pair_ray], tol)
    ok = (enter <= t0[pair_ray] + tol) & (leave > t0[pair_ray] + tol)
    best = np.full(n_rays, -1, dtype=np.int64)
    if ok.any():
        pr, pc, lv = pair_ray[ok], pair_cell[ok], leave[ok]
        o = np.lexsort((-lv, pr))
        first = np.concatenate([[True], pr[o][1:] != pr[o][:-1]])
        best[pr[o][first]] = pc[o][first]
    return best


def _eye_cells(volume, normals, offsets, flat, eye, tol):
    """The cells whose closed volume contains the point ``eye`` (by their face planes)."""
    nl = np.linalg.norm(normals, axis=2)
    inside = (normals @ eye - offsets <= tol * nl).all(axis=1) & ~flat
    return np.flatnonzero(inside)


def render_reference(volume: TetVolume, camera: Camera, tf: TransferFunction, *, step=None,
                     background=None, stats: dict | None = None) -> np.ndarray:
    """Render ``volume`` by exact ray casting; (H, W, 4) float32 premultiplied RGBA, row 0 bottom.

    ``step``: None for the exact integration, else a maximum sample spacing (Riemann sum).
    ``background``: None (transparent black) or an RGB(A) colour the image is composited over.
    ``stats``: a dict filled with counts (rays, entries, steps, segments, jumps (the degenerate
    steps of the module docstring), lost rays: always 0, a lost ray is a bug).
    Any camera: the volume is integrated from the camera's near plane on, the eye may be inside.
    """
    if step is not None and not step > 0:
        raise ValueError(f"step must be positive, got {step}")
    H, W = camera.height, camera.width
    origins, dirs = camera.pixel_rays()
    origins = origins.reshape(-1, 3).astype(np.float64)
    dirs = dirs.reshape(-1, 3).astype(np.float64)
    t_start = camera.ray_start(origins, dirs)  # the near plane
    normals, offsets = tet_planes(volume)
    flat = flat_cells(volume)
    grad, const = tet_linear_scalars(volume, flat)
    cell_s = volume.normalized_scalars.astype(np.float64)[volume.tets]
    s_lo, s_hi = cell_s.min(axis=1), cell_s.max(axis=1)
    adj = volume.face_adjacency.astype(np.int64)
    nlen = np.linalg.norm(normals, axis=2)
    scale = float(np.linalg.norm(volume.bbox[1] - volume.bbox[0])) or 1.0
    tol_t = 1e-9 * scale
    if not camera.is_perspective:
        # parallel rays start behind every cell the near plane hides, at their last entry
        # before the plane (step 1 of the module docstring)
        hidden = -float(camera.near_distances(volume.positions).min())
        if hidden > 0:
            origins -= (hidden + 1e-6 * scale) * dirs
            t_start = t_start + hidden + 1e-6 * scale

    fpix, ft, ftet = _boundary_hits(volume, camera, normals, origins, dirs, w_min=tol_t)
    npix = H * W
    fstart = np.searchsorted(fpix, np.arange(npix), side="left")
    fend = np.searchsorted(fpix, np.arange(npix), side="right")

    colour = np.zeros((npix, 3))
    depth = np.zeros(npix)  # optical depth so far
    stars = None
    jumps = 0

    def jump(rays, cells, t0):
        """The cells the rays continue in from ``cells`` at ``t0`` (-1: none): among those
        sharing a vertex with ``cells``."""
        nonlocal stars, jumps
        if stars is None:
            stars = _vertex_cells(volume)
        start, members = stars
        v = volume.tets[cells].astype(np.int64)  # (K, 4)
        counts = start[v + 1] - start[v]
        pair_ray = np.repeat(np.repeat(np.arange(len(rays)), 4), counts.reshape(-1))
        first = np.repeat(start[v].reshape(-1), counts.reshape(-1))
        offs = np.arange(counts.sum()) - np.repeat(np.cumsum(counts.reshape(-1)) - counts.reshape(-1),
                                                   counts.reshape(-1))
        jumps += len(rays)
        return _farthest_cells(pair_ray, members[first + offs], t0, origins[rays], dirs[rays],
                               normals, offsets, flat, tol_t, len(rays))

    # where each ray starts: its last entry hit before the near plane (else its first one) ...
    has = fend > fstart
    before = np.bincount(fpix[ft <= t_start[fpix]], minlength=npix)
    first = fstart + np.maximum(before - 1, 0)
    ray = np.flatnonzero(has)
    tet = ftet[first[ray]]
    t_in = ft[first[ray]]
    ptr = first[ray] + 1
    # ... or, for a perspective eye inside the mesh, the eye's cell its direction runs into
    if camera.is_perspective:
        inside = _eye_cells(volume, normals, offsets, flat, camera.eye, tol_t)
        if inside.size:
            every = np.arange(npix)
            pair_ray = np.repeat(every, inside.size)
            pair_cell = np.tile(inside, npix)
            start_cell = _farthest_cells(pair_ray, pair_cell, np.zeros(npix), origins, dirs, normals,
                                         offsets, flat, tol_t, npix)
            from_eye = np.flatnonzero(start_cell >= 0)
            other = ray[start_cell[ray] < 0]
            ray = np.concatenate([from_eye, other])
            tet = np.concatenate([start_cell[from_eye], ftet[first[other]]])
            t_in = np.concatenate([np.zeros(from_eye.size), ft[first[other]]])
            ptr = np.concatenate([fstart[from_eye], first[other] + 1])
    prev = np.full(ray.size, -1, dtype=np.int64)
    nsteps = np.zeros(ray.size, dtype=np.int64)
    max_steps = 4 * (volume.n_tets + len(ft)) + 16  # a safety net: every step advances
    total_steps = 0
    total_segments = 0
    lost = 0
    entries = int(ray.size)

    while ray.size:
        o, d = origins[ray], dirs[ray]
        N = normals[tet]
        den = np.einsum("aij,aj->ai", N, d)
        num = offsets[tet] - np.einsum("aij,aj->ai", N, o)
        leaving = den > 1e-12 * nlen[tet]
        with np.errstate(divide="ignore", invalid="ignore"):
            tface = np.where(leaving, num / np.where(leaving, den, 1.0), np.inf)
        back = (adj[tet] == prev[:, None]) & (prev[:, None] >= 0)
        tmasked = np.where(back, np.inf, tface)
        none_left = ~np.isfinite(tmasked).any(axis=1)
        tmasked[none_left] = tface[none_left]
        tmin = tmasked.min(axis=1)
        tied = tmasked <= (tmin + tol_t)[:, None]
        frontal = np.where(tied, den / np.maximum(nlen[tet], 1e-300), -np.inf)
        face = np.argmax(frontal, axis=1)
        advances = np.isfinite(tmin) & (tmin > t_in + tol_t)
        t_out = np.where(advances, tmin, t_in)

        # integrate the visible part (beyond the near plane) of [t_in, t_out] in this tetrahedron
        ts = t_start[ray]
        ta, tb = np.maximum(t_in, ts), np.maximum(t_out, ts)
        g, c0 = grad[tet], const[tet]
        gd = np.einsum("ij,ij->i", g, d)
        s0 = np.einsum("ij,ij->i", g, o) + c0
        sf = np.clip(s0 + gd * ta, s_lo[tet], s_hi[tet])
        sb = np.clip(s0 + gd * tb, s_lo[tet], s_hi[tet])
        length = tb - ta
        live = (length > 0) & ~tf.transparent(np.clip(sf, 0, 1), np.clip(sb, 0, 1))
        if live.any():
            li = np.flatnonzero(live)
            seg_rgb, seg_E = integrate_segments(sf[li], sb[li], length[li], tf, step)
            r = ray[li]
            colour[r] += np.exp(-depth[r])[:, None] * seg_rgb
            depth[r] += seg_E
            total_segments += li.size
        total_steps += ray.size
        nsteps += 1

        nxt = np.where(advances, adj[tet, face], -1)
        new_tet = np.where(nxt >= 0, nxt, tet)
        new_prev = np.where(nxt >= 0, tet, -1)
        new_tin = t_out.copy()
        # a step that does not advance: on to the cell around that reaches farthest
        stalled = np.flatnonzero(~advances)
        if stalled.size:
            best = jump(ray[stalled], tet[stalled], t_in[stalled])
            found = best >= 0
            new_tet[stalled[found]] = best[found]
            new_prev[stalled[found]] = -1
            nxt[stalled[found]] = best[found]
        # boundary exits: next entry hit beyond the exit point
        out = nxt < 0
        if out.any() and not len(ft):  # no entry hits at all (a perspective eye inside)
            new_tet[out] = -1
        elif out.any():
            oi = np.flatnonzero(out)
            p_ = ptr[oi]
            end = fend[ray[oi]]
            # entries behind the exit point are spent; one at the exit point (a face of a
            # removed zero-volume cell, or a concave ridge) is taken. Each entry is used once,
            # so the walk always advances.
            limit = t_out[oi] - tol_t
            while True:
                adv = (p_ < end) & (ft[np.minimum(p_, len(ft) - 1)] <= limit)
                if not adv.any():
                    break
                p_ = p_ + adv
            has = p_ < end
            ptr[oi] = p_ + has
            safe = np.minimum(p_, len(ft) - 1)
            new_tet[oi] = np.where(has, ftet[safe], -1)
            new_tin[oi] = np.where(has, np.maximum(ft[safe], t_out[oi]), t_out[oi])
            new_prev[oi] = -1
            entries += int(has.sum())
        alive = (new_tet >= 0) & (depth[ray] < -np.log(MIN_TRANSMITTANCE))
        over = alive & (nsteps >= max_steps)
        if over.any():
            lost += int(over.sum())
            alive &= ~over
        ray, tet, t_in, prev = ray[alive], new_tet[alive], new_tin[alive], new_prev[alive]
        ptr, nsteps = ptr[alive], nsteps[alive]

    if lost:
        warnings.warn(f"reference renderer: {lost} rays exceeded {max_steps} steps and were cut", stacklevel=2)
    alpha = 1.0 - np.exp(-depth)
    img = np.concatenate([colour, alpha[:, None]], axis=1).reshape(H, W, 4)
    if background is not None:
        bg = np.asarray(background, dtype=np.float64).reshape(-1)
        if bg.size == 3:
            bg = np.append(bg, 1.0)
        if bg.size != 4:
            raise ValueError(f"background must be RGB or RGBA, got {background!r}")
        bg = np.concatenate([bg[:3] * bg[3], bg[3:]])  # premultiply
        img = img + (1.0 - img[..., 3:4]) * bg
    if stats is not None:
        stats.update(rays=npix, entry_hits=int(len(ft)), entries=entries, steps=int(total_steps),
                     segments=int(total_segments), jumps=jumps, lost=lost)
    return img.astype(np.float32)
