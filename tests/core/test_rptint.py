"""RPTINT (thesis 3.2) against independent expectations: the grid's face-by-face visibility
relation (every octant, perspective eyes, bricks with gaps), analytic thickness of a constant
grid, the exact reference ray caster on the same grid tetrahedralized (linear fields, anisotropic
spacing, sums of Gaussians, clipped grids), HAPT with the exact MPVONC order, CPU marching
tetrahedra for the iso-surfaces and IPTINT with the grid's gradients for DVR + iso."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path
from scipy.spatial import Delaunay

from core.gpu import GLContextError
from core.render.rptint_bricks import brick_ranges, draw_plan, memory_bricks
from core.render.rptint_order import Observer, tet_sequence
from core.volume.camera import Camera
from core.volume.model import TET_FACES, RegularVolume, TetVolume, TimeSeries
from core.volume.transfer_function import TransferFunction

ROOT = Path(__file__).resolve().parents[2]
UD = 0.5

try:
    from core.gpu import get_context

    get_context()
    HAVE_GL = True
except GLContextError as exc:  # pragma: no cover
    HAVE_GL, GL_REASON = False, f"no headless GL: {exc}"
gl = pytest.mark.skipif(not HAVE_GL, reason="no headless GL" if HAVE_GL else GL_REASON)


# ------------------------------------------------------------------ data
def make_grid(dims, spacing, origin, field, scalar_range=None) -> RegularVolume:
    """A RegularVolume whose scalars are ``field(x, y, z)`` at its points (world coordinates)."""
    axes = [o + h * np.arange(n) for o, h, n in zip(origin, spacing, dims)]
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    return RegularVolume(dims=dims, spacing=spacing, origin=origin,
                         scalars=np.asarray(field(x, y, z), dtype=np.float64).ravel(),
                         scalar_range=scalar_range)


def gaussians(x, y, z):
    return (np.exp(-((x - 0.3) ** 2 + (y + 0.2) ** 2 + z ** 2) * 4.0)
            + 0.7 * np.exp(-((x + 0.4) ** 2 + (y - 0.3) ** 2 + (z - 0.2) ** 2) * 7.0))


def linear_tf():
    """Colour and attenuation linear in s (tau 0.6 -> 3.0): partial pre-integration is exact."""
    s = np.linspace(0.0, 1.0, 256)[:, None]
    colour = (1 - s) * np.array([1.0, 0.2, 0.0]) + s * np.array([0.0, 0.4, 1.0])
    alpha = 1.0 - np.exp(-(0.6 + 2.4 * s) * UD)
    return TransferFunction(np.hstack([colour, alpha]).astype(np.float32), unit_distance=UD)


def constant_tf(colour=(0.8, 0.5, 0.2), tau=1.5):
    rgba = np.tile(np.append(colour, 1.0 - np.exp(-tau * UD)), (256, 1))
    return TransferFunction(rgba.astype(np.float32), unit_distance=UD)


def interior(mask, pixels=2):
    return ndimage.binary_erosion(mask, iterations=pixels)


def footprint_psnr(img, ref):
    m = (img[..., 3] > 0.5 / 255) | (ref[..., 3] > 0.5 / 255)
    mse = float(np.mean((img[m][:, :3].astype(np.float64) - ref[m][:, :3]) ** 2))
    return np.inf if mse == 0 else 10 * np.log10(1 / mse)


# ------------------------------------------------------------------ the order, face by face
def _behind_relation(vol: TetVolume, observer_world):
    """Edges (u, v) of the grid's visibility relation: tetrahedra u and v share a face and u is
    behind it as seen by the observer (ortho: ('dir', towards the observer); persp: ('eye', p))."""
    kind, value = observer_world
    adj = vol.face_adjacency
    p = vol.positions.astype(np.float64)
    t, f = np.nonzero(adj >= 0)
    u = adj[t, f]
    keep = t < u
    t, f, u = t[keep], f[keep], u[keep]
    tri = vol.tets[t[:, None], TET_FACES[f]]
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    n = np.cross(b - a, c - a)
    side_t = np.einsum("ij,ij->i", n, p[vol.tets[t, f]] - a)
    side_obs = n @ value if kind == "dir" else np.einsum("ij,ij->i", n, value - a)
    front_t = side_t * side_obs > 0  # t on the observer's side: u behind, drawn first
    behind = np.where(front_t, u, t)
    front = np.where(front_t, t, u)
    constrained = np.abs(side_obs) > 1e-12 * np.abs(n).sum(axis=1).max()
    return behind[constrained], front[constrained]


OCTANT_DIRS = [np.array([sx * 0.31, sy * 0.72, sz * 0.55]) for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)]


def _observers(grid):
    spacing = np.asarray(grid.spacing)
    origin = np.asarray(grid.origin)
    out = [(Observer(toward=d / spacing), ("dir", d)) for d in OCTANT_DIRS]
    ext = spacing * (np.asarray(grid.dims) - 1)
    # (eyes off the grid planes: on one, the faces in it are edge-on and either order is right)
    for frac in ([-0.7, 0.43, 0.61], [1.8, -0.5, 2.2], [0.47, 0.53, -1.5], [0.33, 0.62, 0.41]):  # last inside
        eye = origin + np.asarray(frac) * ext
        out.append((Observer(toward=np.zeros(3), eye=(eye - origin) / spacing), ("eye", eye)))
    return out


def _plan_sequence(grid, observer, visible, bricks, b):
    cells = np.asarray(grid.dims) - 1
    plan = draw_plan(bricks, visible, np.zeros(3, int), cells, observer, b, odd=not observer.perspective)
    return tet_sequence([box for _, boxes in plan for box in boxes], grid.dims, observer)


def test_traversal_puts_every_tetrahedron_after_the_ones_behind_it():
    """All 8 octants (orthographic) and perspective eyes on several sides and inside, one box and
    the brick/odd-split/memory-brick plans: a face-by-face check of the whole order."""
    grid = make_grid((6, 5, 7), (0.3, 0.5, 0.2), (-0.4, 0.1, 0.3), gaussians)
    vol = grid.to_tets()
    for observer, world in _observers(grid):
        behind, front = _behind_relation(vol, world)
        assert len(behind) > 500
        for b, bricks in ((64, memory_bricks(grid.dims, 1, 1 << 30, 2048, 64)),
                          (1, memory_bricks(grid.dims, 1, 1 << 30, 2048, 1)),
                          (2, memory_bricks(grid.dims, 1, 150, 2048, 2))):
            vis = np.ones(tuple(-(-(n - 1) // b) for n in grid.dims[::-1]), dtype=bool)
            seq = _plan_sequence(grid, observer, vis, bricks, b)
            assert sorted(seq.tolist()) == list(range(vol.n_tets)), (b, len(bricks))
            pos = np.empty(vol.n_tets, dtype=np.int64)
            pos[seq] = np.arange(len(seq))
            bad = pos[behind] > pos[front]
            assert not bad.any(), (world, b, len(bricks), int(bad.sum()))


def test_traversal_with_discarded_bricks_is_a_subsequence_of_a_visibility_order():
    """Bricks left out (transparent) must not reorder the others: no drawn tetrahedron may come
    before one that the relation's transitive closure puts behind it (through left-out cells)."""
    grid = make_grid((7, 6, 5), (0.4, 0.3, 0.5), (0.0, 0.0, 0.0), gaussians)
    vol = grid.to_tets()
    rng = np.random.default_rng(5)
    b = 2
    shape = tuple(-(-(n - 1) // b) for n in grid.dims[::-1])
    for observer, world in _observers(grid):
        behind, front = _behind_relation(vol, world)
        graph = coo_matrix((np.ones(len(behind)), (behind, front)), shape=(vol.n_tets,) * 2).tocsr()
        reach = np.isfinite(shortest_path(graph, directed=True, unweighted=True))
        for _ in range(2):
            visible = rng.random(shape) < 0.6
            seq = _plan_sequence(grid, observer, visible, memory_bricks(grid.dims, 1, 200, 2048, b), b)
            assert len(seq) and len(seq) < vol.n_tets
            later = np.triu(np.ones((len(seq), len(seq)), dtype=bool), 1)  # i drawn before j
            wrong = reach[np.ix_(seq, seq)].T & later  # j must precede i, but i is drawn first
            assert not wrong.any(), world


def test_brick_ranges_are_the_extremes_over_each_brick_points():
    rng = np.random.default_rng(2)
    v = rng.random((9, 7, 12)).astype(np.float32)
    lo, hi = brick_ranges(v, 4)
    assert lo.shape == (2, 2, 3)
    for bz in range(2):
        for by in range(2):
            for bx in range(3):
                block = v[4 * bz:4 * bz + 5, 4 * by:4 * by + 5, 4 * bx:4 * bx + 5]
                assert lo[bz, by, bx] == block.min() and hi[bz, by, bx] == block.max()


# ------------------------------------------------------------------ images
if HAVE_GL:
    from core.render.rptint import GL_REQUIRES, RptintError, RptintRenderer, render_rptint
    from core.volume.reference import render_reference


def _chord(cam, lo, hi):
    o, d = cam.pixel_rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (lo - o) / d, (hi - o) / d
    t0 = np.nan_to_num(np.minimum(ta, tb), nan=-np.inf).max(-1)
    t1 = np.nan_to_num(np.maximum(ta, tb), nan=np.inf).min(-1)
    if not cam.is_perspective:
        return np.clip(t1 - t0, 0, None)
    return np.clip(t1 - np.maximum(t0, 0), 0, None)


@gl
def test_declares_gl_41_without_geometry_shaders():
    assert GL_REQUIRES.version == 410 and "geometry_shaders" not in GL_REQUIRES.features


@gl
@pytest.mark.parametrize("fov", [None, 45.0])
def test_constant_grid_thickness_is_exact(fov):
    grid = make_grid((4, 3, 5), (0.5, 0.7, 0.35), (-0.75, -0.7, -0.7), lambda x, y, z: 0 * x + 0.5,
                     scalar_range=(0.0, 1.0))
    tau = 1.7
    tf = constant_tf(tau=tau)
    rng = np.random.default_rng(7)
    lo, hi = grid.bbox
    for _ in range(3):
        cam = Camera.orbit(float(rng.uniform(0, 360)), float(rng.uniform(-70, 70)), size=80, fov=fov)
        img, t = render_rptint(grid, cam, tf)
        alpha = 1 - np.exp(-tau * _chord(cam, lo, hi))
        inner = interior(alpha > 0)
        assert inner.sum() > 300
        assert np.abs(img[..., 3] - alpha)[inner].max() < 3e-4
        assert np.abs(img[..., :3] - alpha[..., None] * np.array([0.8, 0.5, 0.2]))[inner].max() < 3e-4
        assert img[~ndimage.binary_dilation(alpha > 0)].max() == 0.0
        assert t["cells_drawn"] == 24 and t["tets_drawn"] == 120


@gl
@pytest.mark.parametrize("fov", [None, 50.0])
def test_linear_field_matches_the_exact_reference(fov):
    grid = make_grid((5, 4, 6), (0.4, 0.5, 0.3), (-0.8, -0.75, -0.75), lambda x, y, z: 0.7 * x - 0.4 * y + z)
    tf = linear_tf()
    vol = grid.to_tets()
    for az, el in ((35, 25), (200, -40)):
        cam = Camera.orbit(az, el, size=72, fov=fov)
        img, _ = render_rptint(grid, cam, tf)
        ref = render_reference(vol, cam, tf)
        inner = interior(ref[..., 3] > 0)
        assert np.abs(img - ref)[inner].max() < 2e-3
        assert footprint_psnr(img, ref) > 55


@gl
def test_all_octants_and_perspective_match_hapt_with_the_exact_order():
    """A sorted draw: HAPT on the tetrahedralized grid with the MPVONC order (thesis 3.4)."""
    from core.render.hapt import HaptRenderer

    rng = np.random.default_rng(1)
    grid = RegularVolume(dims=(5, 4, 6), spacing=(0.45, 0.6, 0.3), origin=(-0.9, -0.9, -0.75),
                         scalars=rng.random(120))
    tf = TransferFunction.preset("hapt")
    vol = grid.to_tets()
    r, h = RptintRenderer(grid), HaptRenderer(vol)
    try:
        cams = [Camera.orbit(az, el, size=64) for az in (40, 130, 220, 310) for el in (35, -35)]
        cams += [Camera.orbit(25, 30, size=64, fov=50), Camera.orbit(250, -20, size=64, fov=70)]
        for cam in cams:
            img, _ = r.render(cam, tf)
            ref, _ = h.render(cam, tf, sort="exact")
            assert ref[..., 3].max() > 0.5
            assert np.abs(img - ref).max() < 1e-3, (cam.eye, np.abs(img - ref).max())
    finally:
        r.release()
        h.release()


@gl
def test_anisotropic_grid_of_gaussians_matches_the_reference():
    # a TF linear in s: partial pre-integration is then exact, as the reference
    grid = make_grid((9, 6, 8), (0.22, 0.4, 0.25), (-0.9, -1.0, -0.85), gaussians).normalized()
    tf = linear_tf()
    vol = grid.to_tets()
    for cam in (Camera.orbit(30, 20, size=80), Camera.orbit(150, -30, size=80, fov=40)):
        img, _ = render_rptint(grid, cam, tf)
        ref = render_reference(vol, cam, tf)
        assert footprint_psnr(img, ref) > 60
        assert np.abs(img - ref)[interior(ref[..., 3] > 0)].max() < 2e-3


@gl
def test_neghip_block_matches_the_reference():
    from core.volume.io import load_volume

    full = load_volume(ROOT / "sample_data" / "neghip.nhdr")
    v = full.values[20:36, 18:34, 24:40]
    block = RegularVolume(dims=v.shape[::-1], spacing=full.spacing, origin=(0, 0, 0), scalars=v.ravel(),
                          scalar_range=full.scalar_range).normalized()
    tf = TransferFunction.preset("hapt")
    cam = Camera.orbit(30, 20, size=64)
    img, t = render_rptint(block, cam, tf)
    assert t["bytes_per_voxel"] == 4  # uint8 data stored as it is, 4 points a texel (the brick path)
    ref = render_reference(block.to_tets(), cam, tf)
    assert footprint_psnr(img, ref) > 50


def _sub_grid(grid, cells_x):
    """The grid's first ``cells_x`` cells along x, as a grid of its own."""
    nx, ny, nz = grid.dims
    v = grid.values[:, :, :cells_x + 1]
    return RegularVolume(dims=(cells_x + 1, ny, nz), spacing=grid.spacing, origin=grid.origin,
                         scalars=np.ascontiguousarray(v).ravel(), scalar_range=grid.scalar_range)


@gl
@pytest.mark.parametrize("fov", [None, 40.0])
def test_clipping_removes_exactly_the_clipped_half(fov):
    rng = np.random.default_rng(4)
    grid = RegularVolume(dims=(7, 6, 5), spacing=(0.3, 0.35, 0.4), origin=(-0.9, -0.9, -0.8),
                         scalars=rng.random(210))
    tf = linear_tf()  # exact partial pre-integration: the reference's values, whatever the data
    half = _sub_grid(grid, 3)  # x <= origin + 3 cells = the box's first half
    x_mid = grid.origin[0] + 3 * grid.spacing[0]
    cam = Camera.orbit(120, 25, size=72, fov=fov)  # the cut face in view
    ref = render_reference(half.to_tets(), cam, tf)
    whole, _ = render_rptint(grid, cam, tf)
    r = RptintRenderer(grid)
    try:
        for kw in ({"clip_box": ((0, 0, 0), (0.5, 1, 1))}, {"clip_plane": ((1, 0, 0), x_mid)},
                   {"clip_plane": ((2, 0, 0), 2 * x_mid + 1e-7)}):
            img, t = r.render(cam, tf, **kw)
            assert (img[..., 3] > 1e-3).sum() < (whole[..., 3] > 1e-3).sum()
            drawn, expect = img[..., 3] > 1e-3, ref[..., 3] > 1e-3
            assert (drawn == expect)[interior(expect, 1) | ~ndimage.binary_dilation(expect)].all(), kw
            assert np.abs(img - ref)[interior(expect, 1)].max() < 2e-3, kw
    finally:
        r.release()


@gl
def test_clipping_between_grid_planes_is_exact_for_a_linear_field():
    """A box face inside a cell and an oblique plane: the kept part of a linear field is the same
    field on the kept polyhedron, rendered by the reference from any tetrahedralization of it."""
    f = lambda x, y, z: 0.6 * x + 0.3 * y - 0.5 * z  # noqa: E731
    grid = make_grid((5, 5, 5), (0.4,) * 3, (-0.8,) * 3, f, scalar_range=(-1.2, 1.2))
    tf = linear_tf()
    cam = Camera.orbit(140, 30, size=72)
    # box x <= 0.37 of the extent (inside the second cell): a grid on [-0.8, -0.8 + 0.37 * 1.6]
    x_cut = -0.8 + 0.37 * 1.6
    cut = make_grid((3, 5, 5), ((x_cut + 0.8) / 2, 0.4, 0.4), (-0.8,) * 3, f, scalar_range=(-1.2, 1.2))
    img, _ = render_rptint(grid, cam, tf, clip_box=((0, 0, 0), (0.37, 1, 1)))
    ref = render_reference(cut.to_tets(), cam, tf)
    inner = interior(ref[..., 3] > 1e-3, 1)
    assert inner.sum() > 300 and np.abs(img - ref)[inner].max() < 2e-3
    # oblique plane n . p <= d: the kept polyhedron = box corners kept + edge crossings
    n, d = np.array([0.6, -0.5, 0.62]), 0.15
    corners = np.array([[x, y, z] for x in (-0.8, 0.8) for y in (-0.8, 0.8) for z in (-0.8, 0.8)])
    pts = [c for c in corners if c @ n <= d]
    for i in range(8):
        for j in range(i + 1, 8):
            a, b = corners[i], corners[j]
            if np.count_nonzero(a != b) == 1 and (a @ n - d) * (b @ n - d) < 0:
                pts.append(a + (d - a @ n) / ((b - a) @ n) * (b - a))
    pts = np.array(pts)
    poly = TetVolume.from_arrays(pts, Delaunay(pts).simplices, f(*pts.T), scalar_range=(-1.2, 1.2))
    img, _ = render_rptint(grid, cam, tf, clip_plane=(n, d))
    ref = render_reference(poly, cam, tf)
    inner = interior(ref[..., 3] > 1e-3, 1)
    assert inner.sum() > 300 and np.abs(img - ref)[inner].max() < 2e-3


# ------------------------------------------------------------------ iso-surfaces
def _marching_tetrahedra(vol: TetVolume, gradients, value):
    """CPU marching tetrahedra: triangles (T, 3, 3) and their vertex gradients (T, 3, 3)."""
    s = vol.scalars.astype(np.float64)
    p = vol.positions.astype(np.float64)
    tris, grads = [], []
    for tet in vol.tets:
        above = [i for i in tet if s[i] >= value]
        below = [i for i in tet if s[i] < value]
        if not above or not below:
            continue

        def cross(i, j):
            u = (value - s[i]) / (s[j] - s[i])
            return p[i] + u * (p[j] - p[i]), gradients[i] + u * (gradients[j] - gradients[i])

        if len(above) == 1 or len(below) == 1:
            lone, others = (above[0], below) if len(above) == 1 else (below[0], above)
            pts = [cross(lone, o) for o in others]
            tris.append([q for q, _ in pts])
            grads.append([g for _, g in pts])
        else:
            quad = [cross(above[0], below[0]), cross(above[0], below[1]), cross(above[1], below[1]),
                    cross(above[1], below[0])]
            for k in ((0, 1, 2), (0, 2, 3)):
                tris.append([quad[i][0] for i in k])
                grads.append([quad[i][1] for i in k])
    return np.array(tris), np.array(grads)


def _ray_cast_triangles(cam, tris, grads):
    """Nearest hit of each pixel ray: (hit mask (H, W), interpolated gradient (H, W, 3))."""
    o, d = cam.pixel_rays()
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    best = np.full(len(o), np.inf)
    grad = np.zeros((len(o), 3))
    for tri, g in zip(tris, grads):
        e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
        pv = np.cross(d, e2)
        det = pv @ e1
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            tv = o - tri[0]
            u = np.einsum("ij,ij->i", tv, pv) * inv
            qv = np.cross(tv, e1)
            v = np.einsum("ij,ij->i", qv, d) * inv
            t = (qv @ e2) * inv
        hit = (np.abs(det) > 1e-14) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < best)
        best[hit] = t[hit]
        grad[hit] = ((1 - u - v)[:, None] * g[0] + u[:, None] * g[1] + v[:, None] * g[2])[hit]
    h, w = cam.height, cam.width
    return np.isfinite(best).reshape(h, w), grad.reshape(h, w, 3)


@gl
def test_iso_surfaces_are_the_marching_tetrahedra_of_the_cells_lit_by_the_grid_gradients():
    from core.volume.gradients import grid_gradients

    grid = make_grid((8, 7, 9), (0.25, 0.28, 0.2), (-0.9, -0.85, -0.8), gaussians)
    value = 0.45
    vol = grid.to_tets()
    tris, grads = _marching_tetrahedra(vol, grid_gradients(grid).astype(np.float64), value)
    r = RptintRenderer(grid, brick_cells=2)
    for cam, path in ((Camera.orbit(30, 20, size=72), "brick"), (Camera.orbit(210, -35, size=72, fov=45), "brick"),
                      (Camera.orbit(30, 20, size=72), "fan"), (Camera.orbit(210, -35, size=72, fov=45), "tets")):
        r.ortho_dvr = r.perspective_dvr = path
        img, t = r.render(cam, constant_tf(), mode="iso", iso=[(value, (1.0, 1.0, 1.0, 1.0))],
                          light=(0.0, 1.0, 0.0, 1.0))
        assert t["path"] == ("perspective" if path == "tets" else path)
        hit, g = _ray_cast_triangles(cam, tris, grads)
        assert hit.sum() > 300
        drawn = img[..., 3] > 0.5
        assert (drawn == hit)[interior(hit, 1) | ~ndimage.binary_dilation(hit)].all()
        o, d = cam.pixel_rays()
        with np.errstate(invalid="ignore"):  # no hit: g = 0
            n = g / np.linalg.norm(g, axis=-1, keepdims=True)
        expect = np.abs(np.einsum("hwc,hwc->hw", n, d))  # diffuse head light, two-sided
        inner = interior(hit, 2)
        assert np.abs(img[..., 0] - expect)[inner].max() < 5e-3
    try:
        r.unit_cells = 2  # the brick path's units: one brick each
        for path in ("brick", "fan"):
            r.ortho_dvr = path
            _, t = r.render(Camera.orbit(30, 20, size=72), constant_tf(), mode="iso",
                            iso=[(value, (1.0, 1.0, 1.0, 1.0))])
            assert t["path"] == path and t["cells_drawn"] < 7 * 6 * 8  # bricks without the iso-value left out
    finally:
        r.release()


@gl
def test_dvr_plus_iso_matches_iptint_given_the_grid_gradients():
    from core.render.ptint import PtintRenderer
    from core.volume.gradients import grid_gradients

    grid = make_grid((6, 6, 7), (0.32, 0.3, 0.27), (-0.8, -0.75, -0.8), gaussians).normalized()
    vol = grid.to_tets()
    iso = [(0.35, (1.0, 0.85, 0.4, 0.8)), (0.7, (0.3, 0.6, 1.0, 0.5))]
    tf = TransferFunction.preset("hapt")
    p = PtintRenderer(vol)
    try:
        p.set_scalars(vol.normalized_scalars, gradients=grid_gradients(grid))
        r = RptintRenderer(grid)
        for cam in (Camera.orbit(50, 25, size=64), Camera.orbit(300, -20, size=64, fov=50)):
            ref, _ = p.render(cam, tf, variant="iptint", iso=iso, sort="exact")
            assert ref[..., 3].max() > 0.5
            for path in ("brick", "tets" if cam.is_perspective else "fan"):
                r.ortho_dvr = r.perspective_dvr = path
                img, _ = r.render(cam, tf, mode="dvr+iso", iso=iso)
                assert np.abs(img - ref).max() < 3e-3, path
        r.release()
    finally:
        p.release()


# ------------------------------------------------------------------ data paths
@gl
def test_memory_bricks_render_what_the_resident_texture_renders():
    grid = make_grid((20, 18, 22), (0.1,) * 3, (-1.0, -0.9, -1.05), gaussians)
    tf = TransferFunction.preset("hapt")
    cams = (Camera.orbit(30, 20, size=64), Camera.orbit(200, -30, size=64, fov=45))
    r = RptintRenderer(grid, scalar_format="float32")
    # the psi table, the transfer function, the index patterns, a 64^2 target and 6 KB of texture
    fixed = RptintRenderer.fixed_bytes(64 * 64)
    small = RptintRenderer(grid, scalar_format="float32", max_image_pixels=64 * 64,
                           budget_bytes=fixed + 6000, brick_cells=4)
    try:
        assert r.resident and not small.resident and len(small.bricks) > 2
        for cam in cams:
            a, _ = r.render(cam, tf)
            b, t = small.render(cam, tf)
            # every memory brick written once (the one still in the texture from the last frame not again)
            assert len(small.bricks) - 1 <= t["uploads"] <= len(small.bricks)
            assert small.gpu_bytes <= small.budget_bytes
            assert np.abs(a - b).max() < 1e-5
    finally:
        r.release()
        small.release()


@gl
def test_transparent_bricks_are_not_drawn():
    grid = make_grid((17, 17, 17), (0.125,) * 3, (-1.0,) * 3, gaussians)
    rgba = TransferFunction.preset("hapt").rgba.copy()
    rgba[:128, 3] = 0.0  # transparent below half the range
    tf = TransferFunction(rgba)
    cam = Camera.orbit(30, 20, size=64)
    r = RptintRenderer(grid, brick_cells=4)
    r.unit_cells = 4  # the brick path's units: one brick each (the default unit holds the whole grid)
    try:
        a, ta = r.render(cam, tf)
        b, tb = r.render(cam, tf, discard=False)
        assert tb["cells_drawn"] == 16 ** 3 and ta["cells_drawn"] < tb["cells_drawn"] // 2
        assert np.abs(a - b).max() < 1e-6
    finally:
        r.release()


@gl
@pytest.mark.parametrize("values,bpv", [(lambda x: np.round(x * 200), 1), (lambda x: np.round(x * 3000) - 700, 2),
                                        (lambda x: x * 3.7 - 1.1, 4)])
def test_scalar_types_are_stored_exactly(values, bpv):
    rng = np.random.default_rng(9)
    raw = values(rng.random(6 * 5 * 7))
    grid = RegularVolume(dims=(6, 5, 7), spacing=(0.3, 0.35, 0.25), origin=(-0.8, -0.7, -0.75), scalars=raw)
    tf = TransferFunction.preset("hapt")
    cam = Camera.orbit(30, 20, size=48)
    # the linearly filtered tables: the unfiltered TF's nearest sample may flip by one fine step
    # when a scalar moves by a rounding error (the stored values are what this test checks)
    images = []
    for fmt in ("auto", "float32"):
        r = RptintRenderer(grid, scalar_format=fmt, fine_tables=False)
        try:
            images.append(r.render(cam, tf))
        finally:
            r.release()
    (img, t), (ref, _) = images
    assert t["bytes_per_voxel"] == 4 * bpv  # the brick path's corner texture: 4 points a texel
    assert np.abs(img - ref).max() < 2e-5


@gl
def test_time_series_on_one_grid():
    grid = make_grid((7, 6, 8), (0.3,) * 3, (-0.9, -0.75, -1.05), gaussians)
    steps = [grid.scalars, grid.scalars[::-1].copy() * 1.5]
    series = TimeSeries(mesh=grid, scalars=steps)
    tf = TransferFunction.preset("hapt")
    cam = Camera.orbit(30, 20, size=48)
    images, timings = render_rptint(series, cam, tf)
    assert len(images) == 2
    for i in range(2):
        alone, _ = render_rptint(series.frame(i), cam, tf)
        assert np.abs(images[i] - alone).max() < 1e-6
    assert np.abs(images[0] - images[1]).max() > 0.05


@gl
def test_camera_inside_the_grid_is_refused_by_the_tetrahedra_path_unless_clipped_away():
    """The perspective tetrahedra path (``perspective_dvr='tets'``, every mode) projects the cells
    in front of the eye only; the brick path handles the eye inside (test_rptint_cast.py)."""
    grid = make_grid((6, 6, 6), (0.4,) * 3, (-1.0,) * 3, gaussians)
    tf = TransferFunction.preset("hapt")
    from core.volume.camera import look_at, perspective

    cam = Camera(look_at((0.1, 0.2, 0.3), (0.0, 0.0, -1.0)), perspective(60, 1, 0.05, 10), 32, 32)
    r = RptintRenderer(grid)
    r.perspective_dvr = "tets"
    try:
        with pytest.raises(RptintError, match="inside the grid"):
            r.render(cam, tf)
        with pytest.raises(RptintError, match="inside the grid"):
            r.render(cam, tf, mode="iso", iso=[(0.5, (1.0, 0.5, 0.2, 1.0))])
        img, t = r.render(cam, tf, clip_box=((0, 0, 0), (1, 1, 0.4)))  # z <= -0.2, ahead
        assert img[..., 3].max() > 0.1 and t["cells_drawn"] < 125
        img, _ = r.render(cam, tf, clip_plane=((0, 0, 1), -0.2))
        assert img[..., 3].max() > 0.1
    finally:
        r.release()


@gl
def test_inputs_that_are_not_regular_grids_are_refused_by_name():
    vol = make_grid((3, 3, 3), (0.5,) * 3, (0,) * 3, gaussians).to_tets()
    with pytest.raises(RptintError, match="regular grids"):
        RptintRenderer(vol)
    grid = make_grid((3, 3, 3), (0.5,) * 3, (0,) * 3, gaussians)
    r = RptintRenderer(grid)
    try:
        cam = Camera.orbit(size=16)
        with pytest.raises(RptintError, match="clip_box"):
            r.render(cam, constant_tf(), clip_box=(0, 1))
        with pytest.raises(RptintError, match="non-zero normal"):
            r.render(cam, constant_tf(), clip_plane=((0, 0, 0), 1.0))
        with pytest.raises(RptintError, match="iso-value"):
            r.render(cam, constant_tf(), mode="iso")
    finally:
        r.release()


# ------------------------------------------------------------------ command line
def _cli(*args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "core.volume", "render", *args], capture_output=True,
                          text=True, cwd=str(ROOT), env=env, timeout=600)


@gl
def test_command_line_renders_a_grid_without_tetrahedra(tmp_path):
    path = tmp_path / "g.vti"
    grid = make_grid((9, 8, 10), (0.2,) * 3, (-0.8, -0.7, -0.9), gaussians)
    xml = (f'<?xml version="1.0"?><VTKFile type="ImageData" version="0.1" byte_order="LittleEndian">'
           f'<ImageData WholeExtent="0 8 0 7 0 9" Origin="-0.8 -0.7 -0.9" Spacing="0.2 0.2 0.2">'
           f'<Piece Extent="0 8 0 7 0 9"><PointData Scalars="f"><DataArray type="Float32" Name="f" '
           f'format="ascii">{" ".join(f"{v:.7g}" for v in grid.scalars)}</DataArray></PointData>'
           f'</Piece></ImageData></VTKFile>')
    path.write_text(xml)
    npy = tmp_path / "g.npy"
    res = _cli(str(path), "--algorithm", "rptint", "--size", "40", "--npy", str(npy), "--frames", "2",
               "--rotate", "30", "--clip-box", "0,0,0,1,1,0.8")
    assert res.returncode == 0, res.stderr
    line = json.loads(res.stdout.strip().splitlines()[-1])
    assert line["algorithm"] == "rptint" and line["frames"] == 2 and line["bytes_per_voxel"] == 16  # float32, 4 a texel
    assert line["cells_drawn"] < 8 * 7 * 9
    img = np.load(npy)
    ref, _ = render_rptint(grid.normalized(), Camera.orbit(30, 20, size=40), TransferFunction.preset("hapt"),
                           clip_box=((0, 0, 0), (1, 1, 0.8)))
    assert np.abs(img - ref).max() < 1e-4  # the file holds 7 significant digits
    bad = _cli(str(ROOT / "sample_data" / "spx.vtk"), "--algorithm", "rptint", "--size", "16")
    assert bad.returncode == 2 and "spx.vtk" in bad.stderr and "regular grids" in bad.stderr
    bad = _cli(str(path), "--algorithm", "rptint", "--clip-box", "0,0,1")
    assert bad.returncode == 2 and "--clip-box" in bad.stderr


def _write_formats(tmp_path, grid):
    """The grid in every regular format the readers take: (path, load options) each."""
    nx, ny, nz = grid.dims
    (ox, oy, oz), (hx, hy, hz) = grid.origin, grid.spacing
    values = grid.scalars.astype("<f4")
    text = " ".join(f"{v:.9g}" for v in values)
    vti = tmp_path / "g.vti"
    vti.write_text(f'<?xml version="1.0"?><VTKFile type="ImageData" version="0.1" byte_order="LittleEndian">'
                   f'<ImageData WholeExtent="0 {nx - 1} 0 {ny - 1} 0 {nz - 1}" Origin="{ox} {oy} {oz}" '
                   f'Spacing="{hx} {hy} {hz}"><Piece Extent="0 {nx - 1} 0 {ny - 1} 0 {nz - 1}">'
                   f'<PointData Scalars="f"><DataArray type="Float32" Name="f" format="ascii">{text}'
                   f'</DataArray></PointData></Piece></ImageData></VTKFile>')
    legacy = tmp_path / "g.vtk"
    legacy.write_text(f"# vtk DataFile Version 3.0\ngrid\nASCII\nDATASET STRUCTURED_POINTS\n"
                      f"DIMENSIONS {nx} {ny} {nz}\nORIGIN {ox} {oy} {oz}\nSPACING {hx} {hy} {hz}\n"
                      f"POINT_DATA {values.size}\nSCALARS f float 1\nLOOKUP_TABLE default\n{text}\n")
    raw = tmp_path / "g.raw"
    raw.write_bytes(values.tobytes())
    nrrd = tmp_path / "g.nrrd"
    nrrd.write_bytes(f"NRRD0004\ntype: float\ndimension: 3\nsizes: {nx} {ny} {nz}\nspace dimension: 3\n"
                     f"space directions: ({hx},0,0) (0,{hy},0) (0,0,{hz})\nspace origin: ({ox},{oy},{oz})\n"
                     f"endian: little\nencoding: raw\n\n".encode() + values.tobytes())
    return [(vti, {}), (legacy, {}), (nrrd, {}),
            (raw, {"dims": f"{nx},{ny},{nz}", "dtype": "float32", "endian": "little",
                   "spacing": f"{hx},{hy},{hz}", "origin": f"{ox},{oy},{oz}"})]


@gl
def test_every_regular_reader_feeds_rptint_the_same_grid(tmp_path):
    from core.volume.io import load_volume

    grid = make_grid((7, 5, 6), (0.3, 0.45, 0.25), (-0.9, -0.9, -0.6), gaussians)
    cam = Camera.orbit(30, 20, size=40)
    tf = TransferFunction.preset("hapt")
    expect, _ = render_rptint(grid.normalized(), cam, tf)
    for path, options in _write_formats(tmp_path, grid):
        vol = load_volume(path, **options)
        assert isinstance(vol, RegularVolume), path
        img, _ = render_rptint(vol.normalized(), cam, tf)
        assert np.abs(img - expect).max() < 1e-5, path


def test_reading_a_grid_for_rptint_builds_no_tetrahedra(monkeypatch):
    """The grid path: the CLI hands rptint the RegularVolume as read; to_tets is never called."""
    from core.volume import cli_render

    cli_render._load_plugins()
    assert "rptint" in cli_render.GRID_RENDERERS
    import argparse

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    cli_render.register(sub)
    called = []
    monkeypatch.setattr(RegularVolume, "to_tets", lambda self, **k: called.append(1))
    seen = {}
    monkeypatch.setitem(cli_render.RENDERERS, "rptint",
                        lambda vol, cam, tf, args: (seen.setdefault("v", vol), np.zeros((2, 2, 4)))[1])
    args = parser.parse_args(["render", str(ROOT / "sample_data" / "neghip.nhdr"), "--algorithm", "rptint",
                              "--size", "2"])
    assert args.func(args) == 0
    assert isinstance(seen["v"], RegularVolume) and not called
