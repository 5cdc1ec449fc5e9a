"""Per-vertex scalar gradients of a tetrahedral volume (thesis 2.1, 3.4).

The scalar field of a tetrahedral mesh is linear inside each tetrahedron, so its gradient is
constant per tetrahedron: with edges ``e_i = p_i - p_0`` and scalar differences
``ds_i = s_i - s_0`` (i = 1..3), ``g = (ds_1 (e_2 x e_3) + ds_2 (e_3 x e_1) + ds_3 (e_1 x e_2)) / det``
with ``det = e_1 . (e_2 x e_3) = 6 V``. A vertex gets the volume-weighted average of the gradients
of its incident tetrahedra (used for shading iso-surfaces and for gradient-modulated opacity).
For regular grids :func:`grid_gradients` gives central differences.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .model import RegularVolume, TetVolume, VolumeError


def tet_gradients(positions, tets, scalars) -> tuple[np.ndarray, np.ndarray]:
    """Constant gradient of the linear interpolant in each tetrahedron.

    Returns ``(gradients (M, 3) float64, six_volumes (M,) float64)``; the gradient of a
    zero-volume tetrahedron is 0.
    """
    p = np.asarray(positions, dtype=np.float64)
    t = np.asarray(tets, dtype=np.int64)
    s = np.asarray(scalars, dtype=np.float64)
    p0 = p[t[:, 0]]
    e1, e2, e3 = (p[t[:, i]] - p0 for i in (1, 2, 3))
    s0 = s[t[:, 0]]
    ds1, ds2, ds3 = (s[t[:, i]] - s0 for i in (1, 2, 3))
    c23, c31, c12 = np.cross(e2, e3), np.cross(e3, e1), np.cross(e1, e2)
    det = np.einsum("ij,ij->i", e1, c23)
    num = ds1[:, None] * c23 + ds2[:, None] * c31 + ds3[:, None] * c12
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(det[:, None] != 0, num / det[:, None], 0.0)
    return g, det


def vertex_gradients(volume: TetVolume | None = None, *, positions=None, tets=None, scalars=None) -> np.ndarray:
    """Per-vertex gradients: volume-weighted average of the incident tetrahedra's gradients.

    Pass a :class:`TetVolume` or the three arrays. Returns ``(N, 3)`` float32 (0 for a vertex
    with no incident tetrahedron). Exact for a scalar field linear in space.
    """
    if volume is not None:
        positions, tets, scalars = volume.positions, volume.tets, volume.scalars
    if positions is None or tets is None or scalars is None:
        raise VolumeError("vertex_gradients needs a TetVolume or positions, tets and scalars")
    n = len(positions)
    g, det = tet_gradients(positions, tets, scalars)
    w = np.abs(det) / 6.0
    idx = np.asarray(tets, dtype=np.int64).reshape(-1)
    wr = np.repeat(w, 4)
    total_w = np.bincount(idx, weights=wr, minlength=n)
    out = np.empty((n, 3), dtype=np.float64)
    for axis in range(3):
        out[:, axis] = np.bincount(idx, weights=np.repeat(g[:, axis] * w, 4), minlength=n)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(total_w[:, None] > 0, out / total_w[:, None], 0.0)
    return out.astype(np.float32)


def with_gradients(volume: TetVolume) -> TetVolume:
    """A copy of ``volume`` (arrays shared) with :attr:`TetVolume.gradients` filled in."""
    return dataclasses.replace(volume, gradients=vertex_gradients(volume))


def grid_gradients(volume: RegularVolume) -> np.ndarray:
    """Central-difference gradients of a regular grid (one-sided at the border), ``(N, 3)`` float32,
    x fastest like the scalars."""
    v = volume.values.astype(np.float64)  # (nz, ny, nx)
    axes = [ax for ax, n in enumerate(v.shape) if n > 1]
    spacing = {0: volume.spacing[2], 1: volume.spacing[1], 2: volume.spacing[0]}
    grads = np.zeros((3,) + v.shape)
    if axes:
        parts = np.gradient(v, *[spacing[a] for a in axes], axis=axes)
        if len(axes) == 1:
            parts = [parts]
        for a, part in zip(axes, parts):
            grads[2 - a] = part  # numpy axis 2 is x
    return np.stack([grads[i].ravel() for i in range(3)], axis=1).astype(np.float32)
