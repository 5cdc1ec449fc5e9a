"""Hostile meshes for the SAMPLE robustness tests (issue 11 section 1): files a user may bring.

``corpus(size)`` lists the cases (name, file extension, expectation, writer); ``write_corpus(folder,
size="small")`` writes every case as a file (OBJ, PLY, STL or OFF, in the format that can hold the
defect) and returns a list of ``Case(name, path, expect)``: ``expect`` is "ok" (the build must give
a dual space), "error" (a one-line error naming the file) or "either" (both are acceptable
answers; the process must still exit cleanly).  ``write_case(folder, name)`` writes one.  Geometry
is generated here, never read from outside the repository.

Sizes: ``"small"`` (the default, for the test suite) keeps every mesh at a few thousand vertices;
``"issue"`` makes the open jittered sheets the issue's 220 x 220 grid (48K vertices).
"""
from __future__ import annotations

import os
import struct
from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay

__all__ = ["Case", "corpus", "write_corpus", "write_case", "sheet", "icosphere", "write_obj", "write_ply", "write_off",
           "write_stl_binary"]


@dataclass
class Case:
    name: str
    path: str
    expect: str  # "ok", "error" or "either"


# ----------------------------------------------------------------------------------- geometry
def sheet(n=60, jitter=0.0, bumps=True, seed=0, fold=False):
    """An open sheet over [0, 1]^2: an n x n grid, inner points jittered by ``jitter`` cells in x
    and y, Delaunay triangulated; ``bumps``: a few Gaussian bumps (z = small features); ``fold``:
    the sheet folded over itself along x = 0.5 (the right half goes back above the left one)."""
    rng = np.random.default_rng(seed)
    g = np.linspace(0.0, 1.0, n)
    x, y = np.meshgrid(g, g)
    p = np.column_stack([x.ravel(), y.ravel()])
    inner = np.all((p > 0) & (p < 1), axis=1)
    cell = 1.0 / (n - 1)
    p[inner] += rng.uniform(-jitter, jitter, (int(inner.sum()), 2)) * cell
    faces = Delaunay(p).simplices.astype(np.int64)
    z = np.zeros(len(p))
    if bumps:
        for cx, cy in rng.uniform(0.15, 0.85, (6, 2)):
            z += 0.03 * np.exp(-((p[:, 0] - cx) ** 2 + (p[:, 1] - cy) ** 2) / (2 * 0.03 ** 2))
    v = np.column_stack([p, z])
    if fold:
        right = v[:, 0] > 0.5
        v[right, 0] = 1.0 - v[right, 0]
        v[right, 2] += 0.02 + 0.05 * (v[right, 0] - 0.5) ** 2
    return v, faces


def icosphere(subdivisions=3, radius=1.0, centre=(0.0, 0.0, 0.0)):
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(s.vertices, np.float64) + np.asarray(centre, np.float64), np.asarray(s.faces, np.int64)


# ----------------------------------------------------------------------------------- writers
def write_obj(path, vertices, faces=(), fmt="%.17g"):
    """OBJ text; ``faces`` a list of index sequences (any polygon size), 0-based."""
    with open(path, "w") as fh:
        for p in np.asarray(vertices, np.float64).reshape(-1, 3):
            fh.write("v " + " ".join(fmt % c for c in p) + "\n")
        for f in faces:
            fh.write("f " + " ".join(str(int(i) + 1) for i in f) + "\n")


def write_off(path, vertices, faces):
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(v)} {len(faces)} 0\n")
        for p in v:
            fh.write(" ".join("%.17g" % c for c in p) + "\n")
        for f in faces:
            fh.write(f"{len(f)} " + " ".join(str(int(i)) for i in f) + "\n")


def write_ply(path, vertices, faces=None, strips=None, binary=False):
    """PLY with a ``face`` element (vertex_indices lists) or a ``tristrips`` element (one or more
    strips, -1 restarts a strip, as scanners write them)."""
    v = np.asarray(vertices, np.float32).reshape(-1, 3)
    fmt = "binary_little_endian" if binary else "ascii"
    head = [f"ply", f"format {fmt} 1.0", f"element vertex {len(v)}",
            "property float x", "property float y", "property float z"]
    if faces is not None:
        head += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    if strips is not None:
        head += [f"element tristrips {len(strips)}", "property list int int vertex_indices"]
    head.append("end_header")
    with open(path, "wb") as fh:
        fh.write(("\n".join(head) + "\n").encode("ascii"))
        if binary:
            fh.write(v.astype("<f4").tobytes())
            for f in faces if faces is not None else ():
                fh.write(struct.pack("<B", len(f)) + np.asarray(f, "<i4").tobytes())
            for s in strips if strips is not None else ():
                fh.write(struct.pack("<i", len(s)) + np.asarray(s, "<i4").tobytes())
        else:
            for p in v:
                fh.write((" ".join("%.9g" % c for c in p) + "\n").encode())
            for f in faces if faces is not None else ():
                fh.write((f"{len(f)} " + " ".join(str(int(i)) for i in f) + "\n").encode())
            for s in strips if strips is not None else ():
                fh.write((f"{len(s)} " + " ".join(str(int(i)) for i in s) + "\n").encode())


def write_stl_binary(path, vertices, faces, count=None):
    """Binary STL; ``count`` overrides the triangle count in the header (a corrupted file)."""
    v = np.asarray(vertices, np.float32)
    f = np.asarray(faces, np.int64)
    tri = v[f]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]).astype(np.float32)
    rec = np.zeros(len(f), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    rec["n"], rec["v"] = normal, tri
    with open(path, "wb") as fh:
        fh.write(b"VolSample hostile STL".ljust(80, b" "))
        fh.write(struct.pack("<I", len(f) if count is None else int(count)))
        fh.write(rec.tobytes())


def _grid_strips(n):
    """Triangle strips of an n x n vertex grid: one strip per row of quads, -1 separated."""
    strip = []
    for r in range(n - 1):
        row = []
        for c in range(n):
            row += [r * n + c, (r + 1) * n + c]
        strip += row + [-1]
    return [strip[:-1]]


# ----------------------------------------------------------------------------------- the corpus
def corpus(size="small"):
    """[(name, extension, expect, write(path))] of every hostile case (module docstring)."""
    n = 220 if size == "issue" else 48
    cases = []

    def add(name, ext, expect, writer, *args, **kwargs):
        cases.append((name, ext, expect, lambda path: writer(path, *args, **kwargs)))

    # open sheets (terrain, cloth, a sculpting plane): the pymeshlab double-free family
    for jitter in (0.0, 0.35, 0.5):
        for bumps in (True, False):
            v, f = sheet(n, jitter=jitter, bumps=bumps, seed=1)
            add(f"sheet_j{int(jitter * 100):02d}_{'bumps' if bumps else 'plain'}", ".obj", "ok",
                write_obj, v, f)
    v, f = sheet(n, jitter=0.0, bumps=False)
    v[:, 2] = 0.0
    add("sheet_flat_z0", ".obj", "ok", write_obj, v, f)
    v, f = sheet(n, jitter=0.4, bumps=True, fold=True, seed=2)
    add("sheet_fold", ".obj", "ok", write_obj, v, f)

    # several components of very different sizes
    parts = [icosphere(3, 1.0), icosphere(2, 1e-3, (3, 0, 0)), icosphere(2, 30.0, (100, 0, 0))]
    off = np.cumsum([0] + [len(p[0]) for p in parts])
    v = np.concatenate([p[0] for p in parts])
    f = np.concatenate([p[1] + o for p, o in zip(parts, off)])
    add("components_1e-3_1_30", ".obj", "ok", write_obj, v, f)

    sv, sf = icosphere(3)
    # duplicate vertices (every vertex twice, faces on both copies) and duplicate faces
    v = np.concatenate([sv, sv])
    f = np.concatenate([sf, sf + len(sv), sf[:200]])
    add("duplicates", ".obj", "ok", write_obj, v, f)
    # zero-area faces: repeated corners and collinear (needle) triangles
    mid = (sv[sf[:50, 0]] + sv[sf[:50, 1]]) / 2
    v = np.concatenate([sv, mid])
    collinear = np.column_stack([sf[:50, 0], sf[:50, 1], len(sv) + np.arange(50)])
    f = np.concatenate([sf, np.column_stack([sf[:50, 0], sf[:50, 0], sf[:50, 1]]), collinear])
    add("zero_area_faces", ".obj", "ok", write_obj, v, f)
    # non-manifold edges: three extra fins on edges of the sphere (3+ faces per edge)
    fins = []
    extra = []
    for k, (a, b, _) in enumerate(sf[:3]):
        tip = 1.3 * (sv[a] + sv[b]) / 2
        extra.append(tip)
        fins.append([a, b, len(sv) + k])
        fins.append([b, a, len(sv) + k])
    add("non_manifold_edges", ".obj", "ok", write_obj, np.concatenate([sv, extra]),
        np.concatenate([sf, fins]))
    # isolated vertices (never referenced)
    add("isolated_vertices", ".obj", "ok", write_obj,
        np.concatenate([sv, np.random.default_rng(3).normal(size=(40, 3)) * 5]), sf)
    # non-finite coordinates used by faces
    for label, bad in (("nan", np.nan), ("inf", np.inf)):
        v = sv.copy()
        v[7] = bad
        add(f"{label}_coordinates", ".obj", "error", write_obj, v, sf, fmt="%r")
    # a NaN vertex that no face uses (then the mesh is fine)
    add("nan_isolated_vertex", ".obj", "ok", write_obj, np.concatenate([sv, [[np.nan] * 3]]), sf,
        fmt="%r")
    # extreme scales and a far origin (georeferenced scans)
    for label, scale in (("scale_1e-30", 1e-30), ("scale_1e30", 1e30)):
        add(label, ".obj", "ok", write_obj, sv * scale, sf)
    add("moved_1e8", ".obj", "ok", write_obj, sv + np.array([1e8, -1e8, 1e8]), sf)
    # the smallest meshes
    add("single_triangle", ".obj", "either", write_obj, [[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    add("point_cloud_obj", ".obj", "error", write_obj, sv)
    add("point_cloud_ply", ".ply", "error", write_ply, sv)
    # quads and n-gons (triangulated by the reader)
    gv, gf = [], []
    m = 20
    for j in range(m):
        for i in range(m):
            gv.append([i, j, 0.1 * np.sin(i) * np.cos(j)])
    for j in range(m - 1):
        for i in range(m - 1):
            a = j * m + i
            if (i + j) % 5 == 0 and i < m - 2:  # a pentagon over two cells (one split edge)
                continue
            gf.append([a, a + 1, a + m + 1, a + m])
    ngons = [[0, 1, 2, 2 + m, 1 + m, m]]  # a hexagon over the first two cells
    add("quads_ngons", ".obj", "ok", write_obj, np.array(gv, float), gf + ngons)
    add("quads_ngons_off", ".off", "ok", write_off, np.array(gv, float), gf + ngons)
    # binary STL whose triangle count disagrees with its size
    add("stl_count_too_large", ".stl", "error", write_stl_binary, sv, sf, count=len(sf) + 1000)
    add("stl_count_too_small", ".stl", "error", write_stl_binary, sv, sf, count=10)
    add("stl_ok", ".stl", "ok", write_stl_binary, sv, sf)
    # PLY triangle strips (scanners), ASCII and binary
    k = 30
    gx, gy = np.meshgrid(np.linspace(0, 1, k), np.linspace(0, 1, k))
    pv = np.column_stack([gx.ravel(), gy.ravel(), 0.05 * np.sin(6 * gx.ravel()) * np.cos(5 * gy.ravel())])
    add("ply_tristrips", ".ply", "ok", write_ply, pv, strips=_grid_strips(k))
    add("ply_tristrips_binary", ".ply", "ok", write_ply, pv, strips=_grid_strips(k), binary=True)
    # broken files: empty, garbage, truncated, a header that claims 10^12 vertices
    add("empty_file", ".obj", "error", lambda p: open(p, "w").close())
    add("garbage_ply", ".ply", "error", lambda p: open(p, "wb").write(os.urandom(4096)))
    add("huge_header_ply", ".ply", "error", lambda p: open(p, "w").write(
        "ply\nformat ascii 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n"))
    add("face_index_out_of_range", ".off", "error", write_off, sv[:10], [[0, 1, 99]])
    return cases




def write_case(folder, name, size="small"):
    """Write one case into ``folder``; returns its Case."""
    os.makedirs(folder, exist_ok=True)
    for case_name, ext, expect, write in corpus(size):
        if case_name == name:
            path = os.path.join(folder, name + ext)
            write(path)
            return Case(name, path, expect)
    raise KeyError(name)


def write_corpus(folder, size="small"):
    """Write every case into ``folder``; returns [Case]."""
    os.makedirs(folder, exist_ok=True)
    out = []
    for name, ext, expect, write in corpus(size):
        path = os.path.join(folder, name + ext)
        write(path)
        out.append(Case(name, path, expect))
    return out
