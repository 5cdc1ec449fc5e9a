"""Cameras where users put them (issue 16): every renderer against the exact reference over the
pixels the reference covers, from far away to inside the volume, perspective FOV 20-120 and
orthographic, on a tetrahedralized curvilinear grid, a non-convex mesh and the blunt fin; the
near-plane split (core/render/near_clip.py) against convex hulls and ray clipping; iso-surfaces
against the analytic plane of a linear field; the camera's near plane against unprojection; a
fine CT-like grid seen nearly edge-on (the bright pixels next to projected vertices) against the
reference."""
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from core.gpu import GLContextError
from core.render.near_clip import expanded_order, split_near
from core.volume.camera import Camera
from core.volume.model import CurvilinearVolume, TetVolume
from core.volume.reference import render_reference
from core.volume.transfer_function import TransferFunction
from ref_meshes import ray_tet_intervals, u_shape

try:
    from core.gpu import get_context

    get_context()
    GL = None
except GLContextError as exc:  # pragma: no cover
    GL = str(exc)

needs_gl = pytest.mark.skipif(GL is not None, reason=f"no headless GL: {GL}")

#: far (outside), mesh past the view, vertices behind the eye, close up, inside
DISTANCES = (6.0, 2.5, 1.2, 0.9, 0.3)


def warped_grid(n=(9, 8, 7)):
    """A PLOT3D-like curvilinear grid (bent and sheared), normalised to [-1, 1], 5 tets per cell."""
    i, j, k = (np.linspace(-1, 1, m) for m in n)
    K, J, I = np.meshgrid(k, j, i, indexing="ij")
    x = I + 0.15 * np.sin(2.0 * J)
    y = J + 0.1 * I * K
    z = K * (0.7 + 0.2 * I)
    pos = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    s = np.sin(1.5 * x) * np.cos(y) + 0.5 * z
    return CurvilinearVolume(n, pos, s.ravel()).to_tets().normalized()


def notched():
    """The non-convex U of ref_meshes with a smooth scalar, normalised."""
    p, t = u_shape(9)
    s = np.cos(2.0 * p[:, 0]) + p[:, 1]
    return TetVolume.from_arrays(p, t, s).normalized()


def smooth_tf():
    """Colour and attenuation linear in s: partial pre-integration is exact for it, so what
    remains against the reference is the renderers' own precision (and the cameras)."""
    s = np.arange(256) / 255.0
    rgba = np.empty((256, 4), np.float32)
    rgba[:, 0], rgba[:, 1], rgba[:, 2] = 1.0 - s, 0.3 + 0.4 * s, s
    rgba[:, 3] = 1.0 - np.exp(-(0.4 + 1.6 * s) * 0.5)
    return TransferFunction(rgba, unit_distance=0.5)


def footprint_psnr(img, ref):
    m = ref[..., 3] > 0
    mse = float(np.mean((img[m] - ref[m]) ** 2))
    return np.inf if mse == 0 else 10 * np.log10(1.0 / mse)


@pytest.fixture(scope="module")
def renderers():
    if GL is not None:
        pytest.skip(GL)
    from core.render.hapt import HaptRenderer
    from core.render.ptint import PtintRenderer

    made = {}

    def get(vol):
        if id(vol) not in made:
            made[id(vol)] = (vol, HaptRenderer(vol), PtintRenderer(vol))
        return made[id(vol)][1:]

    yield get
    for _, h, p in made.values():
        h.release()
        p.release()


MESHES = {"grid": warped_grid(), "notched": notched()}


def _dvr_images(renderers, vol, cam, tf):
    h, p = renderers(vol)
    return {
        "hapt": h.render(cam, tf)[0],
        "hapt-average": h.render(cam, tf, integration="average")[0],
        "ptint": p.render(cam, tf)[0],
        "pt": p.render(cam, tf, variant="pt")[0],
    }


@needs_gl
@pytest.mark.parametrize("mesh", list(MESHES))
@pytest.mark.parametrize("fov", [20.0, 40.0, 70.0, 120.0])
def test_distance_sweep_every_renderer_against_reference(renderers, mesh, fov):
    vol, tf = MESHES[mesh], smooth_tf()
    for dist in DISTANCES:
        cam = Camera.orbit(35, 25, fov=fov, distance=dist, size=48)
        stats = {}
        ref = render_reference(vol, cam, tf, stats=stats)
        assert stats["lost"] == 0
        assert np.isfinite(ref).all()
        assert (ref[..., 3] > 0).sum() > 10, (mesh, fov, dist)  # the volume is in view
        for name, img in _dvr_images(renderers, vol, cam, tf).items():
            assert np.isfinite(img).all(), (name, mesh, fov, dist)
            psnr = footprint_psnr(img, ref)
            # (PT averaging is not exact even for a linear TF, mean colour x mean attenuation:
            # it lands at 56 dB here, partial pre-integration at 63 dB and more)
            assert psnr >= 50.0, (name, mesh, fov, dist, psnr)


@needs_gl
@pytest.mark.parametrize("mesh", list(MESHES))
def test_orthographic_near_plane_inside_the_volume(renderers, mesh):
    """An orthographic camera whose near plane cuts the volume (a Blender ortho camera with its
    clip start inside the data): the part beyond the plane, as the reference integrates it."""
    vol, tf = MESHES[mesh], smooth_tf()
    base = Camera.orbit(-40, 30, size=48)
    for near in (2.0, 3.4, 4.5):  # the data spans about 3.2 .. 6.4 along the view
        proj = base.projection.copy()
        far = 9.0
        proj[2, 2], proj[2, 3] = -2.0 / (far - near), -(far + near) / (far - near)
        cam = Camera(base.view, proj, 48, 48)
        ref = render_reference(vol, cam, tf)
        assert (ref[..., 3] > 0).sum() > 100
        for name, img in _dvr_images(renderers, vol, cam, tf).items():
            assert np.isfinite(img).all(), (name, near)
            assert footprint_psnr(img, ref) >= 50.0, (name, near)


@needs_gl
def test_bluntfin_close_and_inside_no_nan(renderers):
    """The issue's case on real data: the blunt fin (tetrahedralized PLOT3D grid) at FOV 40, the
    mesh past the view (the NaN wedges of Mesa's clipper with noperspective attributes), vertices
    behind the eye and the eye inside."""
    from pathlib import Path

    from core.volume.io import load_tet_volume

    root = Path(__file__).resolve().parents[2] / "sample_data"
    with pytest.warns(UserWarning, match="trailing bytes"):
        vol = load_tet_volume(root / "bluntfinxyz.bin", q=root / "bluntfinq.bin").normalized()
    tf = TransferFunction.preset("hapt")
    iso = [(0.5 * sum(vol.scalar_range), (1.0, 1.0, 1.0, 0.5))]
    h, p = renderers(vol)
    for dist in (2.5, 1.2, 0.9, 0.3):
        cam = Camera.orbit(30, 20, fov=40, distance=dist, size=24)
        ref = render_reference(vol, cam, tf)
        for name, img in (("hapt", h.render(cam, tf)[0]), ("ptint", p.render(cam, tf)[0])):
            assert np.isfinite(img).all(), (name, dist)
            assert footprint_psnr(img, ref) >= 50.0, (name, dist)
        for img in (h.render(cam, tf, mode="dvr+iso", iso=iso)[0], h.render(cam, tf, mode="iso", iso=iso)[0],
                    p.render(cam, tf, variant="iptint", iso=iso)[0]):
            assert np.isfinite(img).all(), dist


def _plane_coverage(vol, cam, value):
    """Pixels whose ray meets the iso-plane x = value inside the mesh beyond the near plane, and
    those surely off it (one pixel of margin), by brute-force ray clipping."""
    o, d = cam.pixel_rays()
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    ts = cam.ray_start(o, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (value - o[:, 0]) / d[:, 0]
    hit_pt = o + t[:, None] * d
    lo, hi = ray_tet_intervals(vol, hit_pt, d)  # the hit point inside some tet <=> 0 in [lo, hi]
    inside = ((lo <= 1e-9) & (hi >= -1e-9)).any(axis=1) & (t > ts)
    return inside.reshape(cam.height, cam.width)


@needs_gl
@pytest.mark.parametrize("dist", [2.5, 0.9, 0.3])
def test_iso_surfaces_of_a_linear_field_close_and_inside(renderers, dist):
    """Iso-surfaces alone (HAPT marching tetrahedra, IPTINT per fragment) and HAPT's DVR + ISO with
    a transparent TF: an opaque surface x = 0.1 of the field s = x covers exactly the pixels whose
    ray meets that plane inside the mesh beyond the near plane."""
    from scipy import ndimage

    base = warped_grid((7, 7, 7))
    vol = base.with_scalars(base.positions[:, 0].astype(np.float32), (-1.0, 1.0))
    clear = TransferFunction(np.zeros((256, 4), np.float32))
    h, p = renderers(vol)
    cam = Camera.orbit(60, 15, fov=70, distance=dist, size=48)
    cov = _plane_coverage(vol, cam, 0.1)
    assert cov.sum() > 100
    sure_in = ndimage.binary_erosion(cov, iterations=1)
    sure_out = ~ndimage.binary_dilation(cov, iterations=1)
    iso = [(0.1, (0.9, 0.6, 0.2, 1.0))]
    images = {"hapt iso": h.render(cam, clear, mode="iso", iso=iso)[0],
              "hapt dvr+iso": h.render(cam, clear, mode="dvr+iso", iso=iso)[0],
              "iptint": p.render(cam, clear, variant="iptint", iso=iso, iso_only=True)[0]}
    for name, img in images.items():
        assert np.isfinite(img).all(), name
        a = img[..., 3]
        assert np.abs(a[sure_in] - 1.0).max() < 1e-4, (name, dist)
        assert np.abs(a[sure_out]).max(initial=0.0) < 1e-6, (name, dist)


# ---------------------------------------------------------------------------- near plane
@pytest.mark.parametrize("fov", [None, 60.0])
def test_near_split_pieces_fill_the_visible_part_in_order(fov):
    vol = warped_grid((6, 5, 5))
    if fov:
        cam = Camera.orbit(20, 10, fov=fov, distance=0.35, size=16)
    else:
        base = Camera.orbit(20, 10, size=16)
        proj = base.projection.copy()
        near, far = 4.8, 9.0  # cuts the grid
        proj[2, 2], proj[2, 3] = -2.0 / (far - near), -(far + near) / (far - near)
        cam = Camera(base.view, proj, 16, 16)
    split = split_near(vol.positions, vol.tets, cam)
    assert split is not None and split.cut.any() and split.hidden.any()
    p = vol.positions.astype(np.float64)
    h = cam.near_distances(p)[vol.tets]
    assert np.array_equal(split.hidden, (h < 0).all(axis=1))
    assert np.array_equal(split.cut, (h < 0).any(axis=1) & ~(h < 0).all(axis=1))
    pieces = split.interpolate(vol.positions, vol.tets)  # float64 (the GPU gets float32)
    assert np.abs(split.piece_positions(vol.positions, vol.tets) - pieces).max() < 1e-6
    assert (cam.near_distances(pieces.reshape(-1, 3)) >= -1e-12).all()
    six_v = np.abs(np.einsum("sj,sj->s", np.cross(pieces[:, 1] - pieces[:, 0], pieces[:, 2] - pieces[:, 0]),
                             pieces[:, 3] - pieces[:, 0]))
    for cell in np.flatnonzero(split.cut):
        mine = split.parent == cell
        # the visible part: the convex hull of the visible corners and the cut points
        corners = p[vol.tets[cell]]
        hc = h[cell]
        pts = [corners[i] for i in range(4) if hc[i] >= 0]
        pts += [corners[i] + hc[i] / (hc[i] - hc[j]) * (corners[j] - corners[i])
                for i in range(4) for j in range(4) if hc[i] >= 0 > hc[j]]
        assert six_v[mine].sum() / 6 == pytest.approx(ConvexHull(np.array(pts)).volume, rel=1e-9, abs=1e-12)
    # pieces of one cell are drawn back to front: along random rays from the eye, a piece drawn
    # earlier is never in front of one drawn later
    rng = np.random.default_rng(3)
    ids = expanded_order(np.arange(vol.n_tets), split)
    assert len(ids) == vol.n_tets - split.hidden.sum() - split.cut.sum() + len(split.parent)
    rank = np.empty(len(split.parent), np.int64)
    rank[ids[ids >= vol.n_tets] - vol.n_tets] = np.arange((ids >= vol.n_tets).sum())
    piece_vol = TetVolume(positions=pieces.reshape(-1, 3).astype(np.float32),
                          tets=np.arange(4 * len(pieces), dtype=np.int32).reshape(-1, 4),
                          scalars=np.zeros(4 * len(pieces), np.float32), scalar_range=(0.0, 1.0))
    targets = rng.uniform(-1, 1, (400, 3))
    if fov:
        o = np.broadcast_to(cam.eye, targets.shape)
    else:
        o = targets - 10 * cam.view_direction
    d = targets - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    lo, hi = ray_tet_intervals(piece_vol, o, d)
    crossed = (hi - lo > 1e-6) & (lo >= 0)  # ahead of the eye
    for r in range(len(o)):
        hit = np.flatnonzero(crossed[r])
        for a in hit:
            for b in hit:
                if split.parent[a] == split.parent[b] and rank[a] < rank[b]:
                    assert lo[r, a] >= hi[r, b] - 1e-9  # a (drawn first) lies behind b


def test_near_split_shares_cut_points_bit_for_bit():
    vol = warped_grid((6, 5, 5))
    cam = Camera.orbit(20, 10, fov=60, distance=0.35, size=16)
    split = split_near(vol.positions, vol.tets, cam)
    pieces = split.piece_positions(vol.positions, vol.tets)
    # every piece vertex is a mesh vertex or a cut point of a mesh edge; cells sharing an edge
    # produce the same float32 point for it
    pts = pieces.reshape(-1, 3)
    uniq = np.unique(pts, axis=0)
    h = cam.near_distances(vol.positions.astype(np.float64))
    edges = set()
    for t in vol.tets[split.cut]:
        for i in range(4):
            for j in range(4):
                if h[t[i]] >= 0 > h[t[j]]:
                    edges.add((t[i], t[j]))
    visible_vertices = {tuple(vol.positions[v]) for t in vol.tets[split.cut] for v in t if h[v] >= 0}
    assert len(uniq) == len(edges) + len(visible_vertices)


def test_no_split_when_the_near_plane_cuts_nothing():
    vol = warped_grid((5, 5, 5))
    for cam in (Camera.orbit(10, 20, size=8), Camera.orbit(10, 20, fov=40, size=8)):
        assert split_near(vol.positions, vol.tets, cam) is None
        order = np.arange(vol.n_tets)[::-1]
        assert np.array_equal(expanded_order(order, None), order)


def test_camera_near_plane_ray_start_and_no_far_plane():
    for cam in (Camera.orbit(30, 20, fov=40, distance=2.5, size=9), Camera.orbit(30, 20, fov=90, distance=0.3, size=9),
                Camera.orbit(-50, 10, size=9)):
        o, d = cam.pixel_rays()
        p = o + cam.ray_start(o, d)[..., None] * d
        ndc, _ = cam.project(p.reshape(-1, 3))
        np.testing.assert_allclose(ndc[:, 2], -1.0, atol=1e-9)  # on the near plane
        np.testing.assert_allclose(cam.near_distances(p.reshape(-1, 3)), 0.0, atol=1e-9)
        assert cam.near_distances(cam.eye[None])[0] <= 0.0  # the eye is not on the visible side
        far = Camera(cam.view, cam.without_far_plane(), 9, 9)
        assert far.near == pytest.approx(cam.near)
        deep = cam.eye + 1e4 * cam.view_direction
        z, _ = far.project(np.array([deep, cam.eye + cam.near * 1.5 * cam.view_direction]))
        assert -1.0 < z[0, 2] < 1.0 and -1.0 < z[1, 2] < 1.0
        z, _ = cam.project(deep[None])
        assert z[0, 2] > 1.0  # the camera's own far plane would have cut it


@needs_gl
def test_fine_ct_like_grid_seen_nearly_edge_on_has_no_bright_pixels(renderers):
    """A 24^3 regular grid of 8-bit blobs (a small CT), 5 tets per cell, at about 1.3 cells per
    pixel, from the default view (azimuth 30, elevation 20): the faces of normal (1, 1, -1) of the
    5-tet split are 0.07 degrees from edge-on, so many projected vertices lie within 1/500 px of
    the line of two others. Before the near-collinear rule and the exact lone vertex
    (core/render/classification.py), HAPT and PTINT folded those fans under the rasteriser's
    snapping: pixels up to 11/255 brighter than the reference, footprint PSNR 56 dB."""
    from core.volume.model import RegularVolume

    n = 24
    rng = np.random.default_rng(0)
    x = np.linspace(-1, 1, n)
    Z, Y, X = np.meshgrid(x, x, x, indexing="ij")
    vals = np.zeros_like(X)
    for _ in range(6):
        c, r = rng.uniform(-0.6, 0.6, 3), rng.uniform(0.2, 0.5)
        vals += np.exp(-((X - c[0]) ** 2 + (Y - c[1]) ** 2 + (Z - c[2]) ** 2) / r ** 2)
    vals = np.round(vals / vals.max() * 255)
    vol = RegularVolume((n, n, n), (2 / (n - 1),) * 3, (-1, -1, -1), vals.ravel()).to_tets().normalized()
    tf = TransferFunction.preset("hapt")
    cam = Camera.orbit(30, 20, size=32)
    ref = render_reference(vol, cam, tf)
    h, p = renderers(vol)
    for name, img in (("hapt", h.render(cam, tf)[0]), ("ptint", p.render(cam, tf)[0])):
        diff = (img - ref)[ref[..., 3] > 0] * 255
        assert diff.max() < 2.0, (name, diff.max())  # was 11.3
        assert footprint_psnr(img, ref) > 64.0, name  # was 56.4; now 67.4


def test_near_collinear_projections_are_classified_on_the_line():
    """A vertex 1/1000 px off the line of two others: without the pixel rule it is class 1 or 2
    (a sliver fan triangle the rasteriser can fold), with it class 3, the thick vertex exactly
    the lone vertex (lone_is_back tells which end of the segment it is)."""
    from core.render.classification import classify, thick_vertex

    half = (32.0, 32.0)  # a 64 x 64 image: 1 px = 1/32 NDC
    off = 1e-3 / 32
    ndc = np.array([[[-0.5, -0.5], [0.5, -0.5], [0.0, -0.5 + off], [0.1, 0.6]],
                    [[-0.5, -0.5], [0.5, -0.5], [0.0, -0.5 - off], [0.1, 0.6]]])
    _, cls, _ = classify(ndc)
    assert set(cls.tolist()) <= {1, 2} and len(set(cls.tolist())) == 2
    _, cls, perm = classify(ndc, half_viewport=half)
    assert cls.tolist() == [3, 3] and perm[:, 0].tolist() == [2, 2]
    view = np.concatenate([ndc, np.array([[-2.0, -2.4, -2.6, -2.0]] * 2)[..., None]], axis=2)
    t = thick_vertex(view, np.ones((2, 4)), ndc, np.zeros((2, 4)), half_viewport=half, extra=view)
    np.testing.assert_allclose(t["x_ndc"], ndc[:, 2], atol=1e-12)
    # the lone vertex (z = -2.6) is the back end; the front point lies on the edge 0-1 above it
    assert t["lone_is_back"].tolist() == [True, True]
    np.testing.assert_allclose(t["back"], view[:, 2], atol=1e-12)
    # a needle (a thin wall cell of the blunt fin at 512 x 512, pixel coordinates): the triangle
    # (0, 2, 3) is 0.0074 px high, but vertex 1's Radon weight moves the thick vertex by 1.5 px:
    # it stays class 2 (as an exact classification says)
    px = np.array([[[402.097, 195.589], [363.741, 203.253], [363.616, 203.089], [401.972, 195.606]]])
    needle = (px + 0.5) / 256.0 - 1.0
    assert classify(needle, half_viewport=(256.0, 256.0))[1].tolist() == classify(needle)[1].tolist() == [2]


@needs_gl
def test_near_pieces_through_every_hapt_data_path():
    """The near-plane pieces through the resident records (the default), the streamed chunks and
    the 'ssbo' vertex fetch (resident and streamed): the same image, and again after the
    resident buffers grew for a camera that cuts more cells."""
    from core.render.hapt import HaptRenderer

    vol, tf = MESHES["grid"], smooth_tf()
    cams = [Camera.orbit(35, 25, fov=70, distance=d, size=40) for d in (0.9, 0.3, 0.05)]
    paths = [HaptRenderer(vol), HaptRenderer(vol, resident=False, chunk_cells=700),
             HaptRenderer(vol, fetch="ssbo"), HaptRenderer(vol, fetch="ssbo", resident=False, chunk_cells=500)]
    try:
        for cam in cams:
            imgs = [r.render(cam, tf) for r in paths]
            assert imgs[0][1]["near_cut_cells"] > 0 or cam is cams[0]
            for img, t in imgs[1:]:
                np.testing.assert_allclose(img, imgs[0][0], atol=1e-6)
                assert t["cells_drawn"] == imgs[0][1]["cells_drawn"]
            assert imgs[1][1]["chunks"] > 1
    finally:
        for r in paths:
            r.release()
