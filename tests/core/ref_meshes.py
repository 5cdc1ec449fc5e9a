"""Test meshes built independently of the readers (helpers for test_visibility / test_reference).

* :func:`kuhn_grid` -- a box grid, each cube split into 6 tetrahedra along its main diagonal
  (Kuhn / Freudenthal subdivision: conforming across cubes without parity tricks).
* :func:`cube5` -- a cube split into 5 tetrahedra.
* :func:`random_convex` -- Delaunay tetrahedralisation of random points (convex hull).
* :func:`u_shape` -- a Kuhn grid with the cells of a notch removed (non-convex, planar walls).
* :func:`ray_tet_intervals` -- brute force: the parameter interval of every ray in every tet by
  clipping against the 4 half-spaces (no adjacency, no walking).
"""
from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import Delaunay

from core.volume.model import TetVolume


def kuhn_grid(xs, ys, zs, keep_cell=None):
    """Points of the tensor grid xs x ys x zs and 6 tets per cell; ``keep_cell(i, j, k)`` arrays
    -> bool selects cells."""
    xs, ys, zs = (np.asarray(a, dtype=np.float64) for a in (xs, ys, zs))
    nx, ny, nz = len(xs), len(ys), len(zs)
    Z, Y, X = np.meshgrid(zs, ys, xs, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)

    def vid(i, j, k):
        return i + nx * (j + ny * k)

    k, j, i = np.meshgrid(np.arange(nz - 1), np.arange(ny - 1), np.arange(nx - 1), indexing="ij")
    i, j, k = i.ravel(), j.ravel(), k.ravel()
    if keep_cell is not None:
        m = keep_cell(i, j, k)
        i, j, k = i[m], j[m], k[m]
    tets = []
    for perm in itertools.permutations(range(3)):
        c = [i.copy(), j.copy(), k.copy()]
        verts = [vid(*c)]
        for axis in perm:
            c[axis] = c[axis] + 1
            verts.append(vid(*c))
        tets.append(np.stack(verts, axis=1))
    return pts, np.concatenate(tets)


def cube5(half=1.0):
    p = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)], dtype=np.float64) * half
    t = np.array([[0, 1, 2, 4], [1, 3, 2, 7], [1, 4, 5, 7], [2, 4, 7, 6], [1, 2, 4, 7]])
    return p, t


def random_convex(n=400, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-1, 1, (n, 3))
    return p, Delaunay(p).simplices


def u_shape(n=9):
    """A U in the x-y plane: box [-1,1]^2 x [-.4,.4] minus the notch |x| < 1/3, y > -1/3."""
    xs = np.linspace(-1, 1, n)
    ys = np.linspace(-1, 1, n)
    zs = np.linspace(-0.4, 0.4, 3)
    cx = (xs[:-1] + xs[1:]) / 2
    cy = (ys[:-1] + ys[1:]) / 2

    def keep(i, j, k):
        return ~((np.abs(cx[i]) < 1 / 3) & (cy[j] > -1 / 3))

    return kuhn_grid(xs, ys, zs, keep)


def volume(points, tets, scalars=None, **kw):
    points = np.asarray(points, dtype=np.float64)
    if scalars is None:
        scalars = np.full(len(points), 0.5)
    kw.setdefault("scalar_range", (0.0, 1.0))
    return TetVolume.from_arrays(points, tets, scalars, **kw)


def ray_tet_intervals(vol: TetVolume, origins, dirs):
    """(R, M) entry and exit parameters of each ray in each tet (entry > exit: missed)."""
    p = vol.positions.astype(np.float64)
    tv = p[vol.tets]  # (M, 4, 3)
    t_lo = np.full((len(origins), vol.n_tets), -np.inf)
    t_hi = np.full((len(origins), vol.n_tets), np.inf)
    for i in range(4):
        others = [j for j in range(4) if j != i]
        a, b, c = tv[:, others[0]], tv[:, others[1]], tv[:, others[2]]
        n = np.cross(b - a, c - a)
        inside = np.einsum("mj,mj->m", n, tv[:, i] - a)
        n = n * np.sign(inside)[:, None]  # points into the tet
        # n . (o + t d - a) >= 0
        den = dirs @ n.T  # (R, M)
        num = np.einsum("mj,mj->m", n, a)[None, :] - origins @ n.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / den
        t_lo = np.where(den > 0, np.maximum(t_lo, t), t_lo)
        t_hi = np.where(den < 0, np.minimum(t_hi, t), t_hi)
        outside = (den == 0) & (num > 0)
        t_hi = np.where(outside, -np.inf, t_hi)
    return t_lo, t_hi
