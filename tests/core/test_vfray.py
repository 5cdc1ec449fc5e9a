"""VF-Ray-GPU (thesis 3.1) against independent expectations: analytic slab thicknesses and the
exact integral of a linear field (brute-force quadrature along each ray), rays aimed exactly at
vertices and edges (no ray lost or counted twice), non-convex meshes (two blocks, a U) against
the exact reference renderer and brute-force ray clipping, the eye inside a block and inside the
U (brute-force clipping from the near plane), early ray termination, time series, the budget and
the capability check."""
import json
import re
import warnings

import numpy as np
import pytest

from core.gpu import GLContextError
from core.volume.camera import Camera, look_at, orthographic, perspective
from core.volume.model import TimeSeries
from core.volume.transfer_function import TransferFunction

try:
    from core.gpu import get_context

    get_context()
except GLContextError as exc:  # pragma: no cover
    pytest.skip(f"no headless GL: {exc}", allow_module_level=True)

from core.render.vfray import VFRayError, VFRayRenderer, capability_problem, render_vfray  # noqa: E402
from core.render.vfray_mesh import (con_tet, con_tet_neighbours, ray_frame, transfer_breakpoints,  # noqa: E402
                                   transfer_kinks)
from core.volume.reference import render_reference  # noqa: E402
from ref_meshes import kuhn_grid, random_convex, ray_tet_intervals, u_shape, volume  # noqa: E402
from test_reference import (box_thickness, brute_ray, constant_tf, expected_constant,  # noqa: E402
                            union_length)


def vfray(vol, cam, tf, **kw):
    """VF-Ray without early ray termination (exact) unless ``max_opacity`` is given."""
    kw.setdefault("max_opacity", 1.0)
    img, t = render_vfray(vol, cam, tf, **kw)
    assert img.shape == (cam.height, cam.width, 4) and img.dtype == np.float32
    assert t["lost_rays"] == 0 and np.isfinite(img).all()
    return img, t


def reference(vol, cam, tf):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return render_reference(vol, cam, tf)


def footprint_psnr(img, ref):
    m = (ref[..., 3] > 0) | (img[..., 3] > 0)
    mse = float(np.mean((img[m] - ref[m]) ** 2))
    return np.inf if mse == 0 else 10 * np.log10(1 / mse)


def box(half=0.8, n=4, scalars=None):
    g = np.linspace(-half, half, n)
    pts, tets = kuhn_grid(g, g, g)
    return volume(pts, tets, scalars(pts) if scalars else None)


def box_interval(cam, lo, hi):
    """Each pixel ray's entry and exit parameters and points for the box [lo, hi] (slabs)."""
    o, d = cam.pixel_rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = (np.asarray(lo) - o) / d, (np.asarray(hi) - o) / d
    t_in = np.nanmax(np.minimum(a, b), axis=-1)
    t_out = np.nanmin(np.maximum(a, b), axis=-1)
    return t_in, t_out, o + t_in[..., None] * d, o + t_out[..., None] * d


def thickness_from(cam, vol, t_from=None):
    """Brute force: the length of each pixel ray inside the mesh (union of its tet intervals),
    from ``t_from`` on (the near plane of a camera inside the mesh)."""
    o, d = cam.pixel_rays()
    lo, hi = ray_tet_intervals(vol, o.reshape(-1, 3), d.reshape(-1, 3))
    if t_from is not None:
        lo = np.maximum(lo, t_from.reshape(-1, 1))
    return union_length(lo, hi).reshape(cam.height, cam.width)


CAMS = [Camera.orbit(30, 20, size=48), Camera.orbit(-60, -30, size=41),
        Camera.orbit(30, 20, fov=40, size=48), Camera.orbit(150, 45, fov=60, size=37, distance=2.6)]
IDS = ["ortho", "ortho2", "persp", "persp2"]


# ------------------------------------------------------------------ data structures
def test_con_tet_is_the_thesis_connectivity():
    p, t = random_convex(150, seed=5)
    vol = volume(p, t)
    c = con_tet(vol.tets, vol.face_adjacency)
    nb = con_tet_neighbours(c)
    u = c.view(np.uint32)
    tets = vol.tets
    for ti in range(vol.n_tets):
        for f in range(4):
            face = {tets[ti, (f + k) % 4] for k in range(3)}  # thesis face fi: v_i, v_i+1, v_i+2
            n = nb[ti, f]
            if n == ti:  # boundary: the tetrahedron itself
                assert vol.face_adjacency[ti, (f + 3) % 4] == -1
                continue
            assert face == set(tets[n]) & face and len(set(tets[n]) & face) == 3
            slots = [(u[ti, f] >> (26 + 2 * k)) & 3 for k in range(3)]
            assert [tets[ti, (f + k) % 4] for k in range(3)] == [tets[n, q] for q in slots]


def test_transfer_breakpoints():
    # piecewise linear with corners at 0.25 and 0.75 (entries 63.75 -> 64, 191.25 -> 191)
    s = np.arange(256) / 255.0
    table = np.stack([s, np.interp(s, [0, 0.25, 0.75, 1], [0, 1, 0.2, 0.2]), 1 - s,
                      np.interp(s, [0, 0.25, 1], [3, 1, 2])], axis=1)
    assert list(transfer_breakpoints(table, 0.0)) == [63, 64, 191, 192]
    k = transfer_kinks(table, 0.0)
    n = len(table)
    nxt, prv = k[:n], k[n:]
    assert nxt[0] == 63 and nxt[63] == 64 and nxt[64] == 191 and nxt[200] == n
    assert prv[63] == -1 and prv[64] == 63 and prv[255] == 192
    assert (transfer_kinks(np.tile([0.5, 0.5, 0.5, 2.0], (256, 1)))[:n] == n).all()
    # tau = -ln(1 - a) is curved everywhere: a tolerance bounds the departure from each chord
    hapt = TransferFunction.preset("hapt").table().astype(np.float64)
    for tol in (1e-4, 1e-3):
        b = np.concatenate([[0], transfer_breakpoints(hapt, tol), [255]])
        assert 8 < len(b) < 200
        x = np.arange(256)
        approx = np.stack([np.interp(x, b, hapt[b, c]) for c in range(4)], axis=1)
        span = hapt.max(axis=0) - hapt.min(axis=0)
        assert (np.abs(approx - hapt) <= tol * span + 1e-12).all()


def test_ray_frame_of_orbit_cameras():
    for cam in CAMS:
        f = ray_frame(cam)
        origin, direction = cam.pixel_rays()
        view_d = direction @ cam.view[:3, :3].T
        col, row = 7, 5
        c = np.array([col + 0.5, row + 0.5, 1.0])
        u, v = c @ f.pixel_to_u, c @ f.pixel_to_v
        if f.perspective:
            np.testing.assert_allclose(view_d[row, col] / -view_d[row, col, 2], [u, v, -1], atol=1e-9)
        else:
            o = cam.to_view(origin[row, col][None])[0]
            np.testing.assert_allclose(o[:2], [u, v], atol=1e-9)
        np.testing.assert_allclose([np.dot([u, v, 1], f.uv_to_col), np.dot([u, v, 1], f.uv_to_row)],
                                   [col + 0.5, row + 0.5], atol=1e-9)
        assert 0 < f.t_near < f.t_far


# ------------------------------------------------------------------ analytic cases
@pytest.mark.parametrize("cam", CAMS, ids=IDS)
def test_constant_scalar_slab_thickness(cam):
    vol = box(0.8)
    tf = constant_tf(0.3, opacity_scale=1.7)
    img, t = vfray(vol, cam, tf)
    exp = expected_constant(tf, box_thickness(cam, 0.8))
    assert np.abs(img - exp).max() < 2e-5
    covered = exp[..., 3] > 0
    assert covered.sum() > 200
    # a convex mesh: exactly one run per covered pixel, nothing outside
    assert t["rays"] == covered.sum() and t["eye_rays"] == 0
    assert (img[~covered] == 0).all()


def linear_tf():
    s = np.arange(256) / 255.0
    rgba = np.empty((256, 4), np.float32)
    rgba[:, 0], rgba[:, 1], rgba[:, 2] = 1 - s, 0.3 + 0.5 * s, s
    rgba[:, 3] = 1 - np.exp(-(0.4 + 2.6 * s) * 0.5)  # tau linear in s: 0.8 -> 6 per unit
    return TransferFunction(rgba, unit_distance=0.5)


@pytest.mark.parametrize("cam", [Camera.orbit(20, 60, size=32), Camera.orbit(-35, 70, fov=30, size=32)],
                         ids=["ortho", "persp"])
@pytest.mark.parametrize("preset", ["linear", "hapt"])
def test_linear_field_exact_integral(cam, preset):
    # slab |y| <= .5 seen from above, scalar = y + .5: linear in every cell, so the ray integral
    # is the continuous one; with the HAPT preset the segments cross its kinks (split there)
    xs = np.linspace(-1.6, 1.6, 7)
    zs = np.linspace(-0.5, 0.5, 4)
    pts, tets = kuhn_grid(xs, xs, zs)
    rot = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=np.float64)  # z -> y
    vol = volume(pts @ rot.T, tets, pts[:, 2] + 0.5)
    tf = linear_tf() if preset == "linear" else TransferFunction.preset("hapt", opacity_scale=0.6)
    img, _ = vfray(vol, cam, tf)
    t_in, t_out, entry, exit_ = box_interval(cam, (-1.6, -0.5, -1.6), (1.6, 0.5, 1.6))
    # rays in through the top (scalar 1) and out through the bottom (scalar 0)
    through = (np.abs(entry[..., 1] - 0.5) < 1e-9) & (np.abs(exit_[..., 1] + 0.5) < 1e-9) & (t_out > t_in)
    rows, cols = np.nonzero(through)
    assert rows.size > 200
    worst = 0.0
    for row, col in list(zip(rows, cols))[:: max(1, rows.size // 80)]:
        exp = brute_ray(tf, 1.0, 0.0, t_out[row, col] - t_in[row, col])
        worst = max(worst, float(np.abs(img[row, col] - exp).max()))
    # the psi table (1024^2, nearest entry) and float32 geometry; the reference reaches 5e-5
    assert worst < 3e-4, worst


# ------------------------------------------------------------------ degenerate rays
def test_rays_exactly_through_vertices_and_edges():
    # an orthographic camera looking down -z with dyadic pixel centres u = (col + .5) / 32 - 1 and
    # a Kuhn grid whose vertices sit on pixel centres: rays run through vertices, along the
    # vertical edges (edges parallel to the rays), through the diagonal faces and their edges
    n = 64
    c = (np.arange(n) + 0.5) / (n / 2) - 1.0
    xs = c[[8, 16, 24, 32, 40, 48]]
    zs = np.array([-0.75, -0.25, 0.25, 0.5])
    pts, tets = kuhn_grid(xs, xs, zs)
    vol = volume(pts, tets)
    tf = constant_tf(0.5)
    view = look_at((0.0, 0.0, 4.0), (0.0, 0.0, 0.0))  # an exact translation
    cam = Camera(view, orthographic(1.0, 1.0, 1.0, 8.0), n, n)
    img, t = vfray(vol, cam, tf)
    X, Y = np.meshgrid(c, c)
    lo, hi = xs[0], xs[-1]
    inside = (X > lo) & (X < hi) & (Y > lo) & (Y < hi)
    on_wall = ((X == lo) | (X == hi)) & (Y >= lo) & (Y <= hi) | ((Y == lo) | (Y == hi)) & (X >= lo) & (X <= hi)
    exp = expected_constant(tf, np.where(inside, zs[-1] - zs[0], 0.0))
    assert np.abs(img - exp)[~on_wall].max() < 2e-5
    # rays on the outer walls graze the mesh: full depth or nothing, never a partial or double run
    wall = img[on_wall][:, 3]
    full = exp[inside][0, 3]
    assert np.all((np.abs(wall - full) < 2e-5) | (wall == 0))
    # one run per pixel: no ray counted twice at a shared edge or vertex, none lost
    assert t["rays"] == int(inside.sum() + (np.abs(wall - full) < 2e-5).sum())


def test_perspective_rays_through_vertices():
    # the eye at the origin looking down -z, 90 degrees: pixel rays (u, v, -1) with dyadic u, v;
    # the front layer of vertices (z = -2) lies on pixel rays
    n = 32
    u = (np.arange(n) + 0.5) / (n / 2) - 1.0
    xs = 2.0 * u[[4, 10, 16, 22, 28]]
    zs = np.array([-3.0, -2.5, -2.0])
    pts, tets = kuhn_grid(xs, xs, zs)
    vol = volume(pts, tets)
    tf = constant_tf(0.4)
    cam = Camera(np.eye(4), perspective(90.0, 1.0, 0.5, 10.0), n, n)
    img, t = vfray(vol, cam, tf)
    th = thickness_from(cam, vol)
    np.testing.assert_allclose(img, expected_constant(tf, th), atol=2e-5)
    # one run per pixel inside the front face's outline (its rays graze the mesh exactly on it:
    # a run of length zero or none), never two
    U, V = np.meshgrid(u, u)
    outline = (U >= xs[0] / 2) & (U <= xs[-1] / 2) & (V >= xs[0] / 2) & (V <= xs[-1] / 2)
    assert (th > 1e-12).sum() <= t["rays"] <= outline.sum()


# ------------------------------------------------------------------ non-convex meshes
def two_blocks():
    g = np.linspace(-0.9, 0.9, 7)
    keep = lambda i, j, k: (i <= 1) | (i >= 4)  # noqa: E731 - a gap |x| < .3 between two blocks
    pts, tets = kuhn_grid(g, np.linspace(-0.6, 0.6, 4), np.linspace(-0.5, 0.5, 3), keep)
    used = np.unique(tets)
    remap = np.full(len(pts), -1)
    remap[used] = np.arange(len(used))
    p = pts[used]
    return volume(p, remap[tets], 0.5 + 0.45 * np.sin(2.5 * p[:, 0]) * np.cos(2.0 * p[:, 1]))


@pytest.mark.parametrize("fov", [None, 35.0])
@pytest.mark.parametrize("mesh", ["two_blocks", "u_shape"])
def test_non_convex_meshes_against_reference(mesh, fov):
    if mesh == "two_blocks":
        vol = two_blocks()
    else:
        pts, tets = u_shape(9)
        vol = volume(pts, tets, 0.5 + 0.4 * np.sin(3 * pts[:, 0] + pts[:, 1]))
    tf = TransferFunction.preset("hapt", opacity_scale=0.7)
    # along -x: rays cross both blocks / both legs of the U (two entries each)
    for cam in (Camera.orbit(90, 0, size=40, fov=fov, distance=4.0 if fov else None),
                Camera.orbit(70, 25, size=40, fov=fov, distance=4.0 if fov else None)):
        img, t = vfray(vol, cam, tf)
        ref = reference(vol, cam, tf)
        assert footprint_psnr(img, ref) > 60, footprint_psnr(img, ref)
        assert np.abs(img - ref).max() < 2e-3
        covered = (ref[..., 3] > 0).sum()
        assert t["rays"] > covered  # re-entries: more runs than pixels


def test_non_convex_constant_thickness_brute_force():
    pts, tets = u_shape(9)
    vol = volume(pts, tets)
    tf = constant_tf(0.4)
    cam = Camera.orbit(90, 0, size=24)
    img, _ = vfray(vol, cam, tf)
    th = thickness_from(cam, vol)
    np.testing.assert_allclose(img, expected_constant(tf, th), atol=2e-5)
    np.testing.assert_allclose(np.unique(np.round(th[th > 0], 9)), [1.5, 2.0])


# ------------------------------------------------------------------ the eye inside
def near_depth(cam):
    """Ray parameter of the near plane for the unit directions of ``Camera.pixel_rays``."""
    f = ray_frame(cam)
    _, d = cam.pixel_rays()
    view_d = d @ cam.view[:3, :3].T
    return f.t_near / -view_d[..., 2]


@pytest.mark.parametrize("eye", [(0.1, 0.05, 0.2), (0.0, 0.0, 0.0)], ids=["inside", "on_a_vertex"])
def test_camera_inside_a_block(eye):
    vol = box(0.8, n=5)  # (0, 0, 0) is a grid vertex
    tf = constant_tf(0.35)
    view = look_at(eye, (0.7, -0.2, -0.9))
    cam = Camera(view, perspective(70.0, 1.0, 0.05, 10.0), 40, 40)
    img, t = vfray(vol, cam, tf)
    assert t["eye_inside"] and t["eye_rays"] == 40 * 40
    th = thickness_from(cam, vol, near_depth(cam))
    np.testing.assert_allclose(img, expected_constant(tf, th), atol=3e-5)
    assert img[..., 3].min() > 0.2  # every pixel sees the block in front of the eye


def test_camera_inside_with_a_linear_field():
    vol = box(0.8, n=4, scalars=lambda p: 0.5 + 0.5 * p[:, 2] / 0.8)
    tf = linear_tf()
    view = look_at((0.2, -0.1, 0.3), (0.0, 0.0, -1.0))
    cam = Camera(view, perspective(50.0, 1.0, 0.1, 10.0), 24, 24)
    img, _ = vfray(vol, cam, tf)
    o, d = cam.pixel_rays()
    t0 = near_depth(cam)
    th = box_thickness(cam, 0.8)  # from the eye (behind it counts as negative: exit depth)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_exit = np.nanmin(np.maximum((-0.8 - o) / d, (0.8 - o) / d), axis=-1)
    assert (t_exit > t0).all() and (th > 0).all()
    for row, col in [(0, 0), (5, 17), (12, 12), (23, 3), (20, 22)]:
        p0 = o[row, col] + t0[row, col] * d[row, col]
        p1 = o[row, col] + t_exit[row, col] * d[row, col]
        s0, s1 = 0.5 + 0.5 * p0[2] / 0.8, 0.5 + 0.5 * p1[2] / 0.8
        exp = brute_ray(tf, s0, s1, t_exit[row, col] - t0[row, col])
        np.testing.assert_allclose(img[row, col], exp, atol=3e-4)


def test_perspective_eye_outside_with_the_mesh_behind_it():
    # the eye just above the box, looking along its top face: part of the mesh lies behind the
    # eye plane and the visible faces cross it (their projection is clipped at the eye plane)
    vol = box(0.8, n=5)
    tf = constant_tf(0.35)
    view = look_at((0.1, -0.2, 0.85), (0.2, 1.5, 0.3))
    cam = Camera(view, perspective(110.0, 1.0, 0.01, 10.0), 40, 40)
    img, t = vfray(vol, cam, tf)
    assert not t["eye_inside"]
    th = thickness_from(cam, vol, near_depth(cam))
    assert (th > 0).mean() > 0.3 and (th == 0).mean() > 0.1
    np.testing.assert_allclose(img, expected_constant(tf, th), atol=3e-5)


@pytest.mark.parametrize("mesh", ["grid", "u_shape"])
def test_eye_distance_sweep_far_to_inside(mesh):
    # a perspective eye flying from far away into the volume (through its boundary), FOV 20-120
    if mesh == "grid":
        vol = box(0.8, n=4)
    else:
        pts, tets = u_shape(7)
        vol = volume(pts, tets)
    tf = constant_tf(0.35)
    direction = np.array([0.35, 0.5, 0.79])
    for distance, fov in ((4.0, 20.0), (2.0, 45.0), (1.1, 70.0), (0.75, 90.0), (0.4, 120.0), (0.05, 100.0)):
        eye = direction / np.linalg.norm(direction) * distance + np.array([0.0, -0.45, 0.0])
        view = look_at(eye, (0.0, -0.3, 0.0))
        cam = Camera(view, perspective(fov, 1.0, 0.02, 20.0), 24, 24)
        img, _ = vfray(vol, cam, tf)
        th = thickness_from(cam, vol, near_depth(cam))
        np.testing.assert_allclose(img, expected_constant(tf, th), atol=3e-5,
                                   err_msg=f"eye distance {distance}, fov {fov}")


def test_camera_inside_the_u_sees_the_other_leg():
    pts, tets = u_shape(9)
    vol = volume(pts, tets)
    tf = constant_tf(0.3)
    # in the left leg (x < -1/3, y > -1/3) looking along +x: through the notch into the right leg
    view = look_at((-0.7, 0.5, 0.0), (1.0, 0.5, 0.0))
    cam = Camera(view, perspective(60.0, 1.0, 0.02, 10.0), 32, 32)
    img, t = vfray(vol, cam, tf)
    assert t["eye_inside"]
    th = thickness_from(cam, vol, near_depth(cam))
    np.testing.assert_allclose(img, expected_constant(tf, th), atol=3e-5)
    assert t["rays"] > 32 * 32 // 4  # runs entering the other leg start at visible faces


@pytest.mark.parametrize("fov", [None, 50.0])
def test_near_plane_inside_the_mesh_and_the_far_plane_cuts_nothing(fov):
    """The near plane cuts the box away in front of it; the far plane, inside the box or beyond
    it, cuts nothing (Camera.near_plane: the house convention, as core.volume.reference)."""
    vol = box(0.8)
    tf = constant_tf(0.3)
    view = look_at((0.0, 0.0, 0.2), (0.0, 0.0, -1.0))  # the near plane cuts the box
    proj = orthographic(1.2, 1.0, 0.1, 5.0) if fov is None else perspective(fov, 1.0, 0.1, 5.0)
    for far in (5.0, 0.7):  # the far plane beyond the box, then inside it (z = -0.5)
        proj = proj.copy()
        if fov is None:
            proj[2, 2], proj[2, 3] = -2.0 / (far - 0.1), -(far + 0.1) / (far - 0.1)
        else:
            proj[2, 2], proj[2, 3] = (far + 0.1) / (0.1 - far), 2.0 * far * 0.1 / (0.1 - far)
        cam = Camera(view, proj, 32, 32)
        img, _ = vfray(vol, cam, tf)
        o, d = cam.pixel_rays()
        lo, hi = ray_tet_intervals(vol, o.reshape(-1, 3), d.reshape(-1, 3))
        t_near = near_depth(cam).reshape(-1, 1)
        if fov is None:  # rays start on the near plane: t counts from there
            t_near = np.zeros_like(t_near)
        th = union_length(np.maximum(lo, t_near), hi).reshape(32, 32)
        np.testing.assert_allclose(img, expected_constant(tf, th), atol=2e-5)
        if fov is None:
            assert np.isclose(th.max(), 0.9)  # from z = 0.1 to -0.8, whatever the far plane
        np.testing.assert_allclose(img, render_reference(vol, cam, tf), atol=2e-5)


# ------------------------------------------------------------------ against the reference
@pytest.mark.parametrize("cam", CAMS, ids=IDS)
def test_random_mesh_against_reference(cam):
    p, t = random_convex(400, seed=3)
    vol = volume(p, t, (p[:, 0] + 1) / 2 * 0.8 + 0.1 * np.sin(4 * p[:, 1]))
    tf = TransferFunction.preset("hapt")
    img, _ = vfray(vol, cam, tf)
    ref = reference(vol, cam, tf)
    assert footprint_psnr(img, ref) > 60
    assert np.abs(img - ref).max() < 2e-3


def test_hash_and_layout_do_not_change_the_image():
    p, t = random_convex(300, seed=8)
    vol = volume(p, t, (p[:, 2] + 1) / 2)
    tf = TransferFunction.preset("hapt")
    # without the hash the crossings come from the orientation areas (barycentric), with it
    # from the created face planes: the same points, orthographic and perspective
    # (the psi table filtered: a nearest lookup may take the neighbouring entry for a rounding)
    for cam in (CAMS[0], CAMS[2]):
        base, tb = vfray(vol, cam, tf, hash_size=0, reorder=False, psi_nearest=False)
        for kw in (dict(hash_size=32), dict(hash_size=4, reorder=True), dict(local_size=8, rays_per_thread=1)):
            img, t = vfray(vol, cam, tf, psi_nearest=False, **kw)
            np.testing.assert_allclose(img, base, atol=1e-5)  # face planes from reordered vertices
            assert t["rays"] == tb["rays"] and t["cells_visited"] == tb["cells_visited"]


def test_image_in_bands_and_wide_grids():
    # a frame whose lists would exceed the reserve renders in bands of rows, the same image
    vol = box(0.8, scalars=lambda p: (p[:, 0] + 0.8) / 1.6)
    tf = TransferFunction.preset("hapt")
    for cam in (Camera.orbit(30, 20, size=(300, 200)), Camera.orbit(30, 20, size=(300, 200), fov=40.0),
                Camera(look_at((0.1, 0.05, 0.2), (0.7, -0.2, -0.9)), perspective(70.0, 1.0, 0.05, 10.0), 64, 48)):
        whole, t1 = vfray(vol, cam, tf)
        banded, t = vfray(vol, cam, tf, max_image_pixels=cam.width * 11)
        assert t1["bands"] == 1 and t["bands"] == -(-cam.height // 11)
        np.testing.assert_array_equal(banded, whole)
        assert (t["rays"], t["eye_rays"], t["cells_visited"]) == (t1["rays"], t1["eye_rays"], t1["cells_visited"])
    # more than 65535 workgroups in one dispatch run as x by y: the casting kernel of a box
    # that fills 1600^2 pixels (2.6 M rays, 32 a workgroup)
    big = box(2.0, n=2)
    cam = Camera.orbit(30, 20, size=1600, distance=10.0, radius=3.5)  # near plane outside
    img, t = vfray(big, cam, constant_tf(0.3), max_image_pixels=1600 * 1600, budget_bytes=512 << 20)
    assert t["bands"] == 1 and t["rays"] > 32 * 65535
    exp = expected_constant(constant_tf(0.3), box_thickness(cam, 2.0))
    assert np.abs(img - exp).max() < 2e-5 and (exp[..., 3] > 0).all()
    # only the box of the pixels with rays is resolved and read back, the rest is transparent:
    # a frame that fills the image, then one whose footprint is small (the GPU image still
    # holds the first frame outside it)
    small = box(0.25)
    r = VFRayRenderer(small)
    try:
        full, _ = r.render(Camera.orbit(30, 20, size=(300, 200), ortho_scale=0.1), constant_tf(0.3))
        cam = Camera.orbit(30, 20, size=(300, 200))
        img, t = r.render(cam, constant_tf(0.3), max_opacity=1.0)
    finally:
        r.release()
    exp = expected_constant(constant_tf(0.3), box_thickness(cam, 0.25))
    assert (full[..., 3] > 0).all()
    assert np.abs(img - exp).max() < 2e-5 and 500 < (exp[..., 3] > 0).sum() < 0.2 * exp[..., 3].size


def test_profile_times_every_stage_and_keeps_the_image():
    # profile=True finishes each stage before the next and names it; the image is the same
    vol = box(0.8, scalars=lambda p: (p[:, 0] + 0.8) / 1.6)
    tf = TransferFunction.preset("hapt")
    cam = Camera.orbit(30, 20, size=(64, 40))
    r = VFRayRenderer(vol)
    try:
        plain, _ = r.render(cam, tf)
        img, t = r.render(cam, tf, profile=True)
    finally:
        r.release()
    np.testing.assert_array_equal(img, plain)
    stages = ("setup", "transform", "faces", "project", "dispatch", "visible", "cast", "resolve",
              "counters", "readback")
    assert all(t[f"{k}_ms"] >= 0 for k in stages)
    assert sum(t[f"{k}_ms"] for k in stages) <= t["frame_ms"] + 1e-6


# ------------------------------------------------------------------ early termination
def test_early_ray_termination_bounded_error_and_saving():
    g = np.linspace(-0.8, 0.8, 7)
    pts, tets = kuhn_grid(g, g, g)
    vol = volume(pts, tets, (pts[:, 0] + 0.8) / 1.6)
    tf = TransferFunction.preset("hapt", opacity_scale=4.0)
    cam = Camera.orbit(30, 20, size=40)
    full, t_full = vfray(vol, cam, tf, max_opacity=1.0)
    cut, t_cut = vfray(vol, cam, tf, max_opacity=0.995)  # the default
    assert t_full["rays_terminated"] == 0 and t_cut["rays_terminated"] > 100
    assert t_cut["cells_visited"] < 0.8 * t_full["cells_visited"]
    # what a stopped ray leaves out is at most its remaining transparency
    assert np.abs(cut - full).max() <= 0.005 + 1e-5
    assert footprint_psnr(full, reference(vol, cam, tf)) > 60
    with pytest.raises(VFRayError, match="max_opacity"):
        render_vfray(vol, cam, tf, max_opacity=0.0)


# ------------------------------------------------------------------ time series, memory, platform
def test_time_series_replaces_only_the_scalars():
    vol = box(0.8, scalars=lambda p: (p[:, 0] + 0.8) / 1.6)
    frames = [(vol.positions[:, k % 3].astype(np.float64) + 0.8) / 1.6 for k in range(3)]
    series = TimeSeries(mesh=vol, scalars=frames)
    tf = TransferFunction.preset("hapt")
    cam = CAMS[2]
    images, timings = render_vfray(series, cam, tf, max_opacity=1.0)
    assert len(images) == 3
    for k in range(3):
        single, _ = vfray(series.frame(k), cam, tf)
        np.testing.assert_allclose(images[k], single, atol=1e-6)
    assert np.abs(images[0] - images[1]).max() > 0.02


def test_gpu_bytes_per_tet_and_budget():
    p, t = random_convex(500, seed=1)
    vol = volume(p, t)
    r = VFRayRenderer(vol)
    try:
        _, timings = r.render(CAMS[0], constant_tf(0.3))
        # tetList 16 + conTet 16 bytes per cell, 32 per vertex, 4 per external face
        assert 32 < r.bytes_per_tet < 45
        assert timings["gpu_bytes"] == r.gpu_bytes > r.mesh_bytes
    finally:
        r.release()
    with pytest.raises(VFRayError, match="budget of 1,000,000 bytes") as info:
        VFRayRenderer(vol, budget_bytes=1_000_000, max_image_pixels=64 * 64)
    need = int(re.search(r"needs ([\d,]+) bytes", str(info.value)).group(1).replace(",", ""))
    # enough for the mesh and a 64 x 64 reserve, not for a frame's lists: a clear error too
    r = VFRayRenderer(vol, budget_bytes=need + 2000, max_image_pixels=64 * 64)
    try:
        with pytest.raises(VFRayError, match="400x400 VF-Ray frame .in bands of 10 rows. needs .* budget"):
            r.render(Camera.orbit(30, 20, size=400), constant_tf(0.3))
    finally:
        r.release()


class _FakeContext:
    def __init__(self, version, blocks=16, bindings=16):
        self.version_code = version
        self.info = {"GL_RENDERER": "Apple M2", "GL_MAX_COMPUTE_SHADER_STORAGE_BLOCKS": blocks,
                     "GL_MAX_SHADER_STORAGE_BUFFER_BINDINGS": bindings}


def test_capability_problem_names_what_is_missing():
    assert capability_problem() is None  # this context (GL 4.5) runs it
    msg = capability_problem(_FakeContext(410))
    assert "4.3" in msg and "compute" in msg and "4.1" in msg and "Apple M2" in msg
    assert "storage" in capability_problem(_FakeContext(430, blocks=4))
    with pytest.raises(VFRayError, match="4.3"):
        VFRayRenderer(box(), ctx=_FakeContext(410))


def test_cli_render_vfray(tmp_path, capsys):
    from core.volume.__main__ import main
    from core.volume.io import save_volume

    path = tmp_path / "box.off"
    save_volume(box(0.8, scalars=lambda p: (p[:, 1] + 0.8) / 1.6), path)
    npy = tmp_path / "vf.npy"
    assert main(["render", str(path), "--algorithm", "vfray", "--size", "48", "--frames", "2",
                 "--rotate", "20", "--npy", str(npy), "--max-opacity", "1"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("frame_ms", "gpu_bytes", "cells_visited", "bytes_per_tet", "rays", "rays_terminated"):
        assert key in out
    assert out["algorithm"] == "vfray" and out["frames"] == 2 and out["max_opacity"] == 1.0
    ref = tmp_path / "ref.npy"
    assert main(["render", str(path), "--size", "48", "--npy", str(ref)]) == 0
    capsys.readouterr()
    assert footprint_psnr(np.load(npy), np.load(ref)) > 60
