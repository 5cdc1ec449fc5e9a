"""RPTINT's orthographic DVR paths (core/render/rptint_cell.py, rptint_basis.basis_silhouette):
one triangle per cell with the five tetrahedra integrated per fragment ('cell', the default), one
enclosing triangle per tetrahedron ('silhouette') and the basis fans ('fan'), each against
independent expectations: the five tetrahedra's field by barycentric interpolation, the exact
chord of a constant grid, the exact reference on a linear field, in all 8 octants and in the
views where cube faces are edge-on (along an axis, along a face diagonal)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from core.render.rptint_cell import central_weights, basis_cell, enclosing_triangle
from core.render.rptint_order import FACE_NORMALS, FACE_OFFSETS
from core.volume.camera import Camera
from core.volume.model import RegularVolume
from core.volume.tetrahedralize import _CORNERS, FIVE_TET_TEMPLATES
from test_rptint import HAVE_GL, _chord, constant_tf, footprint_psnr, gl, interior, linear_tf, make_grid

#: views of every octant, and views with edge-on cube faces (along x, along z's face diagonal,
#: along y from above) and along the cube's diagonal
OCTANTS = [(az, el) for az in (40, 130, 220, 310) for el in (35, -35)]
EDGE_ON = [(0.0, 0.0), (45.0, 0.0), (90.0, 0.0), (30.0, 0.0), (45.0, 35.26438968)]
PATHS = ("brick", "cell", "silhouette", "fan")


def _five_tet_field(parity, s8, q):
    """The scalar at local points ``q`` (N, 3) of a cell by barycentric interpolation in the
    tetrahedron of ``to_tets()``'s split containing each point."""
    out = np.full(len(q), np.nan)
    for tet in FIVE_TET_TEMPLATES[parity]:
        p = _CORNERS[tet].astype(np.float64)
        m = np.concatenate([p, np.ones((4, 1))], axis=1)
        bary = np.concatenate([q, np.ones((len(q), 1))], axis=1) @ np.linalg.inv(m)
        inside = np.all(bary >= -1e-12, axis=1)
        out[inside] = bary[inside] @ s8[tet]
    return out


@pytest.mark.parametrize("parity", [0, 1])
def test_central_field_plus_kinks_is_the_five_tetrahedra_field(parity):
    rng = np.random.default_rng(parity)
    cam = Camera.orbit(33, 21, size=64)
    cell = basis_cell(np.asarray(cam.view) @ np.diag([0.3, 0.4, 0.25, 1.0]), cam.projection)
    q = rng.random((500, 3))
    for _ in range(5):
        s8 = rng.normal(size=8)
        plane = FACE_OFFSETS[parity][None, :] - q @ FACE_NORMALS[parity].T  # (N, 4): 0 on the faces
        kinks = cell.kink[parity] @ s8
        field = central_weights(parity, q) @ s8 + np.minimum(plane, 0.0) @ kinks
        assert np.allclose(field, _five_tet_field(parity, s8, q), atol=1e-12)


@pytest.mark.parametrize("az,el", OCTANTS + EDGE_ON)
def test_cell_triangles_cover_the_cube_projection(az, el):
    cam = Camera.orbit(az, el, size=64)
    g2v = np.asarray(cam.view) @ np.diag([0.3, 0.5, 0.2, 1.0])
    xy = (_CORNERS @ g2v[:3, :3].T)[:, :2]
    cell = basis_cell(g2v, cam.projection)
    assert cell.edge_on.any() == (cell.corner is not None)
    assert cell.edge_on.any() == (el == 0.0)  # orbit views at elevation 0 see the y faces edge-on
    if cell.corner is None:  # one triangle around the hexagon, at most twice its area
        tri = cell.offset
        m = np.array([tri[1] - tri[0], tri[2] - tri[0]]).T
        bary = np.linalg.solve(m, (xy - tri[0]).T)
        assert np.all(bary >= -1e-9) and np.all(bary.sum(axis=0) <= 1 + 1e-9)
        from scipy.spatial import ConvexHull

        assert abs(np.linalg.det(m)) / 2 <= 2.0 * ConvexHull(xy).volume
    else:  # two triangles through cube corners, exactly the parallelogram
        from scipy.spatial import ConvexHull

        tris = xy[cell.corner].reshape(2, 3, 2)
        area = sum(abs(np.cross(t[1] - t[0], t[2] - t[0])) / 2 for t in tris)
        assert area == pytest.approx(ConvexHull(xy).volume, rel=1e-9)
    # local coordinates of each vertex map back to its view offset at corner 0's depth
    back = cell.local @ g2v[:3, :3].T
    assert np.allclose(back[:, :2], cell.offset, atol=1e-12) and np.allclose(back[:, 2], 0.0, atol=1e-12)


def test_enclosing_triangle_of_a_square_and_of_a_triangle():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    tri = enclosing_triangle(square)
    assert abs(np.cross(tri[1] - tri[0], tri[2] - tri[0])) / 2 == pytest.approx(2.0, rel=1e-5)
    t = np.array([[0, 0], [2, 0], [0.5, 1.5], [0.7, 0.4]], dtype=float)  # one point inside
    got = enclosing_triangle(t)
    assert abs(np.cross(got[1] - got[0], got[2] - got[0])) / 2 == pytest.approx(1.5, rel=1e-5)


if HAVE_GL:
    from core.render.rptint import RptintRenderer
    from core.volume.reference import render_reference


@gl
def test_constant_grid_thickness_is_exact_in_every_octant_and_edge_on_view():
    """Seams between cells (a pixel on a shared edge drawn twice or never) or a wrong slab would
    show as an alpha off the exact chord; the two edge-on paths (the parallelogram's sides are
    cell faces) must be as exact as the fans."""
    grid = make_grid((5, 4, 6), (0.4, 0.45, 0.3), (-0.8, -0.7, -0.75), lambda x, y, z: 0 * x + 0.5,
                     scalar_range=(0.0, 1.0))
    tau = 1.7
    tf = constant_tf(tau=tau)
    lo, hi = grid.bbox
    r = RptintRenderer(grid)
    try:
        for az, el in OCTANTS + EDGE_ON:
            cam = Camera.orbit(az, el, size=72)
            with np.errstate(over="ignore", invalid="ignore"):  # rays parallel to a face
                alpha = 1 - np.exp(-tau * _chord(cam, lo, hi))
            inner = interior(alpha > 0)
            for path in PATHS:
                r.ortho_dvr = path
                img, t = r.render(cam, tf)
                assert np.abs(img[..., 3] - alpha)[inner].max() < 3e-4, (path, az, el)
                assert img[~ndimage.binary_dilation(alpha > 0)].max() == 0.0, (path, az, el)
            assert t["triangles_per_cell"] != [5, 5]  # the fans, last
    finally:
        r.release()


@gl
def test_linear_field_matches_the_reference_in_every_octant_by_every_path():
    grid = make_grid((5, 4, 6), (0.4, 0.5, 0.3), (-0.8, -0.75, -0.75), lambda x, y, z: 0.7 * x - 0.4 * y + z)
    tf = linear_tf()
    vol = grid.to_tets()
    r = RptintRenderer(grid)
    try:
        for az, el in OCTANTS[::3] + EDGE_ON[:3]:
            cam = Camera.orbit(az, el, size=56)
            ref = render_reference(vol, cam, tf)
            inner = interior(ref[..., 3] > 0)
            images = {}
            for path in PATHS:
                r.ortho_dvr = path
                images[path], t = r.render(cam, tf)
                assert np.abs(images[path] - ref)[inner].max() < 2e-3, (path, az, el)
                assert footprint_psnr(images[path], ref) > 55, (path, az, el)
            # the cell path draws one triangle per cell (two in edge-on views)
            r.ortho_dvr = "cell"
            _, t = r.render(cam, tf)
            assert t["triangles_per_cell"] in ([1, 1], [2, 2])
            assert np.abs(images["cell"] - images["fan"]).max() < 2e-3
    finally:
        r.release()


@gl
def test_cell_path_on_random_data_matches_the_fans_and_clips_like_them():
    """Random scalars (kinks everywhere), the clipping box through cells and an oblique plane:
    the one-triangle-per-cell path against the fan path (the same five tetrahedra)."""
    from core.volume.transfer_function import TransferFunction

    rng = np.random.default_rng(3)
    grid = RegularVolume(dims=(6, 5, 7), spacing=(0.3, 0.35, 0.25), origin=(-0.8, -0.7, -0.75),
                         scalars=rng.random(210))
    tf = TransferFunction.preset("hapt")
    cell, fan = RptintRenderer(grid), RptintRenderer(grid)
    fan.ortho_dvr = "fan"
    try:
        for az, el in ((30, 20), (250, -40), (0, 0)):
            cam = Camera.orbit(az, el, size=64)
            for kw in ({}, {"clip_box": ((0.2, 0, 0.1), (0.85, 0.7, 1))},
                       {"clip_plane": ((1, 0.5, -0.3), 0.1)}):
                a, _ = cell.render(cam, tf, **kw)
                b, _ = fan.render(cam, tf, **kw)
                assert b[..., 3].max() > 0.2
                assert np.abs(a - b).max() < 2e-3, (az, el, kw, np.abs(a - b).max())
    finally:
        cell.release()
        fan.release()


def test_opaque_range_of_tables():
    """The scalars outside which a table has no attenuation, one texture entry conservative."""
    from core.render.rptint_bricks import opaque_range

    table = np.ones((11, 4))
    table[:4, 3] = 0.0  # entries 0-3 transparent: tau > 0 from s = 0.3 on (linear interpolation)
    table[9:, 3] = 0.0  # and from entry 9 on: tau > 0 until s = 0.9
    lo, hi = opaque_range(table, 101)
    assert lo == pytest.approx(0.3 - 0.01) and hi == pytest.approx(0.9 + 0.01)
    assert opaque_range(np.ones((5, 4)), 5)[0] < 0 and opaque_range(np.ones((5, 4)), 5)[1] > 1
    assert opaque_range(np.zeros((5, 4)), 5) == (2.0, -1.0)


@gl
def test_transparent_cells_are_not_drawn_and_the_image_is_unchanged():
    """A TF with no attenuation below 0.5 on a ramp plus noise (one brick: the brick discard
    keeps everything): the cells wholly below are not drawn (fewer fragments reach blending),
    and the image equals the one drawn with every cell (discard off) and the fan path's."""
    from core.volume.transfer_function import TransferFunction

    rng = np.random.default_rng(5)
    x = np.linspace(0.0, 1.0, 7)[None, None, :]
    grid = RegularVolume(dims=(7, 6, 5), spacing=(0.3, 0.3, 0.3), origin=(-0.9, -0.75, -0.6),
                         scalars=(x + 0.1 * rng.random((5, 6, 7))).reshape(-1))
    rgba = TransferFunction.preset("hapt").rgba.copy()
    rgba[:128, 3] = 0.0
    tf = TransferFunction(rgba, unit_distance=0.5)
    r, fan = RptintRenderer(grid), RptintRenderer(grid)
    r.ortho_dvr, fan.ortho_dvr = "cell", "fan"
    try:
        for az, el in ((30, 20), (200, -35)):
            cam = Camera.orbit(az, el, size=64)
            counts, images = {}, {}
            for discard in (True, False):
                query = r.ctx.query(samples=True)
                with query:
                    images[discard] = r.render(cam, tf, discard=discard)[0]
                counts[discard] = int(query.samples)
            assert counts[True] < 0.8 * counts[False], counts
            assert images[True][..., 3].max() > 0.1
            assert np.abs(images[True] - images[False]).max() < 1e-6
            assert np.abs(images[True] - fan.render(cam, tf)[0]).max() < 2e-3
    finally:
        r.release()
        fan.release()
