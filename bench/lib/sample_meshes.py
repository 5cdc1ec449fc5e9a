"""Meshes for the SAMPLE benches, made by generation (the making is never timed).

Each maker returns (vertices (N, 3) float64, faces (F, 3) int64) and is cached as an .npz under
``out/bench/meshes/`` (the decimations take tens of seconds).

* ``scan_134k``: the Stanford Armadillo (../shared/data/meshes, a decimated scan) midpoint
  subdivided once, then pymeshlab quadric decimation to 268,000 faces: about 134K vertices of
  irregular, scan-like triangulation (the issue's "134K-vertex scan").
* ``clustered``: the Armadillo with three spots (head, a hand, a foot) midpoint subdivided
  ``levels`` more times inside a ball of ``spot`` eps: ~62K vertices of which most sit in small dense
  patches (the issue's "character mesh with dense detail areas"; the refined faces keep
  T-junctions with their coarse neighbours, which the pipeline accepts).
* ``scan_1m``: the Armadillo subdivided three times and decimated to 2,000,000 faces (about 1M
  vertices; "a subdivided scan").
* ``torus_1m``: a jittered 1000 x 1000 parametric torus with 40 bumps (1,000,000 vertices).
* ``planted_sheet``: ``tests/core/sample_synthetic.planted_surface`` with its vertex spacing set
  for a target vertex count (the planted copies on jittered Delaunay triangulations).
"""
from __future__ import annotations

import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _shared_meshes():
    """$VOLSAMPLE_MESHES, else the first ``shared/data/meshes`` beside the checkout or one of its
    parents (``../shared`` for a main checkout, further up for a git worktree)."""
    if os.environ.get("VOLSAMPLE_MESHES"):
        return os.environ["VOLSAMPLE_MESHES"]
    here = ROOT
    while True:
        parent = os.path.dirname(here)
        candidate = os.path.join(parent, "shared", "data", "meshes")
        if os.path.isdir(candidate) or parent == here:
            return candidate
        here = parent


MESHES = _shared_meshes()
CACHE = os.path.join(ROOT, "out", "bench", "meshes")


def _cached(name, make):
    path = os.path.join(CACHE, name + ".npz")
    if os.path.isfile(path):
        with np.load(path) as data:
            return data["vertices"], data["faces"]
    v, f = make()
    os.makedirs(CACHE, exist_ok=True)
    np.savez(path + ".tmp.npz", vertices=v, faces=f)
    os.replace(path + ".tmp.npz", path)
    return v, f


def armadillo():
    sys.path.insert(0, ROOT)
    from core.sample.mesh import load_mesh

    return load_mesh(os.path.join(MESHES, "armadillo.obj"))


def _decimate(v, f, faces):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(v, f))
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=int(faces), preservetopology=True)
    m = ms.current_mesh()
    return np.asarray(m.vertex_matrix(), np.float64), np.asarray(m.face_matrix(), np.int64)


def scan_134k():
    def make():
        import trimesh

        v, f = armadillo()
        v, f = trimesh.remesh.subdivide(v, f)
        return _decimate(v, f, 268000)
    return _cached("scan_134k", make)


def scan_1m():
    def make():
        import trimesh

        v, f = armadillo()
        for _ in range(3):
            v, f = trimesh.remesh.subdivide(v, f)
        return _decimate(v, f, 2000000)
    return _cached("scan_1m", make)


def clustered(levels: int = 3, radius: float = 0.025, spot: float = 1.0):
    """The Armadillo with three densely refined spots (see the module docstring)."""
    def make():
        import trimesh

        v, f = armadillo()
        lo, hi = v.min(axis=0), v.max(axis=0)
        eps = radius * float(np.linalg.norm(hi - lo))
        # spots: the highest vertex (head), the extreme vertices along -x and -y (hand, foot)
        spots = v[[int(np.argmax(v[:, 1])), int(np.argmin(v[:, 0])), int(np.argmin(v[:, 1]))]]
        for _ in range(levels):
            centroid = v[f].mean(axis=1)
            near = np.min(np.linalg.norm(centroid[:, None] - spots[None], axis=2), axis=1)
            v, f = trimesh.remesh.subdivide(v, f, face_index=np.flatnonzero(near < spot * eps))
        return np.asarray(v, np.float64), np.asarray(f, np.int64)
    return _cached(f"clustered_l{levels}_s{spot:g}", make)


def torus_1m(n_major: int = 1000, n_minor: int = 1000, bumps: int = 40, seed: int = 0):
    """Jittered parametric torus (R = 1, r = 0.35) with Gaussian bumps along the normal."""
    def make():
        rng = np.random.default_rng(seed)
        a = (np.arange(n_major)[:, None] + 0.3 * rng.uniform(-1, 1, (n_major, n_minor))) \
            * (2 * np.pi / n_major)
        b = (np.arange(n_minor)[None, :] + 0.3 * rng.uniform(-1, 1, (n_major, n_minor))) \
            * (2 * np.pi / n_minor)
        big, small = 1.0, 0.35
        ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=-1)
        normal = np.cos(b)[..., None] * ring + np.sin(b)[..., None] * np.array([0, 0, 1.0])
        p = big * ring + small * normal
        centres = rng.integers(0, n_major, bumps), rng.integers(0, n_minor, bumps)
        height = np.zeros(a.shape)
        for i, j in zip(*centres):
            d = p - p[i, j]
            height += 0.03 * np.exp(-np.einsum("...k,...k", d, d) / (2 * 0.04 ** 2))
        p = p + height[..., None] * normal
        i, j = np.meshgrid(np.arange(n_major), np.arange(n_minor), indexing="ij")
        p00 = (i * n_minor + j).ravel()
        p01 = (i * n_minor + (j + 1) % n_minor).ravel()
        p10 = (((i + 1) % n_major) * n_minor + j).ravel()
        p11 = (((i + 1) % n_major) * n_minor + (j + 1) % n_minor).ravel()
        f = np.vstack([np.column_stack([p00, p10, p11]), np.column_stack([p00, p11, p01])])
        return p.reshape(-1, 3), f.astype(np.int64)
    return _cached(f"torus_{n_major}x{n_minor}", make)


def planted_sheet(vertices: int = 20000, seed: int = 1, copies: int = 6, distractors: int = 6):
    """The planted surface of the tests at about ``vertices`` vertices (returns the surface)."""
    sys.path.insert(0, os.path.join(ROOT, "tests", "core"))
    from sample_synthetic import planted_surface

    feature_radius = 0.025 * np.sqrt(8.0)
    spacing = 2.0 / (np.sqrt(vertices) - 1) / feature_radius
    return planted_surface(copies=copies, distractors=distractors, spacing=spacing, seed=seed)
