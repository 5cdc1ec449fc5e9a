"""SAMPLE dual space (thesis 4.1): planted copies, real meshes, messy input, storage, CLI."""
import json
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from core.sample.dual_space import (DEFAULT_THRESHOLD_FRACTION, BuildCancelled, DualSpace,
                                    StaleDualSpaceError)
from core.sample.mesh import MeshError, clean_mesh, load_mesh

sys.path.insert(0, os.path.dirname(__file__))
from sample_synthetic import planted_surface  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MESHES = str((Path(__file__).resolve().parents[2].parent / "shared" / "data") / "meshes")


def _bumpy_sphere():
    """A generated stand-in for ../shared's bumpy.off (tests run with nothing beside the repo):
    an icosphere (2,562 vertices, 5,120 faces) with 12 radial bumps at the icosahedron corners."""
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=4)
    v = np.asarray(s.vertices, np.float64)
    corners = trimesh.creation.icosahedron().vertices
    corners = corners / np.linalg.norm(corners, axis=1, keepdims=True)
    bump = np.exp(-np.linalg.norm(v[:, None] - corners[None], axis=2) ** 2 / 0.02).sum(axis=1)
    return v * (1 + 0.1 * bump)[:, None], np.asarray(s.faces, np.int64)


@pytest.fixture(scope="module")
def planted():
    surface = planted_surface(copies=6, distractors=6, seed=1)
    return surface, DualSpace.build(surface.vertices, surface.faces)


def test_planted_copies_find_each_other(planted):
    """Query each copy's centre vertex: the vertices under the default threshold lie on copies
    (precision) and every copy is hit (recall), both >= 0.95."""
    s, space = planted
    assert space.vertices.shape == s.vertices.shape
    assert np.array_equal(space.vertex_map, np.arange(len(s.vertices)))  # clean input: identity
    xy = s.vertices[:, :2]
    centres = np.vstack([s.centres, s.distractor_centres])[:, :2]
    dist = np.hypot(xy[:, None, 0] - centres[None, :, 0], xy[:, None, 1] - centres[None, :, 1])
    nearest = np.argmin(dist, axis=1)
    label = np.where(dist[np.arange(len(xy)), nearest] < 2 * s.feature_radius, nearest, -1)
    on_copy = (label >= 0) & (label < len(s.centres))
    precisions, recalls = [], []
    for q in s.centre_vertices:
        d = space.dual_distances(q)
        found = d < space.default_threshold(q, distances=d)
        precisions.append(np.mean(on_copy[found]))
        recalls.append(np.mean([found[vs].any() for vs in s.vertex_sets]))
        # the other copies' centre vertices are far closer in the dual space than distractors'
        distractor_vertices = [np.argmin(np.hypot(*(xy - c[:2]).T)) for c in s.distractor_centres]
        assert np.max(d[s.centre_vertices]) < np.min(d[distractor_vertices])
    assert min(precisions) >= 0.95, precisions
    assert min(recalls) >= 0.95, recalls
    assert DEFAULT_THRESHOLD_FRACTION == 0.2


def test_frames_are_right_handed_and_heightmaps_match_the_surface(planted):
    s, space = planted
    n, u, v = space.normals, space.tangent_u, space.tangent_v
    assert np.allclose(np.einsum("ij,ij->i", np.cross(u, v), n), 1.0, atol=1e-6)
    assert np.allclose(np.einsum("ij,ij->i", u, n), 0.0, atol=1e-6)
    assert space.heightmaps.shape == (len(s.vertices), 16, 16)
    assert space.magnitudes.shape == space.descriptors.shape == (len(s.vertices), 25)
    # flat background far from every feature: heights ~ 0 on every covered cell
    xy = s.vertices[:, :2]
    centres = np.vstack([s.centres, s.distractor_centres])[:, :2]
    far = np.min(np.hypot(xy[:, None, 0] - centres[None, :, 0],
                          xy[:, None, 1] - centres[None, :, 1]), axis=1) > 3 * s.feature_radius
    far &= np.all(np.abs(xy) < 1 - 2 * space.eps, axis=1)
    h = space.heightmaps[far]
    assert far.sum() > 1000
    assert np.nanmax(np.abs(h)) < 1e-4 * space.eps
    assert np.all(np.isfinite(h).sum(axis=(1, 2)) == 208)


def test_save_load_and_stale(planted, tmp_path):
    s, space = planted
    path = tmp_path / "space.npz"
    space.save(path)
    back = DualSpace.load(path, s.vertices, s.faces)
    for name in ("vertices", "faces", "vertex_map", "normals", "heightmaps", "descriptors"):
        assert np.array_equal(getattr(back, name), getattr(space, name), equal_nan=True)
    assert (back.eps, back.radius, back.grid, back.order) == (space.eps, 0.025, 16, 8)
    moved = s.vertices.copy()
    moved[10, 2] += 1e-3
    with pytest.raises(StaleDualSpaceError, match="different mesh"):
        DualSpace.load(path, moved, s.faces)
    assert issubclass(StaleDualSpaceError, ValueError)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="bad.npz"):
        DualSpace.load(tmp_path / "bad.npz")


def test_clean_mesh_planted_defects():
    # two triangles of a unit square, with a duplicate of vertex 2, an isolated vertex,
    # a face with a repeated index, a collinear face and a repeated face
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [1, 1, 0], [5, 5, 5],
                  [2, 0, 0]], float)
    f = np.array([[0, 1, 2], [0, 4, 3], [0, 0, 1], [0, 1, 6], [2, 0, 1]])
    m = clean_mesh(v, f)
    assert len(m.vertices) == 4 and len(m.faces) == 2
    assert m.vertex_map[2] == m.vertex_map[4] >= 0
    assert m.vertex_map[5] == -1 and m.vertex_map[6] == -1
    ok = m.vertex_map >= 0
    assert np.array_equal(m.vertices[m.vertex_map[ok]], v[ok])
    assert m.report["degenerate_faces"] == 1 and m.report["zero_area_faces"] == 1
    assert m.report["duplicate_faces"] == 1 and m.report["welded_vertices"] == 1
    with pytest.raises(MeshError, match="out of range"):
        clean_mesh(v, [[0, 1, 9]])
    with pytest.raises(MeshError, match="non-finite"):
        clean_mesh(np.where(np.arange(7)[:, None] == 1, np.nan, v), f)
    with pytest.raises(MeshError, match="no non-degenerate"):
        clean_mesh(v, [[0, 0, 1]])


@pytest.mark.skipif(not os.path.isdir(MESHES), reason="real meshes not available")
def test_messy_mesh_builds_and_maps_back():
    v, f = _bumpy_sphere()
    rng = np.random.default_rng(0)
    n = len(v)
    dup = rng.choice(n, 50, replace=False)
    v2 = np.vstack([v, v[dup], rng.normal(size=(5, 3))])  # duplicates + isolated vertices
    f2 = f.copy()
    # re-point some faces to the duplicates
    for k, d in enumerate(dup):
        rows = np.flatnonzero(np.any(f2 == d, axis=1))[:1]
        f2[rows] = np.where(f2[rows] == d, n + k, f2[rows])
    holes = rng.choice(len(f2), 20, replace=False)
    f2 = np.delete(f2, holes, axis=0)  # holes
    a, b = f2[0, 0], f2[0, 1]
    fin = np.array([[a, b, 0], [b, a, 1], [a, b, 2]])  # non-manifold edge (a, b)
    degenerate = np.array([[3, 3, 4], [5, 6, 5]])
    f2 = np.vstack([f2, fin, degenerate, f2[:3]])  # + duplicated faces
    space = DualSpace.build(v2, f2)
    assert space.report["non_manifold_edges"] >= 1
    assert space.report["welded_vertices"] == 50
    assert space.vertex_map.shape == (len(v2),)
    assert np.all(space.vertex_map[n + 50:] == -1)  # isolated
    assert np.array_equal(space.vertex_map[dup], space.vertex_map[n:n + 50])
    ok = space.vertex_map >= 0
    assert np.array_equal(space.vertices[space.vertex_map[ok]], v2[ok])
    assert np.all(np.isfinite(space.descriptors))
    spread = space.to_caller(space.descriptors)
    assert spread.shape == (len(v2), 25) and np.all(np.isnan(spread[n + 50:]))
    assert set(space.caller_vertices([space.vertex_map[dup[0]]])) == {dup[0], n}


def test_progress_and_cancel(planted):
    s, _ = planted
    stages = []

    def progress(fraction, stage):
        stages.append((fraction, stage))
        return stage != "zernike"

    with pytest.raises(BuildCancelled):
        DualSpace.build(s.vertices, s.faces, progress=progress)
    names = [name for _, name in stages]
    assert names[:3] == ["clean", "frames", "heightmaps"] and names[-1] == "zernike"
    fr = [f for f, _ in stages]
    assert fr == sorted(fr) and 0 <= fr[0] and fr[-1] <= 1


@pytest.mark.skipif(not os.path.isdir(MESHES), reason="real meshes not available")
def test_cli_build(tmp_path):
    out = tmp_path / "bumpy.npz"
    env = dict(os.environ, PYTHONPATH=ROOT)
    v, f = _bumpy_sphere()
    mesh_file = tmp_path / "bumpy.off"
    mesh_file.write_text(f"OFF\n{len(v)} {len(f)} 0\n"
                         + "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in v)
                         + "".join(f"3 {a} {b} {c}\n" for a, b, c in f))
    run = subprocess.run([sys.executable, "-m", "core.sample", "build",
                          str(mesh_file), "--out", str(out)],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    line = json.loads(run.stdout.strip().splitlines()[-1])
    assert line["vertices"] == 2562 and line["faces"] == 5120
    for key in ("heightmap_s", "zernike_s", "region_s", "total_s", "peak_memory_mb"):
        assert line[key] >= 0
    assert DualSpace.load(out).descriptors.shape == (2562, 25)
    bad = tmp_path / "broken.obj"
    bad.write_text("v 0 0 0\nf 1 2 3\n")
    for mesh in (str(bad), str(tmp_path / "missing.ply"), str(tmp_path / "x.xyz")):
        run = subprocess.run([sys.executable, "-m", "core.sample", "build", mesh, "--out",
                              str(out)], cwd=ROOT, env=env, capture_output=True, text=True,
                             timeout=120)
        assert run.returncode == 2
        assert os.path.basename(mesh) in run.stderr and len(run.stderr.strip().splitlines()) == 1


def _surface_vertex(space, x, y):
    """Vertex nearest the first surface point hit by a ray from +z at (x, y)."""
    from core.sample.heightmap import EmbreeIntersector

    scene = EmbreeIntersector(space.vertices, space.faces)
    o = np.array([[x, y, 10.0]])
    t = scene.distances(o, np.array([[0, 0, -1.0]]), 100.0)[0]
    p = o[0] + t * np.array([0, 0, -1.0])
    return int(np.argmin(np.linalg.norm(space.vertices - p, axis=1)))


@pytest.mark.skipif(not os.path.isdir(MESHES), reason="real meshes not available")
def test_real_meshes_bumpy_cube_and_armadillo_eyes():
    # bumpy cube: six identical protrusions, tips at +-x, +-y, +-z
    v, f = load_mesh(os.path.join(MESHES, "bumpy-cube.obj"))
    space = DualSpace.build(v, f)
    p = space.vertices
    tips = [int(np.argmax(s * p[:, a])) for a in range(3) for s in (1, -1)]
    near_tip = np.min(np.linalg.norm(p[:, None] - p[tips][None], axis=2), axis=1)
    for t in tips:
        d = space.dual_distances(t)
        found = d < space.default_threshold(t, distances=d)
        assert np.all(found[tips])
        # everything under the threshold lies on a protrusion (within 2 eps of a tip)
        assert np.max(near_tip[found]) < 2 * space.eps
    # armadillo (thesis k = 1 case): the nearest dual neighbour outside a vertex's own region
    # (primal distance > eps) of the vertices around one eye lies on the other eye, for most of
    # them (measured 65-75%; a random vertex would land there with probability ~ 1e-3).  Eye
    # centres located on a ray-cast image of the face (front = +z): right eye near
    # (x, y) = (0.022, 0.242), left eye near (-0.070, 0.237).
    v, f = load_mesh(os.path.join(MESHES, "armadillo.obj"))
    space = DualSpace.build(v, f)
    p = space.vertices
    desc = space.descriptors.astype(np.float64)
    eyes = [_surface_vertex(space, 0.022, 0.242), _surface_vertex(space, -0.070, 0.237)]
    for a, b in ((0, 1), (1, 0)):
        around = np.flatnonzero(np.linalg.norm(p - p[eyes[a]], axis=1) < space.eps / 3)
        assert len(around) >= 10
        hits = 0
        for i in around:
            d = np.linalg.norm(desc - desc[i], axis=1)
            far = np.linalg.norm(p - p[i], axis=1) > space.eps
            nn = int(np.argmin(np.where(far, d, np.inf)))
            hits += np.linalg.norm(p[nn] - p[eyes[b]]) < space.eps
        assert hits / len(around) > 0.5, (a, hits, len(around))


def test_frames_on_cylinder_and_plane():
    from core.sample.frames import vertex_frames

    # cylinder of radius 1 along z: principal directions are the axis and the circumference
    a = np.linspace(0, 2 * np.pi, 80, endpoint=False)
    z = np.linspace(-1, 1, 41)
    aa, zz = np.meshgrid(a, z)
    v = np.column_stack([np.cos(aa).ravel(), np.sin(aa).ravel(), zz.ravel()])
    i, j = np.meshgrid(np.arange(40), np.arange(80), indexing="ij")
    p00 = (i * 80 + j).ravel()
    p01 = (i * 80 + (j + 1) % 80).ravel()
    p10, p11 = p00 + 80, p01 + 80
    f = np.vstack([np.column_stack([p00, p01, p11]), np.column_stack([p00, p11, p10])])
    n, u, w, used = vertex_frames(v, f, method="shape_operator")
    inner = np.abs(v[:, 2]) < 0.8
    radial = v * [1, 1, 0]
    assert np.all(np.abs(np.einsum("ij,ij->i", n, radial)[inner]) > 0.999)
    # maximal curvature: around the circumference (u perpendicular to the axis)
    assert np.all(np.abs(u[inner, 2]) < 0.01)
    assert used[inner].all()
    # the default method gives valid right-handed tangent frames
    n2, u2, w2, _ = vertex_frames(v, f)
    assert np.allclose(np.cross(u2, w2), n2, atol=1e-9)
    assert np.allclose(np.einsum("ij,ij->i", u2, n2), 0, atol=1e-9)
    # z = a x^2 + b y^2 (|a| > |b|): principal directions x (maximal) and y at the origin
    g = np.linspace(-0.3, 0.3, 61)
    x, y = np.meshgrid(g, g)
    vq = np.column_stack([x.ravel(), y.ravel(), (0.8 * x * x - 0.3 * y * y).ravel()])
    q = (np.arange(60)[:, None] * 61 + np.arange(60)[None]).ravel()
    fq = np.vstack([np.column_stack([q, q + 1, q + 62]), np.column_stack([q, q + 62, q + 61])])
    n, u, w, used = vertex_frames(vq, fq, method="shape_operator")
    centre = np.flatnonzero((np.abs(vq[:, 0]) < 0.05) & (np.abs(vq[:, 1]) < 0.05))
    assert np.all(np.abs(u[centre, 0]) > 0.99)
    # flat plane: curvature undefined -> a unit tangent all the same (stable fallback or not)
    g = np.linspace(0, 1, 11)
    x, y = np.meshgrid(g, g)
    vp = np.column_stack([x.ravel(), y.ravel(), np.zeros(121)])
    q = (np.arange(10)[:, None] * 11 + np.arange(10)[None]).ravel()
    fp = np.vstack([np.column_stack([q, q + 1, q + 12]), np.column_stack([q, q + 12, q + 11])])
    n, u, w, used = vertex_frames(vp, fp)
    assert np.allclose(n, [0, 0, 1])
    assert np.allclose(np.linalg.norm(u, axis=1), 1) and np.allclose(u[:, 2], 0)
    assert np.allclose(np.cross(u, w), n)


def test_orient_frames_removes_the_sign_ambiguity(planted):
    from core.sample.dual_space import orient_frames
    from core.sample.heightmap import heightmaps

    s, space = planted
    ids = np.concatenate([vs[:20] for vs in s.vertex_sets])
    ids = space.vertex_map[ids]
    args = (space.vertices, space.faces, space.vertices[ids], space.normals[ids])
    h_plus = heightmaps(*args, space.tangent_u[ids], space.tangent_v[ids], space.eps)
    h_minus = heightmaps(*args, -space.tangent_u[ids], -space.tangent_v[ids], space.eps)
    # the stored frames are already oriented: re-orienting keeps them
    u1, v1, h1 = orient_frames(space.tangent_u[ids], space.tangent_v[ids], h_plus)
    assert np.array_equal(u1, space.tangent_u[ids])
    # the flipped frame (the other sign of the principal direction) is turned back
    u2, v2, h2 = orient_frames(-space.tangent_u[ids], -space.tangent_v[ids], h_minus)
    assert np.allclose(u2, u1) and np.allclose(v2, v1)
    assert np.allclose(np.nan_to_num(h2), np.nan_to_num(h1), atol=1e-6 * space.eps)
