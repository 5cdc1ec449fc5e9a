"""HAPT (thesis 3.4) against independent expectations: per-pixel brute-force ray clipping with
numerical quadrature of the emission model, analytic slabs through a cube, the analytic plane
of a linear field's iso-surface, and the renderer's own invariants (chunking, time series)."""
import numpy as np
import pytest
from scipy import ndimage

from core.gpu import GLContextError
from core.volume.camera import Camera
from core.volume.model import RegularVolume, TetVolume, TimeSeries
from core.volume.transfer_function import TransferFunction

try:
    from core.gpu import get_context

    get_context()
except GLContextError as exc:  # pragma: no cover
    pytest.skip(f"no headless GL: {exc}", allow_module_level=True)

from core.render.hapt import HaptError, HaptRenderer, render_hapt  # noqa: E402

UD = 0.5


def linear_tf(c0=(1.0, 0.2, 0.0), c1=(0.0, 0.4, 1.0), tau0=0.6, tau1=3.0, opacity_scale=1.0):
    """A TF whose colour and attenuation are both linear in s (so the partial pre-integration
    model is exact and the brute-force quadrature has a closed-form target)."""
    s = np.arange(256) / 255.0
    rgba = np.empty((256, 4), dtype=np.float64)
    rgba[:, :3] = np.outer(1 - s, c0) + np.outer(s, c1)
    tau = tau0 * (1 - s) + tau1 * s
    rgba[:, 3] = 1.0 - np.exp(-tau * UD)
    return TransferFunction(rgba.astype(np.float32), unit_distance=UD, opacity_scale=opacity_scale)


def constant_tf(colour=(0.8, 0.5, 0.2), tau=1.5):
    rgba = np.zeros((256, 4), dtype=np.float32)
    rgba[:, :3] = colour
    rgba[:, 3] = 1.0 - np.exp(-tau * UD)
    return TransferFunction(rgba, unit_distance=UD)


# ------------------------------------------------------------------ brute-force reference
def clip_tet(origins, dirs, verts):
    """Entry/exit parameters (P,) of rays against one tetrahedron by plane clipping."""
    t0 = np.full(len(origins), -np.inf)
    t1 = np.full(len(origins), np.inf)
    for i in range(4):
        f = [j for j in range(4) if j != i]
        a, b, c = verts[f]
        n = np.cross(b - a, c - a)
        if np.dot(n, verts[i] - a) > 0:
            n = -n
        denom = dirs @ n
        num = (a - origins) @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / denom
        par = np.abs(denom) < 1e-14
        outside = par & (num < 0)
        t0 = np.where(~par & (denom < 0), np.maximum(t0, t), t0)
        t1 = np.where(~par & (denom > 0), np.minimum(t1, t), t1)
        t1 = np.where(outside, -np.inf, t1)
    return t0, t1


def quadrature_segment(sf, sb, l, tf, integration="psi", steps=400):
    """Premultiplied RGBA of segments: numerical quadrature of L = int tau C exp(-int tau) with s
    linear along the segment (or eqs 2.2-2.3 for 'average')."""
    if integration == "average":
        cf, tauf = tf.sample(sf)
        cb, taub = tf.sample(sb)
        a = 1 - np.exp(-(tauf + taub) / 2 * l)
        return np.concatenate([(cf + cb) / 2 * a[:, None], a[:, None]], axis=1)
    x = (np.arange(steps) + 0.5) / steps
    s = sf[:, None] * (1 - x) + sb[:, None] * x  # (P, steps)
    c, tau = tf.sample(s)
    dt = (l / steps)[:, None]
    optical = np.cumsum(tau * dt, axis=1) - tau * dt / 2
    w = tau * dt * np.exp(-optical)
    rgb = np.einsum("ps,psc->pc", w, c)
    alpha = 1 - np.exp(-(tau * dt).sum(axis=1))
    return np.concatenate([rgb, alpha[:, None]], axis=1)


def brute_force(volume, camera, tf, integration="psi"):
    """Per-pixel ray clipping against every tetrahedron, segments composited front to back."""
    o, d = camera.pixel_rays()
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    P = len(o)
    segs = []
    s_all = volume.normalized_scalars.astype(np.float64)
    pos = volume.positions.astype(np.float64)
    for tet in volume.tets:
        v = pos[tet]
        t0, t1 = clip_tet(o, d, v)
        hit = np.flatnonzero(t1 > t0)
        if not hit.size:
            continue
        M = np.vstack([v.T, np.ones(4)])
        Minv = np.linalg.inv(M)
        pf = o[hit] + t0[hit, None] * d[hit]
        pb = o[hit] + t1[hit, None] * d[hit]
        bf = np.concatenate([pf, np.ones((len(hit), 1))], 1) @ Minv.T
        bb = np.concatenate([pb, np.ones((len(hit), 1))], 1) @ Minv.T
        rgba = quadrature_segment(bf @ s_all[tet], bb @ s_all[tet], t1[hit] - t0[hit], tf, integration)
        segs.append((hit, t0[hit], rgba))
    img = np.zeros((P, 4))
    if segs:
        pix = np.concatenate([s[0] for s in segs])
        depth = np.concatenate([s[1] for s in segs])
        rgba = np.concatenate([s[2] for s in segs])
        order = np.lexsort((depth, pix))
        for p, c in zip(pix[order], rgba[order]):  # front to back ("under")
            img[p] += (1 - img[p, 3]) * c
    return img.reshape(camera.height, camera.width, 4), coverage(volume, camera)


def coverage(volume, camera):
    o, d = camera.pixel_rays()
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    cov = np.zeros(len(o), dtype=bool)
    for tet in volume.tets:
        t0, t1 = clip_tet(o, d, volume.positions[tet].astype(np.float64))
        cov |= t1 > t0
    return cov.reshape(camera.height, camera.width)


def interior(mask, pixels=2):
    return ndimage.binary_erosion(mask, iterations=pixels)


def random_tet(rng):
    while True:
        v = rng.uniform(-1.0, 1.0, size=(4, 3))
        vol = np.linalg.det(v[1:] - v[0])
        edges = [np.linalg.norm(v[i] - v[j]) for i in range(4) for j in range(i + 1, 4)]
        if abs(vol) > 0.08 * max(edges) ** 3 and max(edges) > 1.2:
            return v


def random_view(rng, size=64, fov=None):
    return Camera.orbit(float(rng.uniform(0, 360)), float(rng.uniform(-80, 80)), size=size, fov=fov)


# ------------------------------------------------------------------ tests
@pytest.mark.parametrize("integration,fov", [("psi", None), ("average", None), ("psi", 60.0)])
def test_single_tet_random_views_match_quadrature(integration, fov):
    rng = np.random.default_rng(11)
    tf = linear_tf()
    r = None
    worst = 0.0
    for k in range(6):
        v = random_tet(rng)
        vol = TetVolume.from_arrays(v, [[0, 1, 2, 3]], rng.uniform(0, 1, 4), scalar_range=(0.0, 1.0))
        cam = random_view(rng, size=80, fov=fov)
        r = HaptRenderer(vol)
        img, _ = r.render(cam, tf, integration=integration)
        r.release()
        ref, cov = brute_force(vol, cam, tf, integration)
        inner = interior(cov)
        assert inner.sum() > 15
        err = np.abs(img - ref)[inner].max()
        worst = max(worst, err)
        # nothing drawn outside the footprint (one pixel of rasterisation slack)
        outside = ~ndimage.binary_dilation(cov, iterations=1)
        assert img[outside].max() == 0.0
    # psi: bilinear 512^2 table lookup in float32 (measured ~2e-6); average: float32 only.
    # Perspective too: the back surface is interpolated through noperspective 1/w.
    assert worst < 1e-3, worst


def test_psi_series_where_segments_are_thin_enough():
    """psi from its Taylor series (gpu_shaders/psi_series.glsl) in the frames where every
    segment's optical depth D_f + D_b is at most PSI_SERIES_MAX: closer to the exact segment
    integral (brute-force quadrature) than the nearest entry of the psi table; a frame whose
    TF or cells are too thick for the bound keeps the table."""
    from core.render.common import PSI_SERIES_MAX, transfer_table

    rng = np.random.default_rng(5)
    thin = linear_tf(tau0=0.02, tau1=0.14)  # 2 x 0.14 x the longest edge (< 2 sqrt 3) < 1
    worst = {"series": 0.0, "table": 0.0}
    for k in range(4):
        v = random_tet(rng)
        vol = TetVolume.from_arrays(v, [[0, 1, 2, 3]], rng.uniform(0, 1, 4), scalar_range=(0.0, 1.0))
        cam = random_view(rng, size=64, fov=60.0 if k % 2 else None)
        ref, cov = brute_force(vol, cam, thin, "psi")
        inner = interior(cov)
        r = HaptRenderer(vol)
        assert r.psi_series == PSI_SERIES_MAX
        assert r._psi_by_series(transfer_table(thin), cam)
        for name, bound in (("series", PSI_SERIES_MAX), ("table", 0.0)):
            r.psi_series = bound
            img, _ = r.render(cam, thin)
            worst[name] = max(worst[name], float(np.abs(img - ref)[inner].max()))
        assert any(key[6] for key in r._programs) and any(not key[6] for key in r._programs)
        assert not r._psi_by_series(transfer_table(linear_tf()), cam)  # tau up to 3: too thick
        r.release()
    assert worst["series"] < 1e-5, worst  # measured 1.6-2.6e-6; the table 2.5e-6-1.1e-4
    assert worst["series"] <= worst["table"], worst


def test_cube_of_five_tets_constant_scalar_is_analytic():
    grid = RegularVolume(dims=(2, 2, 2), spacing=(1.6, 1.6, 1.6), origin=(-0.8, -0.8, -0.8),
                         scalars=np.full(8, 0.5), scalar_range=(0.0, 1.0))
    vol = grid.to_tets()
    assert vol.n_tets == 5
    tau = 1.7
    tf = constant_tf(tau=tau)
    rng = np.random.default_rng(3)
    for _ in range(3):
        cam = random_view(rng, size=96)
        img, _ = render_hapt(vol, cam, tf)
        o, d = cam.pixel_rays()
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (-0.8 - o) / d
            tb = (0.8 - o) / d
        depth = np.clip(np.maximum(ta, tb).min(-1) - np.minimum(ta, tb).max(-1), 0, None)
        alpha = 1 - np.exp(-tau * depth)
        inner = interior(depth > 0)
        assert np.abs(img[..., 3] - alpha)[inner].max() < 2e-4
        assert np.abs(img[..., :3] - alpha[..., None] * np.array([0.8, 0.5, 0.2]))[inner].max() < 2e-4


def _x_field_grid(n=3):
    g = np.linspace(-0.8, 0.8, n)
    grid = RegularVolume(dims=(n, n, n), spacing=(g[1] - g[0],) * 3, origin=(-0.8,) * 3,
                         scalars=np.zeros(n ** 3), scalar_range=(0.0, 1.0))
    vol = grid.to_tets()
    x = vol.positions[:, 0].astype(np.float64)
    return vol.with_scalars(x, scalar_range=(-0.8, 0.8))


def test_iso_surface_of_linear_field_is_the_plane():
    vol = _x_field_grid()
    x0 = 0.3  # iso-value in data units = the plane x = 0.3
    cam = Camera.orbit(55, 25, size=96)
    r = HaptRenderer(vol)
    img, t = r.render(cam, constant_tf(), mode="iso", iso=[(x0, (1.0, 0.5, 0.25, 1.0))],
                      lighting=(0.0, 1.0, 0.0, 1.0))
    r.release()
    o, d = cam.pixel_rays()
    tp = (x0 - o[..., 0]) / d[..., 0]
    hit = o + tp[..., None] * d
    on = (np.abs(hit[..., 1]) <= 0.8) & (np.abs(hit[..., 2]) <= 0.8)
    drawn = img[..., 3] > 0.5
    assert (drawn == on)[interior(on) | ~ndimage.binary_dilation(on, iterations=2)].all()
    # flat normal = x axis; diffuse head light = |n . view direction|
    expect = abs(cam.view_direction[0]) * np.array([1.0, 0.5, 0.25])
    assert np.allclose(img[interior(on)][:, :3], expect, atol=1e-4)
    assert t["cells_drawn"] < vol.n_tets  # cells not crossing the iso-value are discarded


def test_dvr_plus_iso_splits_the_ray_integral_at_the_surface():
    vol = _x_field_grid()
    x0 = 0.1
    tau = 1.2
    tf = constant_tf(colour=(0.2, 0.9, 0.4), tau=tau)
    cam = Camera.orbit(35, 15, size=96)
    iso_rgb = np.array([1.0, 0.0, 0.5])
    r = HaptRenderer(vol)
    r.silhouette = False  # DVR by the thick-vertex fan, the geometry 'dvr+iso' draws (to float rounding)
    dvr, _ = r.render(cam, tf, mode="dvr")
    clear, _ = r.render(cam, tf, mode="dvr+iso", iso=[(x0, (1, 0, 0.5, 0.0))])
    both, _ = r.render(cam, tf, mode="dvr+iso", iso=[(x0, (1, 0, 0.5, 1.0))], lighting=(1.0, 0, 0, 1))
    r.release()
    assert np.abs(clear - dvr).max() < 1e-5  # a fully transparent surface changes nothing
    o, d = cam.pixel_rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (-0.8 - o) / d, (0.8 - o) / d
    t_in = np.minimum(ta, tb).max(-1)
    t_out = np.maximum(ta, tb).min(-1)
    tp = (x0 - o[..., 0]) / d[..., 0]
    crosses = (t_out > t_in) & (tp > t_in) & (tp < t_out)
    front = np.clip(tp - t_in, 0, None)
    a_front = 1 - np.exp(-tau * front)
    expect = np.concatenate([np.array([0.2, 0.9, 0.4]) * a_front[..., None] + (1 - a_front[..., None]) * iso_rgb,
                             np.ones_like(a_front)[..., None]], axis=-1)
    inner = interior(crosses, 3)
    assert inner.sum() > 200
    assert np.abs(both - expect)[inner].max() < 2e-3


@pytest.mark.parametrize("azimuth", [60.0, 240.0])
def test_dvr_plus_iso_orders_several_crossings_in_one_cell(azimuth):
    # three translucent planes x = x_k of a linear field, two of them inside the same cell
    # (cells span [-0.8, 0] and [0, 0.8] in x), seen with x rising and falling
    # along the rays (azimuths 180 degrees apart): front-to-back compositing of DVR pieces and
    # surfaces, analytic.
    vol = _x_field_grid()
    tau, dvr_rgb = 0.9, np.array([0.2, 0.9, 0.4])
    iso = [(0.45, (0.1, 0.2, 1.0, 0.5)), (-0.3, (1.0, 0.0, 0.5, 0.6)), (0.1, (1.0, 1.0, 0.0, 0.4))]
    cam = Camera.orbit(azimuth, 15, size=96)
    r = HaptRenderer(vol)
    img, _ = r.render(cam, constant_tf(colour=tuple(dvr_rgb), tau=tau), mode="dvr+iso", iso=iso,
                      lighting=(1.0, 0, 0, 1))  # ambient only: surface colour = rgb
    r.release()
    o, d = cam.pixel_rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (-0.8 - o) / d, (0.8 - o) / d
        t_in = np.minimum(ta, tb).max(-1)
        t_out = np.maximum(ta, tb).min(-1)
        hits = [((x - o[..., 0]) / d[..., 0], np.array(c)) for x, c in iso]
    inside = t_out > t_in
    events = sorted(hits, key=lambda h: float(np.nanmedian(h[0][inside])))  # same order in every pixel
    rgb, alpha = np.zeros(inside.shape + (3,)), np.zeros(inside.shape)
    prev = t_in.copy()
    stable = inside.copy()

    def over(c, a):  # composite a premultiplied (c, a) behind the accumulated colour
        rgb[...] += (1 - alpha)[..., None] * c
        alpha[...] += (1 - alpha) * a

    for tp, col in events:
        crossed = inside & (tp > t_in) & (tp < t_out)
        stable &= interior(crossed, 3) | interior(~crossed, 3)
        length = np.where(crossed, tp - prev, 0.0)
        a = 1 - np.exp(-tau * length)
        over(dvr_rgb * a[..., None], a)
        over(np.where(crossed[..., None], col[:3] * col[3], 0.0), np.where(crossed, col[3], 0.0))
        prev = np.where(crossed, tp, prev)
    a = 1 - np.exp(-tau * np.clip(t_out - prev, 0, None))
    over(dvr_rgb * a[..., None], np.where(inside, a, 0.0))
    expect = np.concatenate([rgb, alpha[..., None]], axis=-1)
    check = interior(inside, 3) & stable
    n_cross = sum(inside & (tp > t_in) & (tp < t_out) for tp, _ in hits)
    assert (check & (n_cross == 3)).sum() > 200
    assert np.abs(img - expect)[check].max() < 2e-3


def test_chunked_streaming_equals_one_draw():
    vol = _x_field_grid(4)
    tf = TransferFunction.preset("hapt")
    cam = Camera.orbit(30, 20, size=64)
    whole = HaptRenderer(vol)
    img1, t1 = whole.render(cam, tf)
    order = np.argsort(-cam.depth(vol.centroids))  # one fixed back-to-front order for both
    img1, t1 = whole.render(cam, tf, sort=order)
    whole.release()
    for fetch in ("attributes", "ssbo"):
        parts = HaptRenderer(vol, chunk_cells=7, fetch=fetch)
        img2, t2 = parts.render(cam, tf, sort=order)
        parts.release()
        assert t1["chunks"] == 1 and t2["chunks"] == -(-t2["cells_drawn"] // 7) > 1
        assert np.array_equal(img1, img2)


def test_mesh_perspective_and_orthographic_match_brute_force():
    vol = _x_field_grid(3)  # 40 tetrahedra, scalar = x
    tf = linear_tf(tau0=0.4, tau1=2.0)
    for fov in (None, 40.0):
        cam = Camera.orbit(40, 30, size=64, fov=fov)
        img, _ = render_hapt(vol, cam, tf, sort="exact")
        ref, cov = brute_force(vol, cam, tf)
        inner = interior(cov)
        err = np.abs(img - ref)[inner]
        # both: exact segments per pixel; what remains is the psi lookup and float32
        assert err.max() < 1e-3, (fov, err.max())
        assert err.mean() < 1e-4


def test_time_series_frame_by_frame():
    base = _x_field_grid(3)
    frames = [base.scalars * 0.5, base.scalars, -base.scalars]
    series = TimeSeries(mesh=base, scalars=frames)
    tf = linear_tf()
    cam = Camera.orbit(20, 10, size=48)
    images, timings = render_hapt(series, cam, tf)
    assert len(images) == 3 and len(timings) == 3
    for i in range(3):
        alone, _ = render_hapt(series.frame(i), cam, tf)
        assert np.abs(images[i] - alone).max() < 1e-6
    assert np.abs(images[0] - images[2]).max() > 1e-2


def test_background_and_errors():
    vol = _x_field_grid(2)
    tf = linear_tf()
    cam = Camera.orbit(10, 10, size=32)
    img, _ = render_hapt(vol, cam, tf)
    over, _ = render_hapt(vol, cam, tf, background=(0.0, 0.0, 1.0))
    assert np.allclose(over[..., 3], 1.0)
    assert np.allclose(over[..., 2], img[..., 2] + (1 - img[..., 3]), atol=1e-6)
    with pytest.raises(HaptError, match="mode"):
        render_hapt(vol, cam, tf, mode="mip")
    with pytest.raises(HaptError, match="iso-value"):
        render_hapt(vol, cam, tf, mode="iso")
    with pytest.raises(HaptError, match="at most 4"):
        render_hapt(vol, cam, tf, mode="iso", iso=[0.1, 0.2, 0.3, 0.4, 0.5])
    with pytest.raises(HaptError, match="budget"):
        render_hapt(vol, cam, tf, budget_bytes=1000)


def test_against_reference_renderer_hapt_preset():
    """A jittered 4^3 grid with a non-linear field and the original HAPT transfer function
    against core.volume.reference (exact, splitting segments at TF entries). HAPT integrates
    each cell segment with the TF's end values only, so the error is the cell-size error of
    partial pre-integration; PT averaging must be worse."""
    from core.volume.reference import render_reference

    rng = np.random.default_rng(2)
    base = _x_field_grid(5)
    p = base.positions.astype(np.float64)
    inner_pts = np.all(np.abs(p) < 0.79, axis=1)
    p[inner_pts] += rng.uniform(-0.06, 0.06, size=(inner_pts.sum(), 3))
    s = np.sin(2.0 * p[:, 0]) + p[:, 1] * p[:, 2]
    vol = TetVolume.from_arrays(p, base.tets, s)
    tf = TransferFunction.preset("hapt")
    for fov in (None, 35.0):
        cam = Camera.orbit(30, 20, size=64, fov=fov)
        ref = render_reference(vol, cam, tf)
        inner = interior(ref[..., 3] > 0, 2)
        errs = {}
        for integration in ("psi", "average"):
            img, _ = render_hapt(vol, cam, tf, integration=integration, sort="exact")
            mse = np.mean((img - ref)[inner] ** 2)
            errs[integration] = 10 * np.log10(1.0 / mse)
        assert errs["psi"] > 40.0, errs
        assert errs["psi"] > errs["average"] + 1.0, errs


def test_early_discard_changes_nothing_but_the_work():
    vol = _x_field_grid(4)
    s = np.arange(256) / 255.0
    rgba = np.zeros((256, 4), dtype=np.float32)
    rgba[:, 0] = s
    rgba[:, 1] = 1 - s
    rgba[:, 3] = np.where(s > 0.6, 0.5, 0.0)  # transparent below 0.6
    tf = TransferFunction(rgba)
    cam = Camera.orbit(30, 20, size=48)
    r = HaptRenderer(vol)
    order = np.argsort(-cam.depth(vol.centroids))
    on, t_on = r.render(cam, tf, sort=order, discard=True)
    off, t_off = r.render(cam, tf, sort=order, discard=False)
    r.release()
    assert t_off["cells_drawn"] == vol.n_tets
    # kept cells = those TransferFunction.transparent (an independent implementation) rejects
    sc = vol.normalized_scalars[vol.tets]
    expected = int(np.count_nonzero(~tf.transparent(sc.min(axis=1), sc.max(axis=1))))
    assert 0 < t_on["cells_drawn"] == expected < vol.n_tets
    assert np.abs(on - off).max() < 1e-6


def test_cli_render_hapt(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    src = root / "sample_data" / "tetraMesh.vtk"  # in the repository
    npy = tmp_path / "out.npy"
    cmd = [sys.executable, "-m", "core.volume", "render", str(src), "--algorithm", "hapt", "--size", "48",
           "--frames", "2", "--rotate", "36", "--mode", "dvr+iso", "--iso", "0.5:1,0,0,0.5",
           "--out", str(tmp_path / "out.png"), "--npy", str(npy)]
    res = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    d = json.loads(res.stdout.strip().splitlines()[-1])
    for key in ("algorithm", "tetrahedra", "size", "frames", "sort_ms", "draw_ms", "frame_ms",
                "mtets_per_s", "gl_renderer"):
        assert key in d
    assert d["algorithm"] == "hapt" and d["frames"] == 2 and d["size"] == 48
    img = np.load(npy)
    assert img.shape == (48, 48, 4) and img[..., 3].max() > 0
    bad = subprocess.run(cmd[:-4] + ["--iso", "oops"], cwd=root, capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "--iso" in bad.stderr


def test_radix_depth_order_equals_stable_argsort():
    from core.render.hapt import depth_order

    rng = np.random.default_rng(7)
    keys = [rng.standard_normal(5000).astype(np.float32),
            np.round(rng.standard_normal(5000) * 3).astype(np.float32),  # many ties, -0.0 and +0.0
            np.array([3.0, -1.0, 0.0, -0.0, 2.5, -7.0, 1e-40, -1e-40, np.inf, -np.inf], np.float32),
            np.zeros(0, np.float32)]
    for k in keys:
        assert np.array_equal(depth_order(k), np.argsort(k, kind="stable"))


@pytest.mark.parametrize("fov", [None, 40.0])
def test_fast_centroid_order_is_back_to_front_by_camera_depth(fov):
    from core.render.hapt import centroid_order_fast
    from core.volume.visibility import centroid_order

    vol = _x_field_grid(4)
    cam = Camera.orbit(37, 23, fov=fov, size=32)
    order = centroid_order_fast(vol.centroids, cam)
    depth = cam.depth(vol.centroids.astype(np.float64))  # Camera.depth: larger is farther
    assert sorted(order.tolist()) == list(range(vol.n_tets))
    assert np.all(np.diff(depth[order]) <= 1e-5)  # farthest first (float32 keys)
    ref = centroid_order(vol, cam)
    assert np.allclose(depth[order], depth[ref], atol=1e-5)


def test_row_dot_products_equal_the_matrix_product():
    """Camera.near_distances and the centroid sort take their per-vertex / per-cell dot products
    as three multiply-adds (core.volume.camera.dot_rows: no multithreaded BLAS call per frame):
    the matrix product's values, in the points' dtype."""
    from core.volume.camera import dot_rows

    rng = np.random.default_rng(5)
    for dtype, tol in ((np.float32, 1e-5), (np.float64, 1e-12)):
        p = rng.standard_normal((20000, 3)).astype(dtype)
        v = rng.standard_normal(3)
        out = dot_rows(p, v)
        assert out.dtype == dtype
        np.testing.assert_allclose(out, p @ v.astype(dtype), rtol=tol, atol=tol)
    cam = Camera.orbit(37, 23, fov=40.0, size=32)
    plane = cam.near_plane()
    np.testing.assert_allclose(cam.near_distances(p), p @ plane[:3] + plane[3], rtol=1e-12, atol=1e-12)


def test_resident_cells_match_streamed_and_view_order_is_reused():
    vol = _x_field_grid(4)
    tf = TransferFunction.preset("hapt")
    cam = Camera.orbit(30, 20, size=48)
    res = HaptRenderer(vol)
    # the same stage on both (streamed records draw through the geometry stage; the vertex
    # stage's triangles are compared with it to float rounding in their own test)
    res.silhouette_stage = "geometry"
    streamed = HaptRenderer(vol, resident=False)
    assert res.resident and not streamed.resident
    assert res.gpu_bytes < res.budget_bytes
    a, ta = res.render(cam, tf)
    b, tb = streamed.render(cam, tf)
    assert np.array_equal(a, b) and ta["chunks"] == tb["chunks"] == 1
    again, t2 = res.render(cam, tf)  # same view: the visibility order is reused
    assert not ta["sort_cached"] and t2["sort_cached"] and np.array_equal(a, again)
    other, t3 = res.render(Camera.orbit(75, 10, size=48), tf)
    assert not t3["sort_cached"] and not np.array_equal(other, a)
    # a time step changes the scalars of the resident records too
    s = vol.normalized_scalars[::-1].copy()
    res.set_scalars(s)
    streamed.set_scalars(s)
    assert np.array_equal(res.render(cam, tf)[0], streamed.render(cam, tf)[0])
    with pytest.raises(HaptError, match="outside"):  # a bad order would read past the records
        res.render(cam, tf, sort=np.array([0, vol.n_tets]))
    res.release()
    streamed.release()


# ------------------------------------------------------------------ silhouette geometry
def test_orthographic_silhouette_draws_the_fan_s_segments():
    """Orthographic DVR emits each cell's silhouette (hapt_silhouette.geom) and takes the segment
    from the face planes per pixel, where the thick-vertex fan (hapt_dvr.geom) interpolates it
    from a thick vertex the rasteriser snaps to its sub-pixel grid. On a real curvilinear CFD
    mesh (sample_data blunt fin, slivers at the fin) the silhouette is at least as close to the
    exact reference as the fan (measured: 69.3 vs 68.5 dB footprint PSNR at 96^2) and the two
    agree to the fan's snapping error in both integrations."""
    import warnings
    from pathlib import Path

    from core.volume.io import load_tet_volume
    from core.volume.reference import render_reference

    root = Path(__file__).resolve().parents[2] / "sample_data"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the reader reports the 77 zero-volume cells it dropped
        vol = load_tet_volume(root / "bluntfinxyz.bin", q=root / "bluntfinq.bin", field="density").normalized()
    tf = TransferFunction.preset("hapt")
    r = HaptRenderer(vol)
    images = {}
    for cam, integration in ((Camera.orbit(30, 20, size=96), "psi"), (Camera.orbit(100, -35, size=80), "average")):
        sil, _ = r.render(cam, tf, integration=integration)
        r.silhouette = False
        fan, _ = r.render(cam, tf, integration=integration)
        r.silhouette = True
        assert np.isfinite(sil).all()
        assert sil[..., 3].max() > 0.5
        assert np.abs(sil - fan).max() < 6e-3, integration
        images[integration] = (cam, sil, fan)
    r.release()
    cam, sil, fan = images["psi"]
    ref = render_reference(vol, cam, tf)
    mask = ref[..., 3] > 0

    def psnr(img):
        return 10 * np.log10(1.0 / np.mean((img[..., :3] - ref[..., :3])[mask] ** 2))

    assert psnr(sil) >= max(psnr(fan), 65.0)


def test_silhouette_leaves_out_zero_volume_cells():
    """A flat cell seen face-on (its four vertices in one plane, its projection a square) has no
    thickness: the silhouette path draws nothing for it (no NaN from its singular scalar
    gradient), and the cube beside it renders as with the fan."""
    cube = RegularVolume(dims=(2, 2, 2), spacing=(1.0,) * 3, origin=(-1.2, -0.5, -0.5),
                         scalars=np.linspace(0, 1, 8), scalar_range=(0.0, 1.0)).to_tets()
    flat = np.array([[0.4, -0.5, 0.0], [1.2, -0.5, 0.0], [0.4, 0.5, 0.0], [1.2, 0.5, 0.0]])
    n = cube.n_vertices
    vol = TetVolume(positions=np.vstack([cube.positions, flat]),
                    tets=np.vstack([cube.tets, [[n, n + 1, n + 3, n + 2]]]),
                    scalars=np.concatenate([cube.scalars, [0.2, 0.4, 0.6, 0.8]]), scalar_range=(0.0, 1.0))
    cam = Camera.orbit(0, 0, size=64)  # from +z: the flat cell (z = 0) is seen face-on
    tf = constant_tf()
    r = HaptRenderer(vol)
    sil, _ = r.render(cam, tf)
    r.silhouette = False
    fan, _ = r.render(cam, tf)
    r.release()
    assert np.isfinite(sil).all()
    flat_px = (np.arange(64) > 44)  # x > 0.4 of the [-sqrt 3, sqrt 3] view: only the flat cell
    assert np.abs(sil[:, flat_px]).max() == 0.0
    assert sil[..., 3].max() > 0.3
    assert np.abs(sil - fan).max() < 1e-4


def test_fine_transfer_function_is_the_linear_filter_to_half_a_fine_step():
    """HAPT looks the TF up unfiltered in a 16384-sample resampling of its piecewise-linear
    interpolation (core.render.common.fine_tf_texture): every nearest lookup is within half a
    fine step of the linear filter's value, for a TF with steep and flat parts."""
    from core.render.common import TF_FINE_SAMPLES, fine_tf_texture

    rng = np.random.default_rng(3)
    table = np.cumsum(rng.uniform(-0.05, 0.05, (256, 4)), axis=0).astype(np.float32)
    table[:, 3] = np.abs(table[:, 3]) * 4.0
    table[100:110] = table[100]  # a flat stretch
    tex = fine_tf_texture(get_context(), table)
    fine = np.frombuffer(tex.read(), dtype=np.float32).reshape(-1, 4)
    assert len(fine) == TF_FINE_SAMPLES
    s = rng.uniform(0.0, 1.0, 20000)
    looked_up = fine[np.floor(s * (TF_FINE_SAMPLES - 1) + 0.5).astype(int)]  # the shader's texel
    grid = np.linspace(0.0, 1.0, 256)
    exact = np.stack([np.interp(s, grid, table[:, c]) for c in range(4)], axis=1)
    step = np.abs(np.diff(table, axis=0)).max(axis=0) * 255.0 / (TF_FINE_SAMPLES - 1)
    assert np.all(np.abs(looked_up - exact) <= 0.5 * step + 1e-6)
    tex.release()


# ------------------------------------------------------------------ silhouette without a geometry stage
def _bluntfin():
    import warnings
    from pathlib import Path

    from core.volume.io import load_tet_volume

    root = Path(__file__).resolve().parents[2] / "sample_data"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the reader reports the 77 zero-volume cells it dropped
        return load_tet_volume(root / "bluntfinxyz.bin", q=root / "bluntfinq.bin", field="density").normalized()


def _near_cut(base: Camera, near: float, far: float = 9.0) -> Camera:
    """``base`` (orthographic) with its near plane at ``near`` (a clip start inside the data)."""
    proj = base.projection.copy()
    proj[2, 2], proj[2, 3] = -2.0 / (far - near), -(far + near) / (far - near)
    return Camera(base.view, proj, base.width, base.height)


def test_vertex_stage_silhouette_draws_the_geometry_stage_s_triangles():
    """Orthographic DVR without a geometry stage (hapt_silhouette.vert: three vertices per cell,
    the cell read from the vertex and cell textures of core/render/hapt_textures.py) draws the
    triangles of hapt_silhouette.geom (both run hapt_silhouette.glsl): on the blunt fin the same
    image to float rounding in both integrations, as close to the exact reference; after a time
    step's new scalars; with an orthographic near plane inside the volume (pieces written after
    the mesh, the textures grown for a plane that cuts more cells); and in a budget too small for
    the textures, drawn through the geometry stage instead."""
    from core.volume.reference import render_reference

    vol = _bluntfin()
    tf = TransferFunction.preset("hapt")
    vs, gs = HaptRenderer(vol), HaptRenderer(vol)
    gs.silhouette_stage = "geometry"
    assert vs.silhouette_stage == "vertex"  # the default
    try:
        for cam, integration in ((Camera.orbit(30, 20, size=96), "psi"), (Camera.orbit(100, -35, size=80), "average")):
            a, ta = vs.render(cam, tf, integration=integration)
            b, tb = gs.render(cam, tf, integration=integration)
            assert ta["vertex_stage_silhouette"] and not tb["vertex_stage_silhouette"]
            assert a[..., 3].max() > 0.5
            assert np.abs(a - b).max() < 2e-4, integration
        cam = Camera.orbit(30, 20, size=96)
        ref = render_reference(vol, cam, tf)
        mask = ref[..., 3] > 0

        def psnr(img):
            return 10 * np.log10(1.0 / np.mean((img[..., :3] - ref[..., :3])[mask] ** 2))

        img_vs, img_gs = vs.render(cam, tf)[0], gs.render(cam, tf)[0]
        assert psnr(img_vs) >= max(psnr(img_gs) - 0.01, 69.0)
        # a time step: the vertex texture is rewritten
        s = vol.normalized_scalars[::-1].copy()
        vs.set_scalars(s)
        gs.set_scalars(s)
        a, b = vs.render(cam, tf)[0], gs.render(cam, tf)[0]
        assert np.abs(a - img_vs).max() > 0.05 and np.abs(a - b).max() < 2e-4
    finally:
        vs.release()
        gs.release()

    grid = _x_field_grid(12)
    vs, gs = HaptRenderer(grid), HaptRenderer(grid)
    gs.silhouette_stage = "geometry"
    try:
        base = Camera.orbit(-40, 30, size=48)
        cut, held = [], []
        for near in (4.0, 5.2):  # the grid spans about 3.8 .. 6.6 along the view
            cam = _near_cut(base, near)
            a, ta = vs.render(cam, tf)
            b, tb = gs.render(cam, tf)
            assert ta["vertex_stage_silhouette"] and ta["cells_drawn"] == tb["cells_drawn"]
            assert a[..., 3].max() > 0.1 and np.abs(a - b).max() < 2e-4, near
            cut.append(ta["near_cut_cells"])
            held.append(vs.gpu_bytes)
        assert 0 < cut[0] < cut[1] and held[0] < held[1]  # more pieces than the first room held
    finally:
        vs.release()
        gs.release()

    from core.render.common import TF_FINE_SAMPLES

    small = HaptRenderer(grid, psi_resolution=64, max_image_pixels=48 * 48)
    # the records, psi and the reserves for the TF and the target, and 1 KB more
    budget = small.gpu_bytes + TF_FINE_SAMPLES * 16 + 48 * 48 * 16 + 1024
    small.release()
    tight = HaptRenderer(grid, psi_resolution=64, max_image_pixels=48 * 48, budget_bytes=budget)
    roomy = HaptRenderer(grid, psi_resolution=64, max_image_pixels=48 * 48)
    try:
        assert tight.resident
        cam = Camera.orbit(30, 20, size=48)
        a, ta = tight.render(cam, tf)
        b, tb = roomy.render(cam, tf)
        assert not ta["vertex_stage_silhouette"] and tb["vertex_stage_silhouette"]
        assert tight.gpu_bytes <= budget
        assert np.abs(a - b).max() < 2e-4 and a[..., 3].max() > 0.1
    finally:
        tight.release()
        roomy.release()


def test_vertex_stage_draw_calls_composite_as_one_draw():
    """A vertex-stage frame drawn in several flushed draw calls over consecutive ranges of the
    back-to-front order (core/render/hapt_textures.py ``draw_calls``: one per 12288 cells, the
    blunt fin's 187K cells in 15) composites exactly as one draw: the same image bit for bit, so
    as close to the exact reference; also with the near plane inside the data (its pieces drawn
    in their cells' places) and with more calls than cells."""
    from core.render.hapt_textures import CELLS_PER_DRAW, MAX_DRAWS, draw_calls
    from core.volume.reference import render_reference

    assert draw_calls(100) == 1 and draw_calls(2 * CELLS_PER_DRAW) == 2 and draw_calls(10 ** 8) == MAX_DRAWS
    vol = _bluntfin()
    tf = TransferFunction.preset("hapt")
    r = HaptRenderer(vol)
    assert r.draw_calls is None  # the default: by cell count
    try:
        cam = Camera.orbit(30, 20, size=96)
        many, tm = r.render(cam, tf)
        assert tm["vertex_stage_silhouette"] and tm["chunks"] == draw_calls(tm["cells_drawn"]) > 1
        r.draw_calls = 1
        one, t1 = r.render(cam, tf)
        assert t1["chunks"] == 1 and np.array_equal(one, many)
        ref = render_reference(vol, cam, tf)
        mask = ref[..., 3] > 0
        assert 10 * np.log10(1.0 / np.mean((many[..., :3] - ref[..., :3])[mask] ** 2)) >= 69.0
        r.draw_calls = 7
        assert np.array_equal(r.render(cam, tf)[0], one)
    finally:
        r.release()

    grid = _x_field_grid(6)
    r = HaptRenderer(grid)
    try:
        cam = _near_cut(Camera.orbit(-40, 30, size=48), 5.2)
        r.draw_calls = 1
        one, t1 = r.render(cam, tf)
        assert t1["near_cut_cells"] > 0 and one[..., 3].max() > 0.1
        for calls in (5, 10 ** 6):
            r.draw_calls = calls
            img, t = r.render(cam, tf)
            assert t["chunks"] == min(calls, t["cells_drawn"]) and np.array_equal(img, one)
    finally:
        r.release()
