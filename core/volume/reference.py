"""The exact CPU reference ray caster (thesis 3.1 and appendix B: Bunyk / VF-Ray cell walking;
thesis 2.1, eq 2.1: the emission-absorption integral; 2.1.1: partial pre-integration).

One ray per pixel centre (``Camera.pixel_rays``). The rays, all at once as numpy arrays of state:

1. *Visible faces* (VF-Ray): every boundary face that faces the eye is "rasterised" over the
   pixels of its screen bounding box and intersected exactly (float64, inclusive barycentric
   test with a small tolerance, so a ray through an edge or vertex hits both/all faces there);
   the hits of each pixel, sorted by ray parameter, are the places where its ray enters the mesh
   (several for a non-convex mesh).
2. *Cell walk* (Bunyk): in the current tetrahedron the exit face is the face, among those the ray
   leaves through (``n . d > 0``), whose plane is hit first; ties within a tolerance (rays through
   edges or vertices) go to the most frontal face, and the face leading back to the previous
   tetrahedron is excluded, so a ray never bounces. Across an interior face the walk continues in
   ``face_adjacency``; through a boundary face the ray resumes at its next entry hit beyond the
   exit point (non-convex meshes).
3. *Integration*: the scalar is linear along each segment; the segment is split at every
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
from .model import TET_FACES, TetVolume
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


def tet_linear_scalars(volume: TetVolume):
    """The linear scalar function of each tetrahedron: ``s(x) = g . x + c`` (normalised
    scalars), returned as gradients (M, 3) and constants (M,), float64."""
    p = volume.positions.astype(np.float64)
    s = volume.normalized_scalars.astype(np.float64)
    tv = p[volume.tets]
    ts = s[volume.tets]
    e = tv[:, 1:] - tv[:, :1]  # (M, 3, 3) rows = edges
    ds = ts[:, 1:] - ts[:, :1]
    g = np.linalg.solve(e, ds[..., None])[..., 0]
    c = ts[:, 0] - np.einsum("mj,mj->m", g, tv[:, 0])
    return g, c


def _boundary_hits(volume, camera, normals, origins, dirs):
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
    k = len(btet)
    W, H = camera.width, camera.height
    empty = (np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64))
    if k == 0:
        return empty
    ndc, _ = camera.project(np.concatenate([a, b, c]))
    col = ((ndc[:, 0] + 1.0) * 0.5 * W - 0.5).reshape(3, k)
    row = ((ndc[:, 1] + 1.0) * 0.5 * H - 0.5).reshape(3, k)
    pad = 1e-6
    c0 = np.clip(np.ceil(col.min(0) - pad), 0, W).astype(np.int64)
    c1 = np.clip(np.floor(col.max(0) + pad), -1, W - 1).astype(np.int64)
    r0 = np.clip(np.ceil(row.min(0) - pad), 0, H).astype(np.int64)
    r1 = np.clip(np.floor(row.max(0) + pad), -1, H - 1).astype(np.int64)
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


def render_reference(volume: TetVolume, camera: Camera, tf: TransferFunction, *, step=None,
                     background=None, stats: dict | None = None) -> np.ndarray:
    """Render ``volume`` by exact ray casting; (H, W, 4) float32 premultiplied RGBA, row 0 bottom.

    ``step``: None for the exact integration, else a maximum sample spacing (Riemann sum).
    ``background``: None (transparent black) or an RGB(A) colour the image is composited over.
    ``stats``: a dict filled with counts (rays, entries, steps, segments, lost rays).
    The camera must be outside the mesh.
    """
    if step is not None and not step > 0:
        raise ValueError(f"step must be positive, got {step}")
    H, W = camera.height, camera.width
    origins, dirs = camera.pixel_rays()
    origins = origins.reshape(-1, 3).astype(np.float64)
    dirs = dirs.reshape(-1, 3).astype(np.float64)
    normals, offsets = tet_planes(volume)
    grad, const = tet_linear_scalars(volume)
    adj = volume.face_adjacency.astype(np.int64)
    nlen = np.linalg.norm(normals, axis=2)
    scale = float(np.linalg.norm(volume.bbox[1] - volume.bbox[0])) or 1.0
    tol_t = 1e-9 * scale

    fpix, ft, ftet = _boundary_hits(volume, camera, normals, origins, dirs)
    npix = H * W
    fstart = np.searchsorted(fpix, np.arange(npix), side="left")
    fend = np.searchsorted(fpix, np.arange(npix), side="right")

    colour = np.zeros((npix, 3))
    depth = np.zeros(npix)  # optical depth so far

    ray = np.flatnonzero(fend > fstart)
    tet = ftet[fstart[ray]]
    t_in = ft[fstart[ray]]
    ptr = fstart[ray] + 1
    prev = np.full(ray.size, -1, dtype=np.int64)
    nsteps = np.zeros(ray.size, dtype=np.int64)
    max_steps = volume.n_tets + len(ft) + 16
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
        frontal = np.where(tied, den / nlen[tet], -np.inf)
        face = np.argmax(frontal, axis=1)
        t_out = np.maximum(tmin, t_in)
        stuck = ~np.isfinite(tmin)
        t_out = np.where(stuck, t_in, t_out)

        # integrate the segment [t_in, t_out] in this tetrahedron
        g, c0 = grad[tet], const[tet]
        gd = np.einsum("ij,ij->i", g, d)
        s0 = np.einsum("ij,ij->i", g, o) + c0
        sf = s0 + gd * t_in
        sb = s0 + gd * t_out
        length = t_out - t_in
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

        nxt = np.where(stuck, -1, adj[tet, face])
        inside = nxt >= 0
        new_tet = np.where(inside, nxt, tet)
        new_prev = np.where(inside, tet, -1)
        new_tin = t_out.copy()
        # boundary exits: next entry hit beyond the exit point
        out = ~inside
        if out.any():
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
                     segments=int(total_segments), lost=lost)
    return img.astype(np.float32)
