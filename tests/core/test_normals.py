"""Vertex normals of the SAMPLE frames (thesis 4.1, Figure 4.2: the heightmap's w axis) and the
region frames of the propagation (thesis 4.1, "Propagating Mesh Processing")."""
import numpy as np
import pytest

from core.sample.frames import vertex_frames, vertex_normals
from core.sample.propagate import region_normals, transport_frames, vertex_vector_areas


def _cube(diagonals):
    """Unit cube [0, 1]^3, each face split by the diagonal chosen per face (0 or 1), outward."""
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = []
    for (a, b, c, d), k in zip(quads, diagonals):
        faces += [(a, b, c), (a, c, d)] if k == 0 else [(a, b, d), (b, c, d)]
    faces = np.array(faces)
    # orient outward: the face normal points away from the cube centre
    t = corners[faces]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    flip = np.einsum("ij,ij->i", n, t.mean(axis=1) - 0.5) < 0
    faces[flip] = faces[flip][:, ::-1]
    return corners, faces


def _brute_area_normals(v, f):
    out = np.zeros_like(v)
    for tri in f:
        n = np.cross(v[tri[1]] - v[tri[0]], v[tri[2]] - v[tri[0]])
        for i in tri:
            out[i] += n
    return out / np.linalg.norm(out, axis=1, keepdims=True)


@pytest.mark.parametrize("diagonals", [(0,) * 6, (1,) * 6, (0, 1, 1, 0, 1, 0)])
def test_angle_weighted_cube_corners_are_the_diagonals(diagonals):
    # every cube face meets a corner in 90 degrees, however it is split: the angle-weighted normal
    # is the corner's diagonal direction for every triangulation (analytic)
    v, f = _cube(diagonals)
    n = vertex_normals(v, f)
    expected = (v - 0.5) / np.linalg.norm(v - 0.5, axis=1, keepdims=True)
    assert np.abs(n - expected).max() < 1e-12
    # the area-weighted variant stays available and follows the brute-force sum of face normals
    area = vertex_normals(v, f, weighting="area")
    assert np.abs(area - _brute_area_normals(v, f)).max() < 1e-12
    if diagonals == (0, 1, 1, 0, 1, 0):  # corners with one and two triangles of a face: tilted
        assert np.degrees(np.arccos(np.clip(np.sum(area * expected, 1), -1, 1))).max() > 5


def test_angle_weighted_normal_ignores_the_split_of_a_wedge():
    # a vertex on a crease between two planes; one wedge split into 1 or into 9 thin triangles of
    # uneven angles: the normal is normalize(theta_1 n_1 + theta_2 n_2) either way
    rng = np.random.default_rng(0)
    n1 = np.array([0.0, -np.sin(0.4), np.cos(0.4)])
    n2 = np.array([0.0, np.sin(0.4), np.cos(0.4)])
    edge = np.array([1.0, 0.0, 0.0])
    d1 = np.cross(n1, edge)  # in plane 1, pointing away from the crease
    d2 = np.cross(edge, n2)
    for splits in (1, 9):
        cuts = np.sort(rng.uniform(0, np.pi, splits - 1))
        a1 = np.r_[0.0, cuts, np.pi]  # wedge 1: half plane, angles 0..pi
        ring1 = [np.cos(a) * edge + np.sin(a) * d1 for a in a1]
        a2 = np.array([np.pi, np.pi / 2, 0.0])
        ring2 = [np.cos(a) * edge + np.sin(a) * d2 for a in a2]
        v = np.array([[0.0, 0.0, 0.0]] + ring1 + ring2)
        m = len(ring1)
        f = [(0, i + 1, i + 2) for i in range(m - 1)] + [(0, m + 1 + i, m + 2 + i) for i in range(2)]
        f = np.array(f)
        t = v[f]
        fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        ref = np.where(np.arange(len(f))[:, None] < m - 1, n1, n2)
        f[np.einsum("ij,ij->i", fn, ref) < 0] = f[np.einsum("ij,ij->i", fn, ref) < 0][:, ::-1]
        got = vertex_normals(v, f)[0]
        expected = np.pi * n1 + np.pi * n2
        assert np.abs(got - expected / np.linalg.norm(expected)).max() < 1e-12, splits


def test_normals_bad_input_and_degenerate_faces():
    v, f = _cube((0,) * 6)
    with pytest.raises(ValueError, match="weighting"):
        vertex_normals(v, f, weighting="mean")
    # a degenerate face (repeated corner) and an isolated vertex change nothing / get a unit normal
    v2 = np.vstack([v, [[5.0, 5.0, 5.0]]])
    f2 = np.vstack([f, [[0, 0, 1]]])
    n = vertex_normals(v2, f2)
    assert np.abs(n[:8] - vertex_normals(v, f)).max() < 1e-12
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    nf, u, w, _ = vertex_frames(v, f, normal_weighting="area")
    assert np.abs(nf - vertex_normals(v, f, weighting="area")).max() < 1e-12


def test_transport_frames_keeps_tangent_spins():
    rng = np.random.default_rng(1)
    q, _ = np.linalg.qr(rng.normal(size=(20, 3, 3)))
    axes = np.transpose(q, (0, 2, 1)).copy()
    axes[:, 1] = np.cross(axes[:, 2], axes[:, 0])  # right-handed rows u, v, w
    tilt = axes[:, 2] + 0.8 * rng.normal(size=(20, 3))
    new = tilt / np.linalg.norm(tilt, axis=1, keepdims=True)
    new[np.einsum("ij,ij->i", new, axes[:, 2]) <= 0] *= -1
    beta = rng.uniform(0, 2 * np.pi, 20)
    cb, sb = np.cos(beta)[:, None], np.sin(beta)[:, None]
    spun = axes.copy()
    spun[:, 0] = cb * axes[:, 0] + sb * axes[:, 1]
    spun[:, 1] = -sb * axes[:, 0] + cb * axes[:, 1]
    a, b = transport_frames(axes, new), transport_frames(spun, new)
    assert np.abs(a[:, 2] - new).max() < 1e-12
    assert np.abs(np.einsum("tij,tkj->tik", a, a) - np.eye(3)).max() < 1e-12
    assert np.abs(np.linalg.det(a) - 1).max() < 1e-12
    # the transported spun frame is the transported frame spun by the same beta about the new w
    assert np.abs(b[:, 0] - (cb * a[:, 0] + sb * a[:, 1])).max() < 1e-12
    # minimal rotation: u moves within the plane of w and the new normal (no extra twist) --
    # the rotation axis w x n is left in place
    k = np.cross(axes[:, 2], new)
    k /= np.linalg.norm(k, axis=1, keepdims=True)
    kin = np.einsum("tij,tj->ti", axes, k)  # k in the old frame coordinates
    kout = np.einsum("tij,tj->ti", a, k)
    assert np.abs(kin - kout).max() < 1e-12
    # a normal opposite to w (or missing) leaves the frame unchanged
    keep = transport_frames(axes[:2], np.stack([-axes[0, 2], [np.nan] * 3]))
    assert np.abs(keep - axes[:2]).max() < 1e-12


def test_region_normal_is_the_vector_area():
    # a spherical cap: the vector area of a spherical cap of half-angle c about z is
    # pi sin^2(c) z (its border circle's area), whatever the triangulation
    from scipy.spatial import ConvexHull
    rng = np.random.default_rng(2)
    p = rng.normal(size=(3000, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    f = ConvexHull(p).simplices
    t = p[f]
    out = np.einsum("ij,ij->i", np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), t.mean(1)) < 0
    f[out] = f[out][:, ::-1]
    va = vertex_vector_areas(p, f)
    assert np.abs(va.sum(axis=0)).max() < 1e-9  # a closed surface has zero vector area
    cap = np.flatnonzero(p[:, 2] > np.cos(0.6))
    n = region_normals(va, cap, np.zeros(len(cap), np.int64), 1)[0]
    assert np.degrees(np.arccos(n[2])) < 1.0
    s = va[cap].sum(axis=0)
    assert abs(s[2] / (np.pi * np.sin(0.6) ** 2) - 1) < 0.03
