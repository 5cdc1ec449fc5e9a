"""Exact-copy meshes with planted ground truth for the SAMPLE propagation tests.

One irregular tile (jittered points, Delaunay) carries an asymmetric feature (two Gaussian bumps
and a ridge); copies of the tile are placed by known rigid motions (random 3-D rotations plus
translations, far apart), with IDENTICAL triangulation, so vertex k of copy c is exactly
R_c @ tile[k] + t_c.  Ground truth: for every copy its vertex offset, rotation and translation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay


def random_rotation(rng) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def feature_height(x, y):
    return (0.15 * np.exp(-((x - 0.15) ** 2 + y ** 2) / 0.06)
            + 0.09 * np.exp(-((x + 0.25) ** 2 + (y - 0.35) ** 2) / 0.02)
            - 0.05 * np.exp(-((x + 0.1) ** 2 + (y + 0.4) ** 2) / 0.015))


def tile(n_side=34, half=1.0, seed=0):
    """(vertices (n, 3), faces (f, 3), centre vertex id) of the feature tile; z = feature height."""
    rng = np.random.default_rng(seed)
    c = np.linspace(-half, half, n_side)
    x, y = np.meshgrid(c, c)
    pts = np.stack([x.ravel(), y.ravel()], axis=1)
    h = c[1] - c[0]
    inner = np.all(np.abs(pts) < half - 1e-9, axis=1)
    pts[inner] += rng.uniform(-0.3 * h, 0.3 * h, size=(int(inner.sum()), 2))
    d = np.linalg.norm(pts, axis=1)
    centre = int(np.argmin(d))
    pts[centre] = 0.0
    tri = Delaunay(pts).simplices.astype(np.int64)
    # orient counter-clockwise (normals +z)
    a, b, cc = pts[tri[:, 0]], pts[tri[:, 1]], pts[tri[:, 2]]
    cross = (b - a)[:, 0] * (cc - a)[:, 1] - (b - a)[:, 1] * (cc - a)[:, 0]
    tri[cross < 0] = tri[cross < 0][:, [0, 2, 1]]
    z = feature_height(pts[:, 0], pts[:, 1])
    return np.column_stack([pts, z]), tri, centre


@dataclass
class ExactCopies:
    vertices: np.ndarray
    faces: np.ndarray
    tile_vertices: np.ndarray
    tile_faces: np.ndarray
    n_tile: int
    centres: np.ndarray  # centre vertex of each copy
    rotations: np.ndarray  # (C, 3, 3)
    translations: np.ndarray  # (C, 3)

    def copy_vertices(self, c) -> np.ndarray:
        return np.arange(c * self.n_tile, (c + 1) * self.n_tile)


def exact_copies(n_copies=5, seed=1, n_side=34, spacing=4.0, planar_rotations=False) -> ExactCopies:
    """Copies of the tile by rigid motions (copy 0 is the tile itself).  planar_rotations: rotate
    about z only (all copies in one plane), else random 3-D rotations."""
    rng = np.random.default_rng(seed)
    tv, tf, centre = tile(n_side=n_side, seed=seed)
    n = tv.shape[0]
    verts, faces, rots, trans = [], [], [], []
    side = int(np.ceil(np.sqrt(n_copies)))
    for c in range(n_copies):
        if c == 0:
            R = np.eye(3)
        elif planar_rotations:
            a = rng.uniform(0, 2 * np.pi)
            R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        else:
            R = random_rotation(rng)
        t = np.array([(c % side) * spacing, (c // side) * spacing, 0.0])
        verts.append(tv @ R.T + t)
        faces.append(tf + c * n)
        rots.append(R)
        trans.append(t)
    return ExactCopies(np.concatenate(verts), np.concatenate(faces), tv, tf, n,
                       np.array([centre + c * n for c in range(n_copies)]), np.array(rots), np.array(trans))


def exact_space(n_copies=5, seed=1, region_radius=0.8, eps=0.6, spin_frames=True):
    """A DualSpace of ``exact_copies`` plus ground truth, cleaned-vertex indexed.

    spin_frames: the tangent frames of every copy c >= 1 are spun in their tangent planes by a
    planted angle beta_c (each vertex's frame is arbitrary, thesis 4.1); their heightmaps are cast
    in the spun frames (``DualSpace.heightmaps_at``), so the rotation search must find
    alpha_c = beta_c.
    The space uses the thesis's per-vertex heightmaps (``sampling="vertex"``): identical
    triangulations then give every copy bit-identical frames (the principal directions turn with
    the copy), which the planted angles are measured against; surface samples are placed on a
    world-aligned grid, so their region-averaged frames differ between copies by a few degrees.
    Returns (space, copies, info) with info: centres (cleaned ids), betas (radians),
    copy_map (C, n_tile) cleaned ids of tile vertex k in copy c.
    """
    from core.sample.dual_space import DualSpace

    g = exact_copies(n_copies, seed=seed)
    diag = float(np.linalg.norm(g.vertices.max(0) - g.vertices.min(0)))
    space = DualSpace.build(g.vertices, g.faces, radius=eps / diag, sampling="vertex")
    vm = space.vertex_map
    copy_map = np.stack([vm[g.copy_vertices(c)] for c in range(n_copies)])
    rng = np.random.default_rng(seed + 100)
    betas = np.zeros(n_copies)
    if spin_frames:
        betas[1:] = rng.uniform(0, 2 * np.pi, n_copies - 1)
        for c in range(1, n_copies):
            ids = copy_map[c]
            u, v = space.tangent_u[ids].copy(), space.tangent_v[ids].copy()
            cb, sb = np.cos(betas[c]), np.sin(betas[c])
            space.tangent_u[ids] = cb * u + sb * v
            space.tangent_v[ids] = -sb * u + cb * v
    info = dict(centres=copy_map[:, int(np.flatnonzero(g.copy_vertices(0) == g.centres[0])[0])],
                betas=betas, copy_map=copy_map, region_radius=region_radius)
    return space, g, info
