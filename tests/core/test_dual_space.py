"""SAMPLE dual space (thesis 4.1): planted copies, real meshes, messy input, storage, CLI."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from core.sample.dual_space import (DEFAULT_THRESHOLD_FRACTION, BuildCancelled, DualSpace,
                                    StaleDualSpaceError)
from core.sample.mesh import MeshError, clean_mesh, load_mesh

sys.path.insert(0, os.path.dirname(__file__))
from sample_synthetic import planted_surface, query_precision_recall, surface_vertex  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture(scope="module")
def planted():
    surface = planted_surface(copies=6, distractors=6, seed=1)
    return surface, DualSpace.build(surface.vertices, surface.faces, sampling="surface")


@pytest.fixture(scope="module")
def planted_vertex(planted):
    surface, _ = planted
    return surface, DualSpace.build(surface.vertices, surface.faces, sampling="vertex")


@pytest.mark.parametrize("mode", ["surface", "vertex"])
def test_planted_copies_find_each_other(mode, request):
    """Query each copy's centre vertex: the vertices under the default threshold lie on copies
    (precision) and every copy is hit (recall), both >= 0.95, with surface-sampled heightmaps
    (the default) and with the thesis's per-vertex heightmaps."""
    s, space = request.getfixturevalue("planted" if mode == "surface" else "planted_vertex")
    assert space.sampling == mode
    precisions, recalls = query_precision_recall(s, space)
    xy = s.vertices[:, :2]
    distractor_vertices = [np.argmin(np.hypot(*(xy - c[:2]).T)) for c in s.distractor_centres]
    for q in s.centre_vertices:
        # the other copies' centre vertices are far closer in the dual space than distractors'
        d = space.dual_distances(q)
        assert np.max(d[s.centre_vertices]) < np.min(d[distractor_vertices])
    assert min(precisions) >= 0.95, precisions
    assert min(recalls) >= 0.95, recalls
    assert DEFAULT_THRESHOLD_FRACTION == 0.2


def test_surface_sampled_descriptors_agree_with_per_vertex(planted, planted_vertex):
    """Heightmaps on surface samples a quarter of eps apart (13K of them for 20K vertices),
    region-averaged to the vertices, against the thesis's one heightmap per vertex.  Measured
    (docs/benchmarks.md): relative error on the featured vertices median 0.106, 95th percentile
    0.215 (0.083 / 0.176 against per-vertex heightmaps in pymeshlab's frames: the per-vertex
    descriptor itself turns with its frame, the 16 x 16 grid's discretisation being only nearly
    rotation invariant; shape-operator and pymeshlab frames give per-vertex descriptors 0.034
    apart, median); the per-vertex descriptors are themselves ~0.06 (median) from a fine surface
    reference.  The dual distances move by less than a fifth of the query threshold for 95% of
    the vertices (measured 0.18)."""
    s, surface = planted
    _, vertex = planted_vertex
    assert surface.report["heightmaps"] < 0.7 * vertex.report["heightmaps"]
    z = vertex.descriptors.astype(np.float64)
    norm = np.linalg.norm(z, axis=1)
    featured = norm >= 0.1 * np.percentile(norm, 99)
    assert featured.sum() > 1000
    err = np.linalg.norm(surface.descriptors - z, axis=1)
    assert np.median(err[featured] / norm[featured]) < 0.12
    assert np.percentile(err[featured] / norm[featured], 95) < 0.25
    tau = np.median([vertex.default_threshold(q) for q in s.centre_vertices])
    assert np.percentile(err / tau, 95) < 0.2


@pytest.mark.parametrize("seed", [3, 6])
def test_planted_copies_on_other_triangulations(seed):
    """Other jittered triangulations (seeds where the per-vertex design's precision drops to 0.89
    and surface samples with 8 candidates per cube lost a copy): one query from every copy finds
    every copy and little else."""
    s = planted_surface(copies=6, distractors=6, seed=seed)
    space = DualSpace.build(s.vertices, s.faces, sampling="surface")
    precisions, recalls = query_precision_recall(s, space)
    assert min(precisions) >= 0.95 and min(recalls) >= 0.95, (precisions, recalls)


def test_a_finely_remeshed_copy_is_still_found(planted):
    """Tessellation independence: one copy midpoint-subdivided three times (64x the triangles,
    T-junctions at its border) is found from every other copy and finds them (surface samples:
    their count and normals do not depend on the triangulation)."""
    import trimesh

    s, _ = planted
    v, f = s.vertices, s.faces
    for _ in range(3):
        near = np.linalg.norm(v[f].mean(axis=1)[:, :2] - s.centres[0, :2], axis=1)
        v, f = trimesh.remesh.subdivide(v, f, face_index=np.flatnonzero(near < 1.2 * s.feature_radius))
    assert len(v) > len(s.vertices) + 5000
    xy = v[:, :2]
    sets = [np.flatnonzero(np.hypot(*(xy - c[:2]).T) <= s.feature_radius) for c in s.centres]
    queries = [int(np.argmin(np.hypot(*(xy - c[:2]).T))) for c in s.centres]
    space = DualSpace.build(v, f, sampling="surface")
    precisions, recalls = query_precision_recall(s, space, points=v, vertex_sets=sets,
                                                 query_vertices=queries)
    assert min(precisions) >= 0.95 and min(recalls) >= 0.95, (precisions, recalls)


def test_auto_sampling_rule(planted):
    """"auto": per-vertex heightmaps for an evenly tessellated mesh of up to 50K vertices, surface
    samples when the vertices cluster (the per-vertex region stage would visit too many pairs) or
    the mesh is larger."""
    import trimesh

    from core.sample.dual_space import AUTO_VERTEX_LIMIT, _auto_sampling
    from core.sample.sampling import face_areas

    def rule(v, f):
        v, f = np.asarray(v, float), np.asarray(f, np.int64)
        eps = 0.025 * np.linalg.norm(v.max(axis=0) - v.min(axis=0))
        return _auto_sampling(v, f, eps, 0.25, face_areas(v, f))

    s, _ = planted
    assert rule(s.vertices, s.faces) == "vertex"
    v, f = s.vertices, s.faces
    for _ in range(4):  # a dense spot: ~15K vertices inside one eps-ball
        near = np.linalg.norm(v[f].mean(axis=1)[:, :2] - s.centres[0, :2], axis=1)
        v, f = trimesh.remesh.subdivide(v, f, face_index=np.flatnonzero(near < s.feature_radius))
    assert len(v) < AUTO_VERTEX_LIMIT and rule(v, f) == "surface"
    g = np.linspace(0, 1, 240)  # 57,600 vertices, evenly spread
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    q = (np.arange(239)[:, None] * 240 + np.arange(239)[None]).ravel()
    fq = np.vstack([np.column_stack([q, q + 1, q + 241]), np.column_stack([q, q + 241, q + 240])])
    assert rule(np.column_stack([xy, np.zeros(len(xy))]), fq) == "surface"
    ico = trimesh.creation.icosphere(subdivisions=2)  # a coarse mesh
    assert rule(ico.vertices, ico.faces) == "vertex"


@pytest.mark.parametrize("mode", ["surface", "vertex"])
def test_frames_are_right_handed_and_heightmaps_match_the_surface(mode, request):
    s, space = request.getfixturevalue("planted" if mode == "surface" else "planted_vertex")
    n, u, v = (x.astype(np.float64) for x in (space.normals, space.tangent_u, space.tangent_v))
    assert np.allclose(np.einsum("ij,ij->i", np.cross(u, v), n), 1.0, atol=1e-6)
    assert np.allclose(np.einsum("ij,ij->i", u, n), 0.0, atol=1e-6)
    assert space.descriptors.shape == (len(s.vertices), 25)
    assert not hasattr(space, "heightmaps")  # cast on demand, never kept (issue 11)
    # flat background far from every feature: heights ~ 0 on every covered cell
    xy = s.vertices[:, :2]
    centres = np.vstack([s.centres, s.distractor_centres])[:, :2]
    far = np.min(np.hypot(xy[:, None, 0] - centres[None, :, 0],
                          xy[:, None, 1] - centres[None, :, 1]), axis=1) > 3 * s.feature_radius
    far &= np.all(np.abs(xy) < 1 - 2 * space.eps, axis=1)
    assert far.sum() > 1000
    h = space.heightmaps_at(np.flatnonzero(far))
    assert h.shape == (far.sum(), 16, 16) and h.dtype == np.float32
    assert np.nanmax(np.abs(h)) < 1e-4 * space.eps
    assert np.all(np.isfinite(h).sum(axis=(1, 2)) == 208)


def test_save_load_and_stale(planted, tmp_path):
    s, space = planted
    path = tmp_path / "space.npz"
    space.save(path)
    back = DualSpace.load(path, s.vertices, s.faces)
    for name in ("vertices", "faces", "vertex_map", "source_vertex", "normals", "tangent_u",
                 "tangent_v", "descriptors"):
        assert np.array_equal(getattr(back, name), getattr(space, name)), name
        assert getattr(back, name).dtype == getattr(space, name).dtype, name
    assert (back.eps, back.radius, back.grid, back.order) == (space.eps, 0.025, 16, 8)
    assert (back.sampling, back.spacing, back.mesh_hash) == ("surface", 0.25, space.mesh_hash)
    assert back.report == space.report
    # what is stored: float64 positions, int32 indices, float32 frames and descriptors -- no
    # heightmaps (1 KiB per vertex in format 1): under 200 bytes per vertex here
    n, f = space.n_vertices, len(space.faces)
    expected = n * (24 + 4 + 4 + 3 * 12 + 25 * 4) + f * 12
    assert expected <= path.stat().st_size < expected + 64 * 1024
    assert path.stat().st_size < 200 * n
    # the loaded space answers queries and casts heightmaps as the built one does
    q = int(space.vertex_map[s.centre_vertices[0]])
    assert np.array_equal(back.dual_distances(q), space.dual_distances(q))
    assert np.array_equal(back.heightmaps_at([q, 7]), space.heightmaps_at([q, 7]), equal_nan=True)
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


def _bumpy_sphere(subdivisions=4):
    """An icosphere with eight radial bumps (generated: no file beside the checkout needed)."""
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=subdivisions)
    v = np.asarray(ico.vertices, dtype=np.float64)
    bumps = np.array([[1, 1, 1], [-1, 1, 1], [1, -1, 1], [1, 1, -1], [-1, -1, 1], [-1, 1, -1],
                      [1, -1, -1], [-1, -1, -1]], float) / np.sqrt(3)
    v *= (1 + 0.15 * np.exp(-np.sum((v[:, None] - bumps[None]) ** 2, axis=2) / 0.05).sum(1))[:, None]
    return v, np.asarray(ico.faces, dtype=np.int64)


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
        DualSpace.build(s.vertices, s.faces, progress=progress, sampling="surface")
    names = [name for _, name in stages]
    assert names[:4] == ["clean", "frames", "samples", "heightmaps"] and names[-1] == "zernike"
    fr = [f for f, _ in stages]
    assert fr == sorted(fr) and 0 <= fr[0] and fr[-1] <= 1


def test_cli_build(tmp_path):
    v, f = _bumpy_sphere(subdivisions=3)
    mesh = tmp_path / "bumpy.off"
    mesh.write_text(f"OFF\n{len(v)} {len(f)} 0\n"
                    + "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in v)
                    + "".join(f"3 {a} {b} {c}\n" for a, b, c in f))
    out = tmp_path / "bumpy.npz"
    env = dict(os.environ, PYTHONPATH=ROOT)
    run = subprocess.run([sys.executable, "-m", "core.sample", "build", str(mesh), "--out",
                          str(out)], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    line = json.loads(run.stdout.strip().splitlines()[-1])
    assert line["vertices"] == len(v) == 642 and line["faces"] == len(f) == 1280
    assert line["sampling"] == "vertex" and line["heightmaps"] == 642
    for key in ("heightmap_s", "zernike_s", "region_s", "total_s", "peak_memory_mb"):
        assert line[key] >= 0
    assert DualSpace.load(out).descriptors.shape == (642, 25)
    bad = tmp_path / "broken.obj"
    bad.write_text("v 0 0 0\nf 1 2 3\n")
    for mesh in (str(bad), str(tmp_path / "missing.ply"), str(tmp_path / "x.xyz")):
        run = subprocess.run([sys.executable, "-m", "core.sample", "build", mesh, "--out",
                              str(out)], cwd=ROOT, env=env, capture_output=True, text=True,
                             timeout=120)
        assert run.returncode == 2
        assert os.path.basename(mesh) in run.stderr and len(run.stderr.strip().splitlines()) == 1


def test_real_mesh_bumpy_cube():
    # bumpy cube (sample_data/): six identical protrusions, tips at +-x, +-y, +-z
    v, f = load_mesh(os.path.join(ROOT, "sample_data", "bumpy-cube.obj"))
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


def test_orient_frames_removes_the_sign_ambiguity(planted_vertex):
    """Per-vertex heightmaps (the thesis): the stored frames follow orient_frames's rule."""
    from core.sample.dual_space import orient_frames
    from core.sample.heightmap import heightmaps

    s, space = planted_vertex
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


@pytest.fixture(scope="module")
def small_space_file(tmp_path_factory):
    v, f = _bumpy_sphere(subdivisions=3)
    space = DualSpace.build(v, f)
    path = tmp_path_factory.mktemp("spaces") / "good.npz"
    space.save(path)
    return space, path


def _rewrite(src, dst, replace=None, drop=()):
    """Copy the .npz ``src`` to ``dst`` with members replaced (name -> bytes) or dropped."""
    import zipfile

    replace = replace or {}
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            name = item.filename[:-4]
            if name in drop:
                continue
            zout.writestr(item.filename, replace.get(name, zin.read(item.filename)))


def _npy(array=None, header=None, payload=b""):
    import io

    fh = io.BytesIO()
    if header is None:
        np.lib.format.write_array(fh, np.asarray(array), allow_pickle=False)
    else:
        np.lib.format.write_array_header_1_0(fh, header)
        fh.write(payload)
    return fh.getvalue()


_LOAD_SCRIPT = """
import sys
from core.sample.dual_space import DualSpace, DualSpaceFileError
try:
    DualSpace.load(sys.argv[1])
except DualSpaceFileError as exc:
    print(f"error: {exc}", file=sys.stderr)
    sys.exit(2)
print("loaded")
"""


def _corrupt(case, good, path, space):
    """Write the hostile variant ``case`` of the good file at ``path``; return the words the error
    must contain."""
    n = space.n_vertices
    if case == "format 1":  # what the earlier VolSample wrote: params + per-vertex heightmaps
        np.savez(path, params=np.array([space.eps, 0.025, 16, 8, 1.0]),
                 mesh_hash=np.array(space.mesh_hash), vertices=space.vertices,
                 heightmaps=np.zeros((n, 16, 16), np.float32), descriptors=space.descriptors)
        return ["format 1", "rebuild"]
    if case == "not a zip":
        path.write_bytes(b"not a zip at all")
        return ["not an .npz archive"]
    if case == "truncated":
        path.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
        return ["not an .npz archive"]
    if case == "lying header":  # declares 24 GB of vertices, holds a few bytes
        _rewrite(good, path, {"vertices": _npy(header={"descr": "<f8", "fortran_order": False,
                                                       "shape": (10 ** 9, 3)},
                                               payload=b"\0" * 64)})
        return ["'vertices'", "declares"]
    if case == "wrong shape":
        _rewrite(good, path, {"descriptors": _npy(space.descriptors[:, :24])})
        return ["'descriptors'", "shape"]
    if case == "bad index":
        faces = space.faces.astype(np.int32)
        faces[3, 1] = n + 5
        _rewrite(good, path, {"faces": _npy(faces)})
        return ["face indices out of range"]
    if case == "nan":
        d = space.descriptors.copy()
        d[5, 2] = np.nan
        _rewrite(good, path, {"descriptors": _npy(d)})
        return ["non-finite descriptors"]
    if case == "bad meta":
        _rewrite(good, path, {"meta": _npy(np.array("{not json"))})
        return ["'meta'", "JSON"]
    if case == "missing array":
        _rewrite(good, path, drop=("tangent_v",))
        return ["lacks tangent_v"]
    if case == "pickled object":
        _rewrite(good, path, {"vertices": _npy(header={"descr": "|O", "fortran_order": False,
                                                       "shape": (n, 3)}, payload=b"\x80\x04N.")})
        return ["'vertices'", "expected <f8"]
    if case == "folder":
        path.mkdir()
        return ["folder"]
    raise AssertionError(case)


@pytest.mark.parametrize("case", ["format 1", "not a zip", "truncated", "lying header",
                                  "wrong shape", "bad index", "nan", "bad meta", "missing array",
                                  "pickled object", "folder"])
def test_old_format_and_corrupted_space_files(case, small_space_file, tmp_path):
    """Each hostile file loaded in its own process: a clean exit with one line naming the file
    and the problem (a crash would fail the test, not the run)."""
    space, good = small_space_file
    path = tmp_path / f"space {case}.npz"
    words = _corrupt(case, good, path, space)
    run = subprocess.run([sys.executable, "-c", _LOAD_SCRIPT, str(path)], cwd=ROOT,
                         env=dict(os.environ, PYTHONPATH=ROOT), capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 2, (run.returncode, run.stdout, run.stderr)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0], run.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
