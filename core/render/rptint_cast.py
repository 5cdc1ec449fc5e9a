"""RPTINT brick casting: the regular grid's cells integrated per pixel, a unit of cells at a time
(thesis 3.2's RPTINT with the per-cell work moved from the vertex to the fragment stage; the same
five tetrahedra per cell and the same exact ray integral as the cell path, :mod:`.rptint_cell`).

Why (docs/benchmarks.md, "RPTINT brick casting"): on llvmpipe a cell of a 512^2 view covers
about 20 pixels, and the fragment stage runs on blocks of 8 pixels, so a cell's triangle shades
about twice the pixels it covers, blends once per cell and pays a vertex stage per cell. A unit
of up to ``UNIT_CELLS``^3 cells (a drawn box cut into bricks) is drawn instead as its exit faces
(each pixel of its projection once); the fragment walks the pixel's ray through the unit's cells
front to back (a 3-D DDA: the next cell is across the nearest face) and, in each cell, through its
central and corner tetrahedra (the central tetrahedron's linear field plus one kink per face, up
to three pieces), composites in registers and blends once per unit. Units are drawn in the
grid's visibility order one level up (per axis ascending below the observer's unit, descending
above: :func:`unit_layout`), so blending them back to front is exact.

Iso-surfaces (``GRADIENTS``) as the tetrahedra paths draw them: where a piece's scalar crosses an
iso-value, lit by the grid's central differences at the cell's corners interpolated in the
tetrahedron (again the central part plus a kink per face, per component).

Everything the fragment needs is per frame or per parity: the ray's origin on the near plane
(affine in the pixel's window coordinates, both projections), its direction (orthographic: one;
perspective: from the eye), the central field and kink weights of the two parities (constants,
:func:`cast_defines`), the TF's transparent range (cells outside it are skipped).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..volume.tetrahedralize import _CORNERS, FIVE_TET_TEMPLATES
from .rptint_cell import EDGE_ON_REL, central_weights
from .rptint_order import FACE_NORMALS, FACE_OFFSETS, Box, Observer, partition_split

#: Cells per unit edge (rounded to whole early-discard bricks, ``rptint_bricks.BRICK_CELLS``):
#: larger units shade fewer pixels twice and blend less, smaller ones skip transparent space
#: more finely (docs/benchmarks.md, "RPTINT brick casting")
UNIT_CELLS = 32
#: the corner scalars as the fragment gathers them: E = (s0, s3, s5, s6), O = (s1, s2, s4, s7)
GATHER = (np.array([0, 3, 5, 6]), np.array([1, 2, 4, 7]))
#: Vertices per unit: 6 faces x 2 triangles.
UNIT_VERTICES = 36
#: Channels of the corner texture (:func:`corner_blocks`).
CORNER_TEXELS = 4


def corner_blocks(points: np.ndarray) -> np.ndarray:
    """The corner texture of the brick path from grid points ``points`` (nz, ny, nx): (nz, ny - 1,
    nx - 1, 4), texel (i, j, k) holding the scalars of points (i, j, k), (i + 1, j, k),
    (i, j + 1, k), (i + 1, j + 1, k) -- so a cell's 8 corners are two texels, at k and k + 1,
    instead of eight fetches (the fragment stage's dominant cost on llvmpipe:
    docs/benchmarks.md, "RPTINT brick casting"). 4x the scalars' bytes."""
    p = np.asarray(points)
    nz, ny, nx = p.shape
    out = np.empty((nz, max(ny - 1, 1), max(nx - 1, 1), CORNER_TEXELS), dtype=p.dtype)
    if nx < 2 or ny < 2:  # no cells: a texel of zeros keeps the texture valid
        out[...] = 0
        return out
    out[..., 0] = p[:, :-1, :-1]
    out[..., 1] = p[:, :-1, 1:]
    out[..., 2] = p[:, 1:, :-1]
    out[..., 3] = p[:, 1:, 1:]
    return out


def parity_tables() -> dict:
    """Per parity p (0, 1): ``field`` (4, 4) with ``(g, h) = field @ central``, the central
    tetrahedron's linear field ``f_c(q) = h + g . q`` from its corners' scalars (gathered as
    :data:`GATHER`); ``kink`` (4, 4) with ``k = kink @ central - tips``; ``sigma`` (4, 3) and
    ``offset`` (4,) of the central faces' planes ``plane_u(q) = offset_u - sigma_u . q``, u in
    the order of the tips."""
    field, kink = [], []
    for p in range(2):
        central, tips = GATHER[p], GATHER[1 - p]
        assert set(central) == set(FIVE_TET_TEMPLATES[p, 0]) and list(tips) == list(FIVE_TET_TEMPLATES[p, 1:, 0])
        w = central_weights(p, np.vstack([np.eye(3), np.zeros((1, 3))]))  # f_c at e_x, e_y, e_z, 0
        field.append(np.vstack([w[:3] - w[3], w[3:]])[:, central])       # rows g_x, g_y, g_z, h
        kink.append(central_weights(p, _CORNERS[tips].astype(np.float64))[:, central])  # f_c at the tips
    # the central faces' planes, in the order of the tips (the templates'): rptint_order's tables
    return {"field": np.stack(field), "kink": np.stack(kink), "sigma": FACE_NORMALS, "offset": FACE_OFFSETS}


def _glsl(kind: str, columns: np.ndarray) -> str:
    """A GLSL constant constructor from ``columns`` (column-major, as GLSL fills matrices)."""
    return f"{kind}(" + ", ".join(f"{float(x):.9g}" for x in np.asarray(columns).reshape(-1)) + ")"


def cast_defines(unit_cells: int = UNIT_CELLS) -> dict:
    """The fragment stage's constants (``rptint_cast.frag``): parity tables, loop bound."""
    t = parity_tables()
    d = {"UNIT_CELLS": int(unit_cells), "MAX_STEPS": 3 * int(unit_cells) + 3}
    for p in range(2):
        d[f"CAST_FIELD_{p}"] = _glsl("mat4", t["field"][p].T)
        d[f"CAST_KINK_{p}"] = _glsl("mat4", t["kink"][p].T)
        d[f"CAST_SIGMA_{p}"] = _glsl("mat3x4", t["sigma"][p].T)
        d[f"CAST_OFFSET_{p}"] = _glsl("vec4", t["offset"][p])
    return d


def pool_visible(visible: np.ndarray, m: int) -> np.ndarray:
    """(nbz, nby, nbx) bool per brick -> per unit of ``m`` bricks per edge: visible when any of
    its bricks is."""
    v = np.asarray(visible, dtype=bool)
    if m <= 1:
        return v
    shape = [-(-n // m) * m for n in v.shape]
    padded = np.zeros(shape, dtype=bool)
    padded[:v.shape[0], :v.shape[1], :v.shape[2]] = v
    nz, ny, nx = (n // m for n in shape)
    return padded.reshape(nz, m, ny, m, nx, m).any(axis=(1, 3, 5))


#: :func:`choose_unit`'s cost of a unit's boundary, in cells walked per unit of face area (cells^2):
#: a unit shades the pixel blocks along its silhouette partly and blends once per pixel (measured
#: on llvmpipe, neghip 512^2: units of 8, 16 and 32 cells with the TF opaque everywhere and
#: transparent below 30 %, docs/benchmarks.md "RPTINT brick casting")
SURFACE_COST = 3.6


def choose_unit(visible: np.ndarray, brick_cells: int, max_cells: int, cell_lo, cell_hi) -> int:
    """Cells per unit edge for a frame: among whole numbers of bricks 1, 2, 4, ... up to
    ``max_cells``, the one with the least estimated cost -- the cells of the units drawn (a unit is
    drawn when one of its bricks is ``visible``; the cast walks all its cells) plus
    :data:`SURFACE_COST` times each drawn unit's face area (its size squared) -- within the cells
    ``cell_lo <= c < cell_hi``. Large units suit a volume that is visible everywhere, small ones
    skip the transparent space of a sparse one."""
    b = int(brick_cells)
    lo = np.asarray(cell_lo, dtype=np.int64)
    hi = np.asarray(cell_hi, dtype=np.int64)
    best, best_cost = b, np.inf
    m = 1
    while True:
        u = m * b
        sizes = []
        for a in range(3):  # cells of each unit along axis a, over the whole grid's units
            n = visible.shape[2 - a]
            starts = np.arange(-(-n // m)) * u
            sizes.append(np.clip(np.minimum(starts + u, hi[a]) - np.maximum(starts, lo[a]), 0, None))
        cells = sizes[2][:, None, None] * sizes[1][None, :, None] * sizes[0][None, None, :]
        drawn = pool_visible(visible, m) & (cells > 0)
        cost = float(cells[drawn].sum()) + SURFACE_COST * u * u * int(drawn.sum())
        if cost < best_cost:
            best, best_cost = u, cost
        if 2 * u > max(int(max_cells), b):
            return best
        m *= 2


@dataclass(frozen=True)
class UnitLayout:
    """A drawn box cut into units: unit ``m`` along an axis spans cells ``[origin + S m,
    origin + S (m + 1))`` clipped to the box (``origin``: the box's low end rounded down to a
    multiple of S, so units are the bricks); ``count`` units per axis, ``split`` of them traversed
    ascending."""

    origin: tuple
    count: tuple
    split: tuple

    @property
    def units(self) -> int:
        return int(np.prod(self.count))


def unit_layout(box: Box, observer: Observer, unit_cells: int = UNIT_CELLS) -> UnitLayout:
    """The units of ``box`` and their traversal order (the per-axis rule of
    :mod:`.rptint_order` applied to the partition of each axis into units)."""
    s = int(unit_cells)
    origin, count, split = [], [], []
    for a in range(3):
        lo, hi = int(box.lo[a]), int(box.hi[a])
        o = lo // s * s
        n = -(-(hi - o) // s)
        edges = np.minimum(np.maximum(o + s * np.arange(n + 1), lo), hi)
        origin.append(o)
        count.append(int(n))
        split.append(partition_split(edges, observer, a))
    return UnitLayout(tuple(origin), tuple(count), tuple(split))


def unit_sequence(box: Box, layout: UnitLayout, unit_cells: int = UNIT_CELLS) -> list:
    """``[(lo, hi), ...]`` of the units in drawing order (what the vertex stage computes)."""
    s = int(unit_cells)
    out = []
    for n in range(layout.units):
        cx, cy = layout.count[0], layout.count[1]
        a = (n % cx, (n // cx) % cy, n // (cx * cy))
        lo, hi = [], []
        for k in range(3):
            m = a[k] if a[k] < layout.split[k] else layout.count[k] - 1 - (a[k] - layout.split[k])
            lo.append(max(layout.origin[k] + s * m, box.lo[k]))
            hi.append(min(layout.origin[k] + s * (m + 1), box.hi[k]))
        out.append((tuple(lo), tuple(hi)))
    return out


def _window_to_ndc(width: int, height: int) -> np.ndarray:
    """(3, 3): (x_window, y_window, 1) -> (x_ndc, y_ndc, 1)."""
    return np.array([[2.0 / width, 0.0, -1.0], [0.0, 2.0 / height, -1.0], [0.0, 0.0, 1.0]])


def frame_uniforms(grid_to_view: np.ndarray, projection: np.ndarray, width: int, height: int,
                   perspective: bool) -> dict:
    """Per-frame uniforms of the cast: ``near_index`` (3, 3) maps ``(x_window, y_window, 1)`` to
    the index-space point of that pixel on the near plane; perspective: ``near_view`` (its
    view-space point) and ``eye_index``; orthographic: ``ray_direction`` (index units per view
    unit, away from the observer) and ``exit_side`` (per axis +1 / -1: the face rays leave a box
    by; 0: edge-on faces); ``edge_on`` per axis (1: no slab test on it)."""
    g2v = np.asarray(grid_to_view, dtype=np.float64)
    v2g = np.linalg.inv(g2v)
    inv_proj = np.linalg.inv(np.asarray(projection, dtype=np.float64))
    ndc = _window_to_ndc(width, height)
    # the near-plane point of a pixel: inv_proj (x_ndc, y_ndc, -1, 1), divided by its w (affine in
    # the window coordinates when w does not depend on them: both of Camera's projections)
    lift = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    hom = inv_proj @ lift @ ndc  # (4, 3): (x_w, y_w, 1) -> homogeneous view point
    w_row = hom[3]
    if abs(w_row[0]) + abs(w_row[1]) > 1e-9 * abs(w_row[2]):
        raise ValueError("the projection's near plane is not affine in window coordinates")
    near_view = hom[:3] / w_row[2]
    near_index = (v2g[:3, :3] @ near_view) + np.outer(v2g[:3, 3], [0.0, 0.0, 1.0])
    out = {"near_index": near_index, "edge_on": np.zeros(3)}
    if perspective:
        out["near_view"] = near_view
        out["eye_index"] = v2g[:3, 3].copy()
    else:
        direction = v2g[:3, :3] @ np.array([0.0, 0.0, -1.0])
        edge = np.abs(direction) <= EDGE_ON_REL * np.linalg.norm(direction)
        direction = np.where(edge, 0.0, direction)
        out["ray_direction"] = direction
        out["exit_side"] = np.where(edge, 0, np.sign(direction)).astype(np.int64)
        out["edge_on"] = edge.astype(np.float64)
    return out
