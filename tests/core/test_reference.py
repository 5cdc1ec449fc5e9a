"""The exact reference ray caster (thesis 3.1, appendix B; eq 2.1) against analytic thickness,
closed-form / brute-force integration along rays, edge- and vertex-aligned rays, and a
non-convex mesh that rays leave and re-enter."""
import warnings

import numpy as np
import pytest
from scipy import integrate

from core.volume.camera import Camera
from core.volume.model import signed_volumes
from core.volume.reference import render_reference
from core.volume.transfer_function import TransferFunction
from ref_meshes import cube5, kuhn_grid, random_convex, ray_tet_intervals, u_shape, volume

C = np.array([0.2, 0.5, 1.0])


def constant_tf(alpha=0.3, **kw):
    rgba = np.zeros((256, 4), np.float32)
    rgba[:, :3] = C
    rgba[:, 3] = alpha
    return TransferFunction(rgba, **kw)


def render(vol, cam, tf, stats=None, **kw):
    stats = {} if stats is None else stats
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        img = render_reference(vol, cam, tf, stats=stats, **kw)
    assert stats["lost"] == 0
    assert img.shape == (cam.height, cam.width, 4) and img.dtype == np.float32
    return img


def box_thickness(cam, half):
    o, d = cam.pixel_rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - o) / d
        t2 = (half - o) / d
    t_in = np.nanmax(np.minimum(t1, t2), axis=-1)
    t_out = np.nanmin(np.maximum(t1, t2), axis=-1)
    return np.maximum(t_out - t_in, 0)


def expected_constant(tf, thickness):
    tau = float(tf.attenuation()[0])
    a = 1 - np.exp(-tau * thickness)
    return np.concatenate([C * a[..., None], a[..., None]], axis=-1)


CAMS = [Camera.orbit(30, 20, size=40), Camera.orbit(-60, -30, size=33),
        Camera.orbit(30, 20, fov=40, size=40), Camera.orbit(150, 45, fov=60, size=31, distance=2.6)]
IDS = ["ortho", "ortho2", "persp", "persp2"]


@pytest.mark.parametrize("cam", CAMS, ids=IDS)
def test_cube_of_five_constant_scalar(cam):
    vol = volume(*cube5(0.8))
    tf = constant_tf(0.3, opacity_scale=1.7)
    img = render(vol, cam, tf)
    exp = expected_constant(tf, box_thickness(cam, 0.8))
    assert np.abs(img - exp).max() < 2e-5
    assert (exp[..., 3] > 0).sum() > 100


@pytest.mark.parametrize("cam", CAMS, ids=IDS)
def test_single_tetrahedron(cam):
    p = np.array([[-0.9, -0.7, -0.6], [0.8, -0.5, -0.4], [0.0, 0.9, -0.2], [0.1, 0.0, 0.9]])
    vol = volume(p, [[0, 1, 2, 3]])
    tf = constant_tf(0.6)
    img = render(vol, cam, tf)
    o, d = cam.pixel_rays()
    lo, hi = ray_tet_intervals(vol, o.reshape(-1, 3), d.reshape(-1, 3))
    thick = np.maximum(hi - lo, 0)[:, 0].reshape(cam.height, cam.width)
    exp = expected_constant(tf, thick)
    assert np.abs(img - exp).max() < 2e-5
    assert (thick > 0).sum() > 30


def brute_ray(tf, s_front, s_back, length, n=40001):
    x = np.linspace(0, length, n)
    s = s_front + (s_back - s_front) * x / length
    rgb, tau = tf.sample(s)
    trans = np.exp(-integrate.cumulative_trapezoid(tau, x, initial=0))
    L = integrate.simpson(tau[:, None] * rgb * trans[:, None], x=x, axis=0)
    return np.append(L, 1 - trans[-1])


@pytest.mark.parametrize("cam", [Camera.orbit(20, 60, size=24), Camera.orbit(-35, 70, fov=30, size=24)],
                         ids=["ortho", "persp"])
def test_linear_scalar_slab_vs_quadrature(cam):
    # slab |z| <= .5 (the camera looks down onto it), scalar = z + .5 (linear in every tet)
    xs = np.linspace(-1.6, 1.6, 7)
    zs = np.linspace(-0.5, 0.5, 4)
    pts, tets = kuhn_grid(xs, xs, zs)
    cam_view = cam
    # orient the slab facing the camera: rotate points so that the slab normal is +y
    rot = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=np.float64)  # z -> y
    P = pts @ rot.T
    vol = volume(P, tets, pts[:, 2] + 0.5)
    rng = np.random.default_rng(4)
    rgba = rng.uniform(0, 1, (256, 4)).astype(np.float32)
    rgba[:, 3] *= 0.4
    rgba[100:120, 3] = 0  # a transparent run
    tf = TransferFunction(rgba, unit_distance=0.5, opacity_scale=0.8)
    img = render(vol, cam_view, tf)
    o, d = cam_view.pixel_rays()
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    # through the top face y = .5 (scalar 1) and out of the bottom y = -.5 (scalar 0)
    t_top = (0.5 - o[:, 1]) / d[:, 1]
    t_bot = (-0.5 - o[:, 1]) / d[:, 1]
    inside = np.ones(len(o), bool)
    for t in (t_top, t_bot):
        q = o + t[:, None] * d
        inside &= (np.abs(q[:, 0]) < 1.6 - 1e-6) & (np.abs(q[:, 2]) < 1.6 - 1e-6)
    idx = np.flatnonzero(inside)
    assert idx.size > 100
    flat = img.reshape(-1, 4)
    for k in idx[:: max(1, idx.size // 60)]:
        exp = brute_ray(tf, 1.0, 0.0, t_bot[k] - t_top[k])
        np.testing.assert_allclose(flat[k], exp, atol=5e-5)


def union_length(lo, hi):
    """Length of the union of each ray's tet intervals (rays inside shared faces or along edges
    are in several tets at once)."""
    out = np.zeros(len(lo))
    for r in range(len(lo)):
        m = hi[r] > lo[r]
        if not m.any():
            continue
        a, b = lo[r, m], hi[r, m]
        o = np.argsort(a)
        a, b = a[o], b[o]
        total, cur_a, cur_b = 0.0, a[0], b[0]
        for x, y in zip(a[1:], b[1:]):
            if x > cur_b:
                total += cur_b - cur_a
                cur_a, cur_b = x, y
            else:
                cur_b = max(cur_b, y)
        out[r] = total + cur_b - cur_a
    return out


def pixel_centres(n, scale=np.sqrt(3.0)):
    return ((np.arange(n) + 0.5) / n * 2 - 1) * scale


def test_rays_along_grid_edges_and_faces_are_not_lost():
    n = 20
    c = pixel_centres(n)
    xs = c[[3, 6, 9, 12, 15]]  # grid lines exactly on pixel centres
    zs = np.linspace(-0.7, 0.9, 4)
    pts, tets = kuhn_grid(xs, xs, zs)
    vol = volume(pts, tets)
    tf = constant_tf(0.5)
    cam = Camera.orbit(0, 0, size=n)  # looking down -z, pixel x = world x, pixel y = world y
    img = render(vol, cam, tf)
    X, Y = np.meshgrid(c, c)
    inside = (X >= xs[0] - 1e-9) & (X <= xs[-1] + 1e-9) & (Y >= xs[0] - 1e-9) & (Y <= xs[-1] + 1e-9)
    exp = expected_constant(tf, np.where(inside, zs[-1] - zs[0], 0.0))
    # interior rays run along edges (grid lines) and inside diagonal faces (x = y); rays on the
    # outer walls graze the boundary and still see the full depth
    assert np.abs(img - exp).max() < 2e-5
    # the same with a perspective eye on the grid's central vertical line: its rays hit vertices
    cam = Camera.orbit(0, 0, fov=40, size=21)
    img = render(vol, cam, tf)
    o, d = cam.pixel_rays()
    lo, hi = ray_tet_intervals(vol, o.reshape(-1, 3), d.reshape(-1, 3))
    th = union_length(lo, hi).reshape(21, 21)  # brute force over all tets
    np.testing.assert_allclose(img, expected_constant(tf, th), atol=2e-5)


@pytest.mark.parametrize("fov", [None, 25.0])
def test_non_convex_rays_leave_and_reenter(fov):
    pts, tets = u_shape(9)  # walls at x = +-.25 and y = -.25
    vol = volume(pts, tets)
    tf = constant_tf(0.4)
    cam = Camera.orbit(90, 0, size=24, fov=fov, distance=4.0 if fov else None)  # along -x
    img = render(vol, cam, tf)
    o, d = cam.pixel_rays()
    lo, hi = ray_tet_intervals(vol, o.reshape(-1, 3), d.reshape(-1, 3))
    th = union_length(lo, hi).reshape(cam.height, cam.width)
    np.testing.assert_allclose(img, expected_constant(tf, th), atol=2e-5)
    if fov is None:  # analytic: 1.5 through both legs, 2 through the base
        vals = np.unique(np.round(th[th > 0], 9))
        np.testing.assert_allclose(vals, [1.5, 2.0])


def test_step_sampling_converges_to_exact_and_background():
    p, t = random_convex(300, seed=2)
    s = (p[:, 0] + 1) / 2
    vol = volume(p, t, s)
    tf = TransferFunction.preset("hapt")
    cam = Camera.orbit(30, 20, size=20)
    exact = render(vol, cam, tf)
    approx = render(vol, cam, tf, step=0.002)
    assert np.abs(exact - approx).max() < 3e-3
    assert exact[..., 3].max() > 0.5
    bg = render(vol, cam, tf, background=(0.1, 0.2, 0.3))
    np.testing.assert_allclose(bg[..., :3], exact[..., :3] + (1 - exact[..., 3:]) * [0.1, 0.2, 0.3], atol=1e-6)
    np.testing.assert_allclose(bg[..., 3], 1.0, atol=1e-6)


def test_compare_statistics_and_cli(tmp_path, capsys):
    import json

    from core.volume.__main__ import main
    from core.volume.cli_render import RENDERERS, compare_images

    a = np.zeros((10, 10, 4), np.float32)
    b = a.copy()
    b[0, 0, 1] = 10 / 255  # one pixel, one channel off by 10/255
    b[5, 5, 3] = 1 / 255
    d = compare_images(a, b)
    assert abs(d["max_abs"] - 10) < 1e-4
    assert abs(d["mean_abs"] - 11 / 400) < 1e-4
    assert d["pct_over_2"] == 1.0
    mse = ((10 / 255) ** 2 + (1 / 255) ** 2) / 400
    assert abs(d["psnr"] - 10 * np.log10(1 / mse)) < 1e-6
    assert compare_images(a, a)["psnr"] is None
    assert "reference" in RENDERERS

    p, t = cube5(1.0)
    off = tmp_path / "cube.off"
    s = (p[:, 2] + 1) / 2
    off.write_text(f"{len(p)} {len(t)}\n" + "".join(f"{x} {y} {z} {v}\n" for (x, y, z), v in zip(p, s))
                   + "".join(" ".join(map(str, r)) + "\n" for r in t))
    npy, png = tmp_path / "a.npy", tmp_path / "a.png"
    assert main(["render", str(off), "--size", "24", "--tf", "grayscale", "--npy", str(npy), "--out", str(png)]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["algorithm"] == "reference" and line["tetrahedra"] == 5 and line["size"] == 24
    img = np.load(npy)
    ref = render_reference(volume(p, t, s), Camera.orbit(30, 20, size=24), TransferFunction.preset("grayscale"))
    np.testing.assert_allclose(img, ref, atol=1e-6)  # the CLI's camera/TF/normalisation defaults
    from PIL import Image

    assert Image.open(png).size == (24, 24)
    assert main(["compare", str(npy), str(npy)]) == 0
    assert json.loads(capsys.readouterr().out)["max_abs"] == 0
    assert main(["render", str(off), "--algorithm", "nope"]) == 2
    assert "unknown --algorithm" in capsys.readouterr().err


# ---------------------------------------------------------------------------- any camera
def box_thickness_from(cam, half):
    """Thickness of the box |x| <= half along each pixel ray beyond the near plane."""
    o, d = cam.pixel_rays()
    ts = cam.ray_start(o, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - o) / d
        t2 = (half - o) / d
    t_in = np.maximum(np.nanmax(np.minimum(t1, t2), axis=-1), ts)
    t_out = np.nanmin(np.maximum(t1, t2), axis=-1)
    return np.maximum(t_out - t_in, 0)


@pytest.mark.parametrize("eye", [(0.13, -0.21, 0.07), (0.0, 0.0, 0.0), (0.0, 0.0, 0.3), (0.3, 0.3, 0.0)],
                         ids=["in-a-cell", "on-a-vertex", "on-an-edge", "on-a-face"])
@pytest.mark.parametrize("fov", [40.0, 110.0])
def test_eye_inside_the_mesh_sees_what_lies_beyond_the_near_plane(eye, fov):
    """The eye inside a Kuhn grid, also exactly on one of its vertices, edges or faces (the grid
    has vertices at 0 and +-0.6 on every axis): the rays start in the cell their direction runs
    into; the thickness is the box's beyond the near plane, analytically."""
    from core.volume.camera import look_at, perspective

    xs = np.linspace(-0.6, 0.6, 3)
    pts, tets = kuhn_grid(xs, xs, xs)
    vol = volume(pts, tets)
    tf = constant_tf(0.3)
    for target in ((1.0, 0.4, -0.3), (0.0, 0.0, -1.0), (-0.2, 1.0, 0.1)):
        eye_ = np.asarray(eye, dtype=np.float64)
        cam = Camera(look_at(eye_, eye_ + np.asarray(target)), perspective(fov, 1.0, 0.05, 10.0), 23, 23)
        img = render(vol, cam, tf)
        exp = expected_constant(tf, box_thickness_from(cam, 0.6))
        assert np.abs(img - exp).max() < 2e-5, (eye, fov, target)
        assert (exp[..., 3] > 0).all()


@pytest.mark.parametrize("fov", [None, 50.0])
def test_near_plane_inside_a_non_convex_mesh(fov):
    """The near plane cuts the U: what lies beyond it, against brute-force ray clipping."""
    pts, tets = u_shape(9)
    vol = volume(pts, tets)
    tf = constant_tf(0.4)
    base = Camera.orbit(80, 10, size=24, fov=fov, distance=1.0 if fov else None)
    proj = base.projection.copy()
    if fov is None:  # an orthographic near plane through the middle of the U
        near, far = base.near + 1.6, base.near + 4.0
        proj[2, 2], proj[2, 3] = -2.0 / (far - near), -(far + near) / (far - near)
    cam = Camera(base.view, proj, 24, 24)
    img = render(vol, cam, tf)
    o, d = cam.pixel_rays()
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    ts = cam.ray_start(o, d)
    lo, hi = ray_tet_intervals(vol, o, d)
    th = union_length(np.maximum(lo, ts[:, None]), hi).reshape(cam.height, cam.width)
    np.testing.assert_allclose(img, expected_constant(tf, th), atol=2e-5)
    assert (th > 0).sum() > 50


def test_zero_volume_duplicated_and_inverted_cells():
    """A grid with a cell flattened to zero volume (kept: the bare 'Singular matrix' of issue 16),
    a duplicated cell and inverted cells: the flat cell is crossed with zero length, the
    duplicate is removed by name, the inverted cells reoriented; thickness from brute force."""
    xs = np.linspace(-0.8, 0.8, 4)
    pts, tets = kuhn_grid(xs, xs, xs)
    p = pts.copy()
    # move an interior vertex to the centre of the opposite face of one of its cells (the star
    # of a Kuhn vertex is convex: its cells stay positive, that one (and a coplanar twin) is flat)
    v = int(np.flatnonzero((np.abs(p) < 0.3).all(axis=1))[0])
    cell = int(np.flatnonzero((tets == v).any(axis=1))[0])
    p[v] = p[[u for u in tets[cell] if u != v]].mean(axis=0)
    six_v = signed_volumes(p, tets)
    zero = np.abs(six_v) < 1e-12
    assert zero[cell] and zero.sum() <= 2
    assert (np.sign(six_v[~zero]) == np.sign(signed_volumes(pts, tets)[~zero])).all()  # none inverted
    flat = volume(p, tets, drop_degenerate=False)
    assert flat.degenerate_removed == 0
    tf = constant_tf(0.5)
    cam = Camera.orbit(20, 30, fov=45, size=24)
    img = render(flat, cam, tf)
    o, d = cam.pixel_rays()
    lo, hi = ray_tet_intervals(flat, o.reshape(-1, 3), d.reshape(-1, 3))
    hi[:, zero] = -np.inf  # (brute force cannot clip by the flat cells' degenerate planes)
    th = union_length(lo, hi).reshape(24, 24)
    np.testing.assert_allclose(img, expected_constant(tf, th), atol=2e-5)
    # duplicated (in another vertex order) and inverted cells
    messy = np.concatenate([tets, tets[5:6, [2, 0, 1, 3]]])
    messy[:7] = messy[:7, [1, 0, 2, 3]]
    with pytest.warns(UserWarning, match="1 duplicated tetrahedra"):
        vol = volume(pts, messy)
    inverted = int((signed_volumes(pts, messy[:-1]) < 0).sum())
    assert (vol.duplicates_removed, vol.reoriented, vol.n_tets) == (1, inverted, len(tets))
    clean = render(volume(pts, tets), cam, tf)
    np.testing.assert_allclose(render(vol, cam, tf), clean, atol=1e-6)
    assert clean[..., 3].max() > 0.3


def test_plot3d_combustor_corner_never_cycles():
    """A corner of the NASA combustor (PLOT3D, 5 tets per cell; sample_data/README.md): rays of
    this view graze the corner edge, where the old walk bounced between two cells until it was
    cut (3 of these 32 x 32 rays, 19 of the full 512 x 512 frame). Every ray completes, with the
    thickness of brute-force clipping against every tetrahedron."""
    from pathlib import Path

    from core.volume.io import load_volume

    data = Path(__file__).resolve().parents[2] / "sample_data"
    grid = load_volume(data / "combcornerxyz.bin", q=data / "combcornerq.bin")
    vol = grid.to_tets().normalized()
    assert (grid.dims, vol.n_tets, vol.degenerate_removed) == ((9, 5, 5), 640, 0)
    tf = constant_tf(0.3)
    for cam in (Camera.orbit(30, 20, size=32), Camera.orbit(30, 20, size=48)):
        stats = {}
        img = render(vol, cam, tf, stats=stats)
        assert stats["jumps"] > 0  # the degenerate steps were met, and passed
        o, d = cam.pixel_rays()
        lo, hi = ray_tet_intervals(vol, o.reshape(-1, 3), d.reshape(-1, 3))
        th = union_length(lo, hi).reshape(cam.height, cam.width)
        np.testing.assert_allclose(img, expected_constant(tf, th), atol=2e-5)
        assert (th > 0).sum() > 100
