"""RPTINT's brick casting (core/render/rptint_cast.py, the default DVR path) against independent
expectations: the five tetrahedra's field by barycentric interpolation, the corner texture's
layout, the units' order against the grid's face-by-face visibility relation (transitive, with
units left out), and images against the exact reference (edge-on views, partial units, memory
bricks, the camera inside the grid) and the cell path. The paths' shared image tests (octants,
perspective, clipping, thickness, iso-surfaces against marching tetrahedra and IPTINT) are in
test_rptint.py and test_rptint_cell.py."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path

from core.render.rptint_bricks import draw_plan, memory_bricks
from core.render.rptint_cast import (GATHER, choose_unit, corner_blocks, frame_uniforms, parity_tables, pool_visible,
                                     unit_layout, unit_sequence)
from core.render.rptint_order import Observer
from core.volume.camera import Camera, look_at, perspective
from core.volume.model import RegularVolume
from core.volume.transfer_function import TransferFunction
from test_rptint import HAVE_GL, footprint_psnr, gaussians, gl, interior, linear_tf, make_grid
from test_rptint_cell import EDGE_ON, OCTANTS, _five_tet_field


@pytest.mark.parametrize("parity", [0, 1])
def test_parity_tables_give_the_five_tetrahedra_field(parity):
    """What the fragment computes per cell: f_c(q) = h + g . q plus a kink per central face."""
    t = parity_tables()
    rng = np.random.default_rng(10 + parity)
    q = rng.random((400, 3))
    for _ in range(5):
        s8 = rng.normal(size=8)
        central, tips = s8[GATHER[parity]], s8[GATHER[1 - parity]]
        gh = t["field"][parity] @ central
        kink = t["kink"][parity] @ central - tips
        plane = t["offset"][parity][None, :] - q @ t["sigma"][parity].T
        field = gh[3] + q @ gh[:3] + np.minimum(plane, 0.0) @ kink
        assert np.allclose(field, _five_tet_field(parity, s8, q), atol=1e-12)


def test_corner_blocks_hold_each_cells_corners():
    rng = np.random.default_rng(3)
    p = rng.integers(0, 255, size=(4, 5, 6)).astype(np.uint8)
    b = corner_blocks(p)
    assert b.shape == (4, 4, 5, 4) and b.dtype == np.uint8
    for k, j, i in [(0, 0, 0), (2, 3, 4), (3, 1, 2)]:
        assert b[k, j, i].tolist() == [p[k, j, i], p[k, j, i + 1], p[k, j + 1, i], p[k, j + 1, i + 1]]


def _cell_relation(cells, observer):
    """Edges (behind, front) between face-adjacent cells (flat index x fastest) of a grid of
    ``cells`` (nx, ny, nz): the front one is on the observer's side of their shared face."""
    nx, ny, nz = cells
    idx = np.arange(nx * ny * nz).reshape(nz, ny, nx)
    behind, front = [], []
    for a in range(3):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[2 - a] = slice(0, -1)
        hi[2 - a] = slice(1, None)
        low, high = idx[tuple(lo)].ravel(), idx[tuple(hi)].ravel()
        plane = np.arange(cells[a])[1:]  # the shared faces' coordinates along a
        coord = np.broadcast_to(plane.reshape([-1 if k == 2 - a else 1 for k in range(3)]),
                                idx[tuple(hi)].shape).ravel()
        if observer.perspective:
            high_front = observer.eye[a] > coord
        else:
            high_front = np.full(len(low), observer.toward[a] > 0)
        behind += [np.where(high_front, low, high)]
        front += [np.where(high_front, high, low)]
    return np.concatenate(behind), np.concatenate(front)


def _observers():
    out = [Observer(toward=np.array([sx * 0.31, sy * 0.72, sz * 0.55])) for sx in (1, -1) for sy in (1, -1)
           for sz in (1, -1)]
    for eye in ([-3.3, 4.4, 2.6], [15.6, -2.5, 9.1], [6.2, 4.6, -5.5], [4.3, 3.7, 2.4], [10.6, 8.4, 6.5]):
        out.append(Observer(toward=np.zeros(3), eye=np.asarray(eye)))  # (the last two inside)
    return out


def test_units_are_drawn_in_a_visibility_order_with_units_left_out():
    """Cells of one unit are integrated front to back by the fragment; across units, no drawn
    unit may come before one that the cells' relation (closed transitively, through units left
    out) puts behind it. Units of 2 bricks of 2 cells, partial units at the clipped ends."""
    dims = (13, 11, 9)  # 12 x 10 x 8 cells
    cells = np.array(dims) - 1
    b, unit = 2, 4
    rng = np.random.default_rng(6)
    nb = tuple(-(-int(n) // b) for n in cells[::-1])
    for observer in _observers():
        behind, front = _cell_relation(tuple(cells), observer)
        n = int(np.prod(cells))
        graph = coo_matrix((np.ones(len(behind)), (behind, front)), shape=(n, n)).tocsr()
        reach = np.isfinite(shortest_path(graph, directed=True, unweighted=True))
        for visible, clo, chi in ((np.ones(nb, dtype=bool), (0, 0, 0), cells),
                                  (rng.random(nb) < 0.55, (1, 0, 3), (11, 9, 8))):
            bricks = memory_bricks(dims, 1, 1 << 30, 2048, b) if clo[0] else memory_bricks(dims, 1, 700, 2048, b)
            plan = draw_plan(bricks, pool_visible(visible, unit // b), np.array(clo), np.array(chi), observer, unit)
            order = np.full(n, -1)
            k = 0
            for _, boxes in plan:
                for box in boxes:
                    for lo, hi in unit_sequence(box, unit_layout(box, observer, unit), unit):
                        assert all(0 < h - l <= unit for l, h in zip(lo, hi))
                        z, y, x = np.meshgrid(*[np.arange(lo[a], hi[a]) for a in (2, 1, 0)], indexing="ij")
                        flat = (x + cells[0] * (y + cells[1] * z)).ravel()
                        assert (order[flat] == -1).all()  # each cell in one unit only
                        order[flat] = k
                        k += 1
            drawn = np.flatnonzero(order >= 0)
            assert 0 < len(drawn)
            i, j = np.nonzero(reach[np.ix_(drawn, drawn)])  # drawn[i] is behind drawn[j]
            wrong = order[drawn[i]] > order[drawn[j]]
            assert not wrong.any(), (observer, int(wrong.sum()))


def test_frame_rays_reach_the_pixel_centres_through_the_near_plane():
    """The fragment's ray origin (on the near plane) projects onto its pixel centre; in
    perspective the ray comes from the eye; D is per unit view length."""
    g2v = np.asarray(Camera.orbit(30, 20, size=64).view) @ np.diag([0.3, 0.5, 0.2, 1.0])
    for proj, persp in ((Camera.orbit(30, 20, size=64).projection, False), (perspective(50, 1.25, 0.3, 9.0), True)):
        w, h = 80, 64
        f = frame_uniforms(g2v, proj, w, h, persp)
        for px in ((0.5, 0.5), (40.5, 21.5), (79.5, 63.5)):
            o = f["near_index"] @ np.array([px[0], px[1], 1.0])
            clip = np.asarray(proj) @ g2v @ np.append(o, 1.0)
            ndc = clip[:3] / clip[3]
            assert np.allclose((ndc[:2] + 1) / 2 * [w, h], px, atol=1e-9)
            assert abs(ndc[2] + 1) < 1e-9  # on the near plane
            if persp:
                d = (o - f["eye_index"]) / np.linalg.norm(f["near_view"] @ np.array([px[0], px[1], 1.0]))
                assert abs(np.linalg.norm(g2v[:3, :3] @ d) - 1) < 1e-9
        if not persp:
            assert abs(np.linalg.norm(g2v[:3, :3] @ f["ray_direction"]) - 1) < 1e-9


if HAVE_GL:
    from core.render.rptint import RptintError, RptintRenderer, render_rptint
    from core.volume.reference import render_reference


@gl
def test_brick_path_matches_the_reference_and_the_cell_path_with_partial_units():
    """Random scalars (kinks in every cell), anisotropic spacing, octants and edge-on views; units
    of 1, 2 and 4 bricks of 2 cells (partial units at the grid's ends): the same image."""
    rng = np.random.default_rng(12)
    grid = RegularVolume(dims=(8, 7, 9), spacing=(0.25, 0.3, 0.2), origin=(-0.9, -0.9, -0.8),
                         scalars=rng.random(8 * 7 * 9))
    tf = linear_tf()
    vol = grid.to_tets()
    r = RptintRenderer(grid, brick_cells=2)
    try:
        for az, el in OCTANTS[::2] + EDGE_ON:
            cam = Camera.orbit(az, el, size=64)
            ref = render_reference(vol, cam, tf)
            r.ortho_dvr = "cell"
            cell, _ = r.render(cam, tf)
            r.ortho_dvr = "brick"
            for unit in (2, 4, 8):
                r.unit_cells = unit
                img, t = r.render(cam, tf)
                assert t["path"] == "brick" and t["cells_drawn"] == 7 * 6 * 8
                assert footprint_psnr(img, ref) > 55, (az, el, unit)
                assert np.abs(img - ref)[interior(ref[..., 3] > 0)].max() < 2e-3, (az, el, unit)
                assert np.abs(img - cell).max() < 1e-3, (az, el, unit)  # (nearest TF entries)
    finally:
        r.release()


@gl
def test_perspective_camera_inside_the_grid_is_handled_by_the_brick_path():
    """The reference integrates from the near plane on, the eye inside; the tetrahedra path
    still refuses it."""
    grid = make_grid((9, 8, 10), (0.25, 0.28, 0.22), (-1.0, -1.0, -1.0), gaussians).normalized()
    tf = linear_tf()
    vol = grid.to_tets()
    for eye, target in (((0.1, 0.2, 0.3), (0.0, 0.0, -1.0)), ((-0.6, 0.5, -0.7), (0.8, -0.3, 0.9))):
        cam = Camera(look_at(eye, target), perspective(70, 1.0, 0.05, 10.0), 64, 64)
        img, _ = render_rptint(grid, cam, tf)
        ref = render_reference(vol, cam, tf)
        assert ref[..., 3].mean() > 0.05
        assert footprint_psnr(img, ref) > 50
        assert np.abs(img - ref).max() < 5e-3
    r = RptintRenderer(grid)
    try:
        iso = [(0.5, (1.0, 0.7, 0.2, 1.0))]
        dvr_iso, t = r.render(cam, tf, mode="dvr+iso", iso=iso)  # the iso modes too
        iso_only, _ = r.render(cam, tf, mode="iso", iso=iso)
        assert t["path"] == "brick" and iso_only[..., 3].max() > 0.5 and np.abs(dvr_iso - img).max() > 0.05
        r.perspective_dvr = "tets"
        with pytest.raises(RptintError, match="inside the grid"):
            r.render(cam, tf)
    finally:
        r.release()


@gl
def test_transparent_cells_are_skipped_without_changing_the_image():
    """Units left out (bricks the TF makes transparent) and cells skipped inside the units drawn
    (their 8 scalars outside the TF's attenuation range): the image is the one with every cell,
    and the unit follows the visible bricks (:func:`choose_unit`)."""
    grid = make_grid((17, 15, 16), (0.125,) * 3, (-1.0,) * 3, gaussians)
    rgba = TransferFunction.preset("hapt").rgba.copy()
    rgba[:110, 3] = 0.0
    tf = TransferFunction(rgba)
    r = RptintRenderer(grid, brick_cells=4)
    try:
        for unit in (4, 16):  # at most one brick a unit, or up to the whole grid in one
            r.unit_cells = unit
            for cam in (Camera.orbit(30, 20, size=64), Camera.orbit(200, -40, size=64, fov=45)):
                a, ta = r.render(cam, tf)
                b, tb = r.render(cam, tf, discard=False)
                assert tb["cells_drawn"] == 16 * 14 * 15 and ta["cells_drawn"] < tb["cells_drawn"]
                assert tb["unit_cells"] == unit and ta["unit_cells"] == 4
                # (the entry scalar after a skipped cell comes from the next cell's own field: equal
                # but for rounding, which may move a nearest TF entry by one)
                assert np.abs(a - b).max() < 1e-4
    finally:
        r.release()


def test_unit_size_follows_the_visible_bricks():
    """Every brick visible: the largest unit; a few scattered bricks: one brick a unit."""
    full = np.ones((8, 8, 8), dtype=bool)
    assert choose_unit(full, 8, 32, (0, 0, 0), (64, 64, 64)) == 32
    sparse = np.zeros((8, 8, 8), dtype=bool)
    sparse[1, 2, 3] = sparse[6, 5, 1] = sparse[3, 7, 7] = True
    assert choose_unit(sparse, 8, 32, (0, 0, 0), (64, 64, 64)) == 8
    assert choose_unit(full, 8, 20, (0, 0, 0), (64, 64, 64)) == 16  # whole bricks up to the most
    assert choose_unit(full, 8, 4, (0, 0, 0), (64, 64, 64)) == 8  # at least one brick


@gl
def test_brick_path_reports_its_texture_bytes_per_voxel():
    grid = make_grid((6, 5, 7), (0.3, 0.35, 0.25), (-0.8, -0.7, -0.75), gaussians).normalized()
    r = RptintRenderer(grid)
    try:
        _, t = r.render(Camera.orbit(30, 20, size=32), TransferFunction.preset("hapt"))
        assert t["bytes_per_voxel"] == 16 and r.bytes_per_voxel == 4  # float32: 4 corners a texel
        assert r.gpu_bytes >= 5 * 4 * 6 * 16 and "scalar_texture" not in r._allocated
        r.ortho_dvr = "cell"
        _, t = r.render(Camera.orbit(30, 20, size=32), TransferFunction.preset("hapt"))
        assert t["bytes_per_voxel"] == 4 and "corner_texture" not in r._allocated
    finally:
        r.release()
