"""Visibility ordering (thesis 3.4 "Cells Sorting"): MPVONC against brute-force checks.

* Every pair of face-adjacent tetrahedra: the one behind is found independently by testing which
  tetrahedron contains a point just beyond the shared face's centroid along the eye ray.
* Non-convex U: every pair of tetrahedra met one after the other along sampled rays (brute-force
  ray/tet clipping, no adjacency) must be drawn back to front, across the cavity too.
"""
import numpy as np
import pytest

from core.volume.camera import Camera
from core.volume.visibility import centroid_order, mpvonc_order
from ref_meshes import random_convex, ray_tet_intervals, u_shape, volume


def contains(vol, tets, pts, eps=1e-12):
    p = vol.positions.astype(np.float64)[vol.tets[tets]]  # (K, 4, 3)
    e = np.transpose(p[:, 1:] - p[:, :1], (0, 2, 1))
    lam = np.linalg.solve(e, (pts - p[:, 0])[..., None])[..., 0]
    lam = np.concatenate([1 - lam.sum(1, keepdims=True), lam], axis=1)
    return (lam >= -eps).all(axis=1)


def brute_pair_violations(vol, cam, order):
    """Count adjacent pairs drawn front first (independent of the renderer's face normals)."""
    pos = np.empty(vol.n_tets, dtype=np.int64)
    pos[order] = np.arange(vol.n_tets)
    adj = vol.face_adjacency
    t, i = np.nonzero(adj >= 0)
    u = adj[t, i]
    keep = t < u
    t, i, u = t[keep], i[keep], u[keep]
    p = vol.positions.astype(np.float64)
    face = np.array([[j for j in range(4) if j != k] for k in range(4)])
    pc = p[vol.tets[t[:, None], face[i]]].mean(axis=1)
    d = pc - cam.eye if cam.is_perspective else np.broadcast_to(cam.view_direction, pc.shape)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    beyond = pc + 1e-7 * d
    u_behind = contains(vol, u, beyond, eps=1e-9)
    t_behind = contains(vol, t, beyond, eps=1e-9)
    decided = u_behind ^ t_behind  # edge-on faces decide nothing
    b = np.where(u_behind, u, t)[decided]
    f = np.where(u_behind, t, u)[decided]
    return int(np.count_nonzero(pos[b] > pos[f])), int(decided.sum())


CAMERAS = [
    Camera.orbit(30, 20, size=32),
    Camera.orbit(-110, 55, size=32),
    Camera.orbit(30, 20, fov=50, size=32, distance=2.5),
    Camera.orbit(200, -35, fov=70, size=32, distance=2.2),
]


@pytest.mark.parametrize("cam", CAMERAS, ids=["ortho", "ortho2", "persp", "persp-near"])
def test_convex_random_mesh_all_adjacent_pairs(cam):
    vol = volume(*random_convex(600, seed=3))
    order, cycles = mpvonc_order(vol, cam)
    assert sorted(order.tolist()) == list(range(vol.n_tets))
    assert cycles == 0
    bad, checked = brute_pair_violations(vol, cam, order)
    assert checked > 0.9 * (vol.face_adjacency >= 0).sum() / 2
    assert bad == 0
    bad_centroid, _ = brute_pair_violations(vol, cam, centroid_order(vol, cam))
    assert bad_centroid > 0  # the approximate sort does get slivers wrong


def test_centroid_order_is_by_depth():
    vol = volume(*random_convex(200, seed=1))
    for cam in CAMERAS:
        o = centroid_order(vol, cam)
        c = vol.centroids.astype(np.float64)
        dep = np.linalg.norm(c - cam.eye, axis=1) if cam.is_perspective else c @ cam.view_direction
        assert np.all(np.diff(dep[o]) <= 1e-6)


def along_ray_violations(vol, cam, order, n=24):
    """Pairs of tets consecutive along sampled rays that are drawn front first."""
    pos = np.empty(vol.n_tets, dtype=np.int64)
    pos[order] = np.arange(vol.n_tets)
    origins, dirs = cam.pixel_rays()
    sel = np.linspace(0, cam.width * cam.height - 1, n * n).astype(int)
    o, d = origins.reshape(-1, 3)[sel], dirs.reshape(-1, 3)[sel]
    lo, hi = ray_tet_intervals(vol, o, d)
    bad = pairs = 0
    for r in range(len(sel)):
        hit = np.flatnonzero(hi[r] - lo[r] > 1e-6)
        if hit.size < 2:
            continue
        seq = hit[np.argsort(lo[r, hit])]  # near to far
        pairs += seq.size - 1
        bad += int(np.count_nonzero(pos[seq[1:]] > pos[seq[:-1]]))
    return bad, pairs


@pytest.mark.parametrize("cam", [Camera.orbit(90, 25, size=48), Camera.orbit(75, 30, fov=45, size=48, distance=3.0),
                                 Camera.orbit(-100, 15, size=48)], ids=["ortho", "persp", "ortho-back"])
def test_non_convex_u_shape(cam):
    pts, tets = u_shape(9)
    # shear the grid so the Kuhn tets are skewed: centroid sorting then misorders neighbours
    pts = pts @ np.array([[1, 0, 0], [0.6, 1, 0], [0, 0.9, 1]]).T
    vol = volume(pts, tets)
    order, cycles = mpvonc_order(vol, cam)
    assert cycles == 0
    bad, _ = brute_pair_violations(vol, cam, order)
    assert bad == 0
    bad_c, _ = brute_pair_violations(vol, cam, centroid_order(vol, cam))
    assert bad_c > 0
    # across the cavity: the far leg is drawn before the near leg
    bad_ray, pairs = along_ray_violations(vol, cam, order)
    assert pairs > 100
    assert bad_ray == 0


def test_cycles_are_reported(monkeypatch):
    """A cycle planted in the MPVO graph is detected, counted, warned about and ordered by
    centroid depth; every constraint outside it still holds."""
    import core.volume.visibility as vis

    vol = volume(*random_convex(300, seed=7))
    cam = Camera.orbit(10, 10, size=16)
    b, f = vis.behind_edges(vol, cam)
    # plant a 3-cycle a -> x -> y -> a along existing edges: a behind x, x behind y, close y -> a
    e = int(np.flatnonzero(np.isin(f, b))[0])
    a, x = int(b[e]), int(f[e])
    nxt = np.flatnonzero(b == x)
    y = int(f[nxt[0]])
    planted = (np.append(b, y), np.append(f, a))
    monkeypatch.setattr(vis, "behind_edges", lambda v, c: planted)
    with pytest.warns(UserWarning, match="visibility cycles"):
        order, cycles = vis.mpvonc_order(vol, cam)
    assert cycles >= 3
    assert np.array_equal(np.sort(order), np.arange(vol.n_tets))
    pos = np.empty(vol.n_tets, dtype=np.int64)
    pos[order] = np.arange(vol.n_tets)
    from scipy.sparse import csgraph, csr_matrix
    g = csr_matrix((np.ones(len(planted[0])), planted), shape=(vol.n_tets,) * 2)
    _, comp = csgraph.connected_components(g, directed=True, connection="strong")
    outside = comp[planted[0]] != comp[planted[1]]
    assert np.all(pos[planted[0][outside]] < pos[planted[1][outside]])
