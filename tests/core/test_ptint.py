"""PT / PTINT / IPTINT (thesis 3.3, appendix D) against independent expectations: the step-1
targets against a CPU projection + classification + thick-vertex computation (float64), images
against the exact reference ray caster (core.volume.reference) and against analytic slabs, and
the iso-surfaces of a linear field against the analytic plane and the analytic Phong colour
(also with planted, spatially varying gradients, so the front/back gradient blend is checked)."""
import numpy as np
import pytest
from scipy import ndimage

from core.gpu import GLContextError
from core.volume.camera import Camera
from core.volume.model import RegularVolume, TetVolume
from core.volume.transfer_function import TransferFunction

try:
    from core.gpu import get_context

    get_context()
except GLContextError as exc:  # pragma: no cover
    pytest.skip(f"no headless GL: {exc}", allow_module_level=True)

from core.render.classification import affine_weights, classify, packed_table, thick_vertex  # noqa: E402
from core.render.ptint import (  # noqa: E402
    FAN_SLOTS, LONE_BACK, Light, PtintError, PtintRenderer, render_ptint, slices_order,
)
from core.volume.reference import render_reference  # noqa: E402

UD = 0.5


def linear_tf(c0=(1.0, 0.2, 0.0), c1=(0.0, 0.4, 1.0), tau0=0.6, tau1=3.0):
    """Colour and attenuation linear in s: partial pre-integration is then exact."""
    s = np.arange(256) / 255.0
    rgba = np.empty((256, 4))
    rgba[:, :3] = np.outer(1 - s, c0) + np.outer(s, c1)
    rgba[:, 3] = 1.0 - np.exp(-(tau0 * (1 - s) + tau1 * s) * UD)
    return TransferFunction(rgba.astype(np.float32), unit_distance=UD)


def constant_tf(colour=(0.8, 0.5, 0.2), tau=1.5):
    rgba = np.zeros((256, 4), dtype=np.float32)
    rgba[:, :3] = colour
    rgba[:, 3] = 1.0 - np.exp(-tau * UD)
    return TransferFunction(rgba, unit_distance=UD)


def clear_tf():
    return TransferFunction(np.zeros((256, 4), dtype=np.float32), unit_distance=UD)


def interior(mask, pixels=2):
    return ndimage.binary_erosion(mask, iterations=pixels)


def grid_volume(n=3, half=0.8, field=None, jitter=0.0, seed=0):
    g = np.linspace(-half, half, n)
    grid = RegularVolume(dims=(n, n, n), spacing=(g[1] - g[0],) * 3, origin=(-half,) * 3,
                         scalars=np.zeros(n ** 3), scalar_range=(0.0, 1.0))
    vol = grid.to_tets()
    p = vol.positions.astype(np.float64)
    if jitter:
        rng = np.random.default_rng(seed)
        inner = np.all(np.abs(p) < half - 1e-6, axis=1)
        p[inner] += rng.uniform(-jitter, jitter, size=(inner.sum(), 3))
    s = p[:, 0] if field is None else field(p)
    rng_ = (-half, half) if field is None else None
    return TetVolume.from_arrays(p, vol.tets, s, scalar_range=rng_)


def box_interval(cam, half=0.8):
    o, d = cam.pixel_rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (-half - o) / d, (half - o) / d
    return o, d, np.minimum(ta, tb).max(-1), np.maximum(ta, tb).min(-1)


CAMERAS = [("ortho", None), ("perspective", 50.0)]


# ------------------------------------------------------------------ step 1
@pytest.mark.parametrize("name,fov", CAMERAS)
def test_step1_targets_match_cpu_classification_and_thick_vertex(name, fov):
    rng = np.random.default_rng(5)
    pts = rng.uniform(-0.9, 0.9, size=(240, 3))
    tets = np.arange(240).reshape(60, 4)
    vol = TetVolume.from_arrays(pts, tets, rng.uniform(0, 1, 240), scalar_range=(0.0, 1.0))
    planted = rng.normal(size=(vol.n_vertices, 3)).astype(np.float32)  # planted gradients
    cam = Camera.orbit(37, 23, size=64, fov=fov)
    r = PtintRenderer(vol)
    r.set_scalars(vol.normalized_scalars, gradients=planted)
    out = r.step1(cam, gradients=True)
    r.release()

    # CPU, float64: projection, classification, thick vertex, centroid depth
    P = vol.positions.astype(np.float64)[vol.tets]  # (M, 4, 3)
    ndc, w = cam.project(P.reshape(-1, 3))
    ndc, w = ndc.reshape(-1, 4, 3), w.reshape(-1, 4)
    view = cam.to_view(P.reshape(-1, 3)).reshape(-1, 4, 3)
    s = vol.normalized_scalars.astype(np.float64)[vol.tets]
    half = (cam.width / 2, cam.height / 2)
    idx, cls, perm = classify(ndc[..., :2], half_viewport=half)
    t = thick_vertex(view, w, ndc[..., :2], s, half_viewport=half, extra=P)
    x_ndc, front, sf, sb, l = t["x_ndc"], t["front"], t["scalar_front"], t["scalar_back"], t["thickness"]
    depth = cam.depth(vol.centroids.astype(np.float64))

    code = out["thick"][:, 3].astype(np.int64)
    assert np.array_equal(code & (LONE_BACK - 1), packed_table()[idx])  # class and permutation
    assert np.all(cls > 0) and np.any(cls == 2) and np.any(cls == 1)
    # classes 1, 3, 4: the thick vertex is the lone vertex itself (bit for bit), flagged when it
    # is the segment's back end; class 2: the front point on the eye ray through X
    lone = cls != 2
    assert np.array_equal(code >= LONE_BACK, lone & t["lone_is_back"])
    assert np.any(lone & t["lone_is_back"]) and np.any(lone & ~t["lone_is_back"])
    assert np.array_equal(out["thick"][lone, :3], vol.positions[vol.tets[lone, perm[lone, 0]]])
    gpu_front = cam.to_view(out["thick"][:, :3].astype(np.float64))
    assert np.abs(gpu_front - front)[~lone].max() < 1e-4
    assert np.abs(gpu_front - np.where(t["lone_is_back"][:, None], t["back"], front))[lone].max() < 1e-4
    seg = out["segment"].astype(np.float64)
    assert np.abs(seg[:, 0] - sf).max() < 1e-4
    assert np.abs(seg[:, 1] - sb).max() < 1e-4
    assert np.abs(seg[:, 2] - l).max() < 1e-4
    assert np.abs(seg[:, 3] - depth).max() < 1e-4
    # the thick vertex projects to the Radon point X
    fn, _ = cam.project(out["thick"][:, :3].astype(np.float64))
    assert np.abs(fn[:, :2] - x_ndc).max() < 1e-4

    # gradients: the same perspective-correct weights on each Radon side, front = nearer
    wp, wn = affine_weights(ndc[..., :2], half_viewport=half)
    G = planted.astype(np.float64)[vol.tets]

    def on_ray(wts):
        q = wts / w
        q /= q.sum(axis=1, keepdims=True)
        return np.einsum("mi,mij->mj", q, G), np.einsum("mi,mij->mj", q, view)

    ga, pa = on_ray(wp)
    gb, pb = on_ray(wn)
    a_front = (pa[:, 2] >= pb[:, 2])[:, None]
    assert np.abs(out["gradient_front"][:, :3] - np.where(a_front, ga, gb)).max() < 1e-4
    assert np.abs(out["gradient_back"][:, :3] - np.where(a_front, gb, ga)).max() < 1e-4


def test_slices_bucket_sort():
    rng = np.random.default_rng(1)
    depth = rng.uniform(2.0, 5.0, 5000)
    order = slices_order(depth, 16)
    assert sorted(order.tolist()) == list(range(5000))
    lo, hi = depth.min(), depth.max()  # the slices span the depth range of the cells
    key = np.minimum(((hi - depth) / (hi - lo) * 16).astype(int), 15)
    k = key[order]
    assert np.all(np.diff(k) >= 0)  # slices far to near
    for b in range(16):  # unsorted (index order) inside a slice
        inside = order[k == b]
        assert np.all(np.diff(inside) > 0)
    # far to near by slices: the depth of every slice lies behind the next one
    d = depth[order]
    for b in range(15):
        assert d[k == b].min() >= d[k == b + 1].max() - 1e-9


# ------------------------------------------------------------------ images
@pytest.mark.parametrize("name,fov", CAMERAS)
def test_constant_scalar_cube_is_analytic_for_all_variants(name, fov):
    grid = RegularVolume(dims=(2, 2, 2), spacing=(1.6,) * 3, origin=(-0.8,) * 3,
                         scalars=np.full(8, 0.5), scalar_range=(0.0, 1.0))
    vol = grid.to_tets()
    tau = 1.7
    tf = constant_tf(tau=tau)
    cam = Camera.orbit(33, 27, size=80, fov=fov)
    _, _, t_in, t_out = box_interval(cam)
    thickness = np.clip(t_out - t_in, 0, None)
    alpha = 1 - np.exp(-tau * thickness)
    inner = interior(thickness > 0)
    r = PtintRenderer(vol)
    for variant in ("pt", "ptint"):
        img, t = r.render(cam, tf, variant=variant)
        assert np.abs(img[..., 3] - alpha)[inner].max() < 2e-4, variant
        assert np.abs(img[..., :3] - alpha[..., None] * np.array([0.8, 0.5, 0.2]))[inner].max() < 2e-4
        assert img[~ndimage.binary_dilation(thickness > 0)].max() == 0.0
        assert t["cells_drawn"] == 5
    r.release()


@pytest.mark.parametrize("name,fov", CAMERAS)
def test_linear_tf_matches_reference_renderer(name, fov):
    """With colour and attenuation linear in s, partial pre-integration is exact per segment, so
    PTINT must agree with the exact reference ray caster up to float32 and the psi table."""
    vol = grid_volume(3, field=lambda p: p[:, 0] + 0.5 * p[:, 1] * p[:, 2], jitter=0.05, seed=3)
    tf = linear_tf(tau0=0.4, tau1=2.0)
    cam = Camera.orbit(40, 30, size=64, fov=fov)
    ref = render_reference(vol, cam, tf)
    img, _ = render_ptint(vol, cam, tf, variant="ptint", sort="exact")
    inner = interior(ref[..., 3] > 0)
    err = np.abs(img - ref)[inner]
    assert err.max() < 2e-3, err.max()
    assert err.mean() < 2e-4
    # the same image with the iso machinery on and a fully transparent iso-surface
    img2, _ = render_ptint(vol, cam, tf, variant="iptint", iso_units="normalized", iso=[(0.5, (1, 0, 0, 0.0))], sort="exact")
    assert np.abs(img2 - img).max() < 1e-5


@pytest.mark.parametrize("name,fov", CAMERAS)
def test_hapt_preset_against_reference_pt_worse_than_ptint(name, fov):
    vol = grid_volume(5, field=lambda p: np.sin(2.0 * p[:, 0]) + p[:, 1] * p[:, 2], jitter=0.06, seed=2)
    tf = TransferFunction.preset("hapt")
    cam = Camera.orbit(30, 20, size=64, fov=fov)
    ref = render_reference(vol, cam, tf)
    inner = interior(ref[..., 3] > 0, 2)
    r = PtintRenderer(vol)
    psnr = {}
    for variant in ("pt", "ptint"):
        img, _ = r.render(cam, tf, variant=variant, sort="exact")
        psnr[variant] = 10 * np.log10(1.0 / np.mean((img - ref)[inner] ** 2))
    # the centroid sort and the slices sort on this convex, well-shaped mesh stay close
    for sort in ("centroid", "slices"):
        img, _ = r.render(cam, tf, variant="ptint", sort=sort)
        psnr[sort] = 10 * np.log10(1.0 / np.mean((img - ref)[inner] ** 2))
    r.release()
    assert psnr["ptint"] > 40.0, psnr
    assert psnr["ptint"] > psnr["pt"] + 1.0, psnr
    assert psnr["centroid"] > 30.0 and psnr["slices"] > 25.0, psnr


# ------------------------------------------------------------------ iso-surfaces
def phong_expected(n, L, V, rgb, light: Light, alpha=1.0):
    """Analytic two-sided Phong of the thesis (3.3) per pixel: n (..., 3) unit normals, L the
    unit direction towards the light (..., 3), V towards the eye."""
    n = np.where((np.einsum("...i,...i", n, V) < 0)[..., None], -n, n)
    nl = np.einsum("...i,...i", n, L)
    diff = np.maximum(nl, 0)
    R = 2 * nl[..., None] * n - L
    spec = np.where(diff > 0, np.maximum(np.einsum("...i,...i", R, V), 0) ** light.shininess, 0)
    col = np.asarray(rgb) * (light.ambient + light.diffuse * diff)[..., None] + light.specular * spec[..., None]
    return np.minimum(col, 1.0) * alpha


@pytest.mark.parametrize("name,fov", CAMERAS)
def test_iso_surface_of_linear_field_matches_analytic_phong(name, fov):
    vol = grid_volume(3)  # scalar = x on [-0.8, 0.8]^3
    x0 = 0.25
    value01 = (x0 + 0.8) / 1.6
    cam = Camera.orbit(55, 25, size=80, fov=fov)
    o, d, _, _ = box_interval(cam)
    tp = (x0 - o[..., 0]) / d[..., 0]
    hit = o + tp[..., None] * d
    on = (np.abs(hit[..., 1]) <= 0.8) & (np.abs(hit[..., 2]) <= 0.8) & (tp > 0)
    inner = interior(on, 2)
    assert inner.sum() > 300
    rgb = np.array([1.0, 0.6, 0.3])
    light = Light(ambient=0.1, diffuse=0.7, specular=0.6, shininess=6.0, direction=(0.3, 0.8, 0.5))
    L = np.broadcast_to(np.array(light.direction) / np.linalg.norm(light.direction), d.shape)
    n = np.broadcast_to(np.array([1.0, 0.0, 0.0]), d.shape)
    r = PtintRenderer(vol)
    img, t = r.render(cam, clear_tf(), variant="iptint", iso_units="normalized", iso=[(value01, tuple(rgb) + (1.0,))],
                      iso_only=True, light=light)
    expect = phong_expected(n, L, -d, rgb, light)
    assert np.abs(img[..., :3] - expect)[inner].max() < 2e-3
    assert np.allclose(img[..., 3][inner], 1.0)
    assert img[~ndimage.binary_dilation(on, iterations=2)].max() == 0.0
    assert t["cells_drawn"] < vol.n_tets  # cells the surface does not cross are dropped

    # planted gradients varying linearly in space: the interpolated (front/back blended)
    # normal at the surface point is then exactly normalize(G(hit))
    def G(p):
        return np.stack([np.ones(p.shape[:-1]), 0.9 * p[..., 1], -0.6 * p[..., 2]], axis=-1)

    r.set_scalars(vol.normalized_scalars, gradients=G(vol.positions.astype(np.float64)))
    head = Light(ambient=0.2, diffuse=0.6, specular=0.5, shininess=10.0)  # head light: L = V
    img2, _ = r.render(cam, clear_tf(), variant="iptint", iso_units="normalized", iso=[(value01, tuple(rgb) + (0.6,))],
                       iso_only=True, light=head)
    r.release()
    g = G(hit)
    expect2 = phong_expected(g / np.linalg.norm(g, axis=-1, keepdims=True), -d, -d, rgb, head, alpha=0.6)
    assert np.abs(img2[..., :3] - expect2)[inner].max() < 3e-3
    assert np.allclose(img2[..., 3][inner], 0.6, atol=1e-5)
    # the gradient really varies over the surface (the check is not a constant colour)
    assert np.ptp(expect2[inner][:, 0]) > 0.1


@pytest.mark.parametrize("name,fov", CAMERAS)
def test_two_translucent_iso_surfaces_and_dvr_plus_iso(name, fov):
    vol = grid_volume(3)
    cam = Camera.orbit(70, 15, size=80, fov=fov)
    o, d, t_in, t_out = box_interval(cam)
    light = Light(ambient=1.0, diffuse=0.0, specular=0.0, shininess=1.0)  # colour = rgb
    xa, xb = -0.3, 0.35
    ca, cb = np.array([1.0, 0.0, 0.5]), np.array([0.0, 1.0, 0.2])
    iso = [(xa, tuple(ca) + (0.5,)), (xb, tuple(cb) + (0.7,))]
    r = PtintRenderer(vol)
    img, _ = r.render(cam, clear_tf(), variant="iptint", iso=iso, iso_units="data", iso_only=True,
                      light=light)
    ta = (xa - o[..., 0]) / d[..., 0]
    tb = (xb - o[..., 0]) / d[..., 0]
    both = (t_out > t_in) & (ta > t_in) & (ta < t_out) & (tb > t_in) & (tb < t_out)
    a_first = (ta < tb)[..., None]
    pa = np.concatenate([ca * 0.5, [0.5]])
    pb = np.concatenate([cb * 0.7, [0.7]])
    front = np.where(a_first, pa, pb)
    back = np.where(a_first, pb, pa)
    expect = front + (1 - front[..., 3:4]) * back
    inner = interior(both, 2)
    assert inner.sum() > 200
    assert np.abs(img - expect)[inner].max() < 2e-3

    # DVR + ISO: constant TF, an opaque surface at x = xb: the slab in front of it over the surface
    tau = 1.2
    dvr_rgb = np.array([0.2, 0.9, 0.4])
    img2, _ = r.render(cam, constant_tf(colour=tuple(dvr_rgb), tau=tau), variant="iptint",
                       iso=[(xb, tuple(cb) + (1.0,))], iso_units="data", light=light)
    r.release()
    crosses = (t_out > t_in) & (tb > t_in) & (tb < t_out)
    a_front = 1 - np.exp(-tau * np.clip(tb - t_in, 0, None))
    expect2 = np.concatenate([dvr_rgb * a_front[..., None] + (1 - a_front[..., None]) * cb,
                              np.ones_like(a_front)[..., None]], axis=-1)
    inner2 = interior(crosses, 2)
    assert np.abs(img2 - expect2)[inner2].max() < 2e-3


# ------------------------------------------------------------------ resources, errors
def test_gpu_bytes_and_background_and_errors():
    vol = grid_volume(3)
    cam = Camera.orbit(10, 10, size=32)
    tf = linear_tf()
    r = PtintRenderer(vol)
    img, t = r.render(cam, tf, variant="ptint")
    before = r.bytes_per_tet()
    # PTINT: 16 B tets texel + 2 x 16 B step-1 texels + 2 x 16 B thick vertex + 7 x 4 B indices
    # per (padded) tetrahedron, 16 B texture + 32 B thin vertex per vertex
    M, N, S = vol.n_tets, vol.n_vertices, r.n_slots
    assert before * M == pytest.approx(16 * S + 32 * S + 32 * (N + S) + 4 * FAN_SLOTS * M + 16 * r.vertex_grid[0] * r.vertex_grid[1])
    r.render(cam, tf, variant="iptint", iso_units="normalized", iso=[0.5])
    assert r.bytes_per_tet() > before  # gradients texture, 2 more targets and buffers
    over, _ = r.render(cam, tf, variant="ptint", background=(0.0, 0.0, 1.0))
    assert np.allclose(over[..., 3], 1.0)
    assert np.allclose(over[..., 2], img[..., 2] + (1 - img[..., 3]), atol=1e-6)
    with pytest.raises(PtintError, match="variant"):
        r.render(cam, tf, variant="hapt")
    with pytest.raises(PtintError, match="iso-value"):
        r.render(cam, tf, variant="iptint")
    with pytest.raises(PtintError, match="iptint"):
        r.render(cam, tf, variant="ptint", iso_units="normalized", iso=[0.5])
    with pytest.raises(PtintError, match="at most 4"):
        r.render(cam, tf, variant="iptint", iso_units="normalized", iso=[0.1, 0.2, 0.3, 0.4, 0.5])
    with pytest.raises(PtintError, match="sort"):
        r.render(cam, tf, sort="bubble")
    with pytest.raises(PtintError, match="light"):
        r.render(cam, tf, variant="iptint", iso_units="normalized", iso=[0.5], light=(1, 2))
    with pytest.raises(PtintError, match="slices"):
        r.render(cam, tf, sort="slices", slices=0)
    r.release()


def test_cli_renders_all_variants(tmp_path, capsys):
    import json

    from core.volume.__main__ import main

    path = tmp_path / "cube.off"
    vol = grid_volume(3)
    with open(path, "w") as f:
        f.write(f"{vol.n_vertices} {vol.n_tets}\n")
        for p, s in zip(vol.positions, vol.scalars):
            f.write(f"{p[0]} {p[1]} {p[2]} {s}\n")
        for t in vol.tets:
            f.write(" ".join(str(int(i)) for i in t) + "\n")
    for algo, extra in (("pt", []), ("ptint", ["--slices", "32"]),
                        ("iptint", ["--iso", "0.1:1,1,1,1", "--light-dir", "0,1,1", "--mode", "iso"])):
        out = tmp_path / f"{algo}.npy"
        rc = main(["render", str(path), "--algorithm", algo, "--size", "32", "--npy", str(out), *extra])
        assert rc == 0
        line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert line["algorithm"] == algo and line["gpu_bytes_per_tet"] > 0
        assert np.load(out)[..., 3].max() > 0.1
    assert main(["render", str(path), "--algorithm", "iptint", "--size", "32"]) == 2
    assert "needs at least one --iso" in capsys.readouterr().err


def test_time_series_frame_by_frame_equals_each_frame_alone():
    from core.volume.model import TimeSeries

    base = grid_volume(3)
    frames = [base.scalars * 0.5, base.scalars, -base.scalars]
    series = TimeSeries(mesh=base, scalars=frames)
    tf = linear_tf()
    cam = Camera.orbit(20, 10, size=48)
    kw = dict(variant="iptint", iso_units="normalized", iso=[(0.55, (1, 1, 1, 0.7))])
    images, timings = render_ptint(series, cam, tf, **kw)
    assert len(images) == 3 and len(timings) == 3
    for i in range(3):
        alone, _ = render_ptint(series.frame(i), cam, tf, **kw)
        assert np.abs(images[i] - alone).max() < 1e-6  # scalars and gradients re-uploaded
    assert np.abs(images[0] - images[2]).max() > 1e-2
