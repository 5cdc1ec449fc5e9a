"""RPTINT's bricks: early discard of transparent cells and volumes larger than the GPU budget
(thesis 3.2 "Vertex and Fragment Shaders": "tetrahedra with all vertices defined with zero
opacity ... are discarded, that is, they are not sent down the algorithm's pipeline").

* **Bricks** of ``B x B x B`` cells carry the minimum and maximum of their points' scalars
  (:func:`brick_ranges`, computed once per scalar field). For a transfer function, a brick whose
  whole range has zero attenuation and holds no iso-value (``core.render.common.transparent_tets``)
  is not drawn; visible bricks that follow each other along x are drawn as one box
  (:func:`draw_boxes`). The thesis discards per tetrahedron; per brick the test costs
  nothing per frame on the GPU and a few microseconds per brick on the CPU. Inside the
  visible bricks the orthographic cell path also drops each cell whose 8 corner scalars lie
  outside the TF's attenuation range (:func:`opaque_range`, tested in the vertex stage: its
  triangle collapses to a point, no fragment).
* **Memory bricks** (:func:`memory_bricks`): when the scalars do not fit the budget (or a
  dimension exceeds the largest 3-D texture), the grid is cut into boxes of whole bricks, each
  uploaded in turn into one texture (with a one-point apron for the gradients) and drawn.

Order: memory bricks, then brick rows and runs, then cells, each level with the per-axis rule of
:mod:`.rptint_order` (boxes aligned to a partition of the axes, sequences monotone towards the
observer), so drawing box after box is the grid's visibility order with the discarded cells left
out.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .rptint_order import Box, Observer, axis_sequence, partition_split

#: Cells per brick edge (early discard granularity).
BRICK_CELLS = 8


def opaque_range(table: np.ndarray, tf_samples: int) -> tuple[float, float]:
    """``(lo, hi)``: normalised scalars outside which the transfer function ``table`` (N, 4) has
    zero attenuation, looked up in a texture of ``tf_samples`` entries (linearly filtered or
    nearest): a cell whose corner scalars all lie below ``lo`` or all above ``hi`` is fully
    transparent (its five tetrahedra's field stays within its corners' range) and the vertex
    stage does not draw it (the thesis's discard per cell, ``rptint.vert`` CELL). Conservative
    by one texture entry beyond the last transparent table entry; no attenuation anywhere:
    ``(2, -1)`` (every cell transparent)."""
    tau = np.asarray(table)[:, 3]
    n = len(tau)
    opaque = np.flatnonzero(tau > 0)
    if len(opaque) == 0:
        return 2.0, -1.0
    step = 1.0 / max(int(tf_samples) - 1, 1)
    return float((opaque[0] - 1) / (n - 1) - step), float((opaque[-1] + 1) / (n - 1) + step)


def _window_extremes(values: np.ndarray, axis: int, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Min and max along ``axis`` over the point windows ``[m b, (m + 1) b]`` (inclusive: a
    brick of b cells has b + 1 points per axis; neighbouring windows share their end point)."""
    n = values.shape[axis]
    starts = np.arange(0, n - 1, b)
    lo = np.minimum.reduceat(values, starts, axis=axis)
    hi = np.maximum.reduceat(values, starts, axis=axis)
    ends = starts[:-1] + b  # the shared end point of every window but the last (which reaches n - 1)
    if len(ends):
        edge = np.take(values, ends, axis=axis)
        head = [slice(None)] * values.ndim
        head[axis] = slice(0, len(ends))
        head = tuple(head)
        lo[head] = np.minimum(lo[head], edge)
        hi[head] = np.maximum(hi[head], edge)
    return lo, hi


def brick_ranges(values: np.ndarray, b: int = BRICK_CELLS) -> tuple[np.ndarray, np.ndarray]:
    """Per brick of ``b`` cells per axis: the min and max of the scalars ``values`` (nz, ny, nx)
    over its points, as (nbz, nby, nbx) arrays of ``values``' type."""
    v = np.asarray(values)
    lo, hi = v, v
    for axis in (2, 1, 0):
        lo = _window_extremes(lo, axis, b)[0]
        hi = _window_extremes(hi, axis, b)[1]
    return lo, hi


@dataclass(frozen=True)
class MemoryBrick:
    """Cells ``cell_lo <= c < cell_hi`` whose points (with a one-point apron for central
    differences, clamped to the grid) ``point_lo <= p < point_hi`` sit in one texture."""

    cell_lo: tuple
    cell_hi: tuple
    point_lo: tuple
    point_hi: tuple

    @property
    def points(self) -> tuple:
        """Texels (x, y, z) of its texture."""
        return tuple(np.subtract(self.point_hi, self.point_lo).tolist())

    n_points = property(lambda self: int(np.prod(self.points)), doc="Texels of its texture.")


def _texture_box(cell_lo, cell_hi, dims) -> MemoryBrick:
    plo = tuple(max(int(c) - 1, 0) for c in cell_lo)
    phi = tuple(min(int(c) + 2, int(n)) for c, n in zip(cell_hi, dims))
    return MemoryBrick(tuple(int(c) for c in cell_lo), tuple(int(c) for c in cell_hi), plo, phi)


def memory_bricks(dims, bytes_per_point: int, room: int, max_extent: int,
                  b: int = BRICK_CELLS) -> list[MemoryBrick]:
    """Cut the grid's cells into boxes of whole bricks whose textures fit ``room`` bytes and
    ``max_extent`` texels per axis: one box (the whole grid) when it fits; otherwise the x and
    y extents are capped by ``max_extent`` (halved until a layer of bricks fits ``room``) and the
    z extent by what is left of ``room``. Raises ValueError when not even one brick fits."""
    cells = [int(n) - 1 for n in dims]
    whole = _texture_box((0, 0, 0), cells, dims)
    if whole.n_points * bytes_per_point <= room and max(whole.points) <= max_extent:
        return [whole]
    span = [min(c, max(b, (max_extent - 3) // b * b)) for c in cells]

    def z_span(sx, sy) -> int:  # whole-brick z extent whose texture fits room and max_extent
        z = min(room // ((sx + 3) * (sy + 3) * bytes_per_point) - 3, max_extent - 3)
        return cells[2] if z >= cells[2] else z // b * b

    while z_span(span[0], span[1]) < min(b, cells[2]):
        if max(span[0], span[1]) <= b:
            raise ValueError(f"a brick of {b}x{b}x{b} cells needs {(b + 3) ** 3 * bytes_per_point:,} "
                             f"bytes; the budget leaves {room:,}")
        a = 0 if span[0] >= span[1] else 1  # halve the larger of x, y (whole bricks)
        span[a] = max(b, span[a] // 2 // b * b)
    span[2] = z_span(span[0], span[1])
    out = []
    for z0 in range(0, cells[2], span[2]):
        for y0 in range(0, cells[1], span[1]):
            for x0 in range(0, cells[0], span[0]):
                lo = (x0, y0, z0)
                hi = tuple(min(a + s, n) for a, s, n in zip(lo, span, cells))
                out.append(_texture_box(lo, hi, dims))
    return out


def order_memory_bricks(bricks: list[MemoryBrick], observer: Observer) -> list[MemoryBrick]:
    """The memory bricks (a partition of the cells into a grid of boxes) in visibility order."""
    if len(bricks) <= 1:
        return list(bricks)
    edges = [np.unique([c for br in bricks for c in (br.cell_lo[a], br.cell_hi[a])]) for a in range(3)]
    keys = []
    for br in bricks:
        key = []
        for a in (2, 1, 0):  # z outermost, as the cells
            m = int(np.searchsorted(edges[a], br.cell_lo[a]))
            seq = axis_sequence(len(edges[a]) - 1, partition_split(edges[a], observer, a))
            key.append(int(np.flatnonzero(seq == m)[0]))
        keys.append(tuple(key))
    return [bricks[i] for i in sorted(range(len(bricks)), key=lambda i: keys[i])]


def draw_boxes(visible: np.ndarray, cell_lo, cell_hi, observer: Observer, b: int = BRICK_CELLS,
               odd: bool = False) -> list[Box]:
    """The boxes that draw the visible bricks of cells ``cell_lo <= c < cell_hi`` (a memory brick
    or a clipping box, in cells) in visibility order.

    ``visible`` (nbz, nby, nbx) bool over the whole grid's bricks. All visible: one box. Otherwise
    per brick row (bz, by) in traversal order, the runs of consecutive visible bricks along x,
    each one box, ordered by their last brick's place in the x sequence (a run holding the
    observer's brick is drawn after the row's other runs, the cells inside it ordered by the
    box's own split). ``odd``: each box split further so its x and y extents are odd
    (:meth:`Box.odd_boxes`, the orthographic index pattern)."""
    lo = np.asarray(cell_lo, dtype=np.int64)
    hi = np.asarray(cell_hi, dtype=np.int64)
    if np.any(hi <= lo):
        return []
    blo = lo // b
    bhi = (hi - 1) // b + 1
    sub = visible[blo[2]:bhi[2], blo[1]:bhi[1], blo[0]:bhi[0]]
    boxes: list[Box] = []
    if sub.all():
        boxes = [Box.of(lo, hi, observer)]
    elif sub.any():
        def cell_edges(axis):
            e = np.arange(blo[axis], bhi[axis] + 1) * b
            e[0], e[-1] = lo[axis], hi[axis]
            return e

        ex, ey, ez = cell_edges(0), cell_edges(1), cell_edges(2)
        seq = [axis_sequence(len(e) - 1, partition_split(e, observer, a)) for a, e in enumerate((ex, ey, ez))]
        rank_x = np.empty(len(ex) - 1, dtype=np.int64)
        rank_x[seq[0]] = np.arange(len(ex) - 1)
        for z in seq[2]:
            for y in seq[1]:
                row = sub[z, y]
                if not row.any():
                    continue
                # runs of consecutive visible bricks along x
                padded = np.concatenate([[False], row, [False]])
                starts = np.flatnonzero(padded[1:] & ~padded[:-1])
                stops = np.flatnonzero(~padded[1:] & padded[:-1])
                runs = sorted(zip(starts, stops), key=lambda r: rank_x[r[0]:r[1]].max())
                for x0, x1 in runs:
                    boxes.append(Box.of((ex[x0], ey[y], ez[z]), (ex[x1], ey[y + 1], ez[z + 1]), observer))
    if odd:
        boxes = [o for bx in boxes for o in bx.odd_boxes(observer)]
    return boxes


def draw_plan(bricks: list[MemoryBrick], visible: np.ndarray, cell_lo, cell_hi, observer: Observer,
              b: int = BRICK_CELLS, odd: bool = False) -> list[tuple[MemoryBrick, list[Box]]]:
    """What a frame draws: the memory bricks in visibility order, each with the boxes of its
    visible bricks within the cells ``cell_lo <= c < cell_hi`` (the clipping box), empty ones
    left out."""
    plan = []
    for brick in order_memory_bricks(bricks, observer):
        lo = np.maximum(np.asarray(cell_lo), brick.cell_lo)
        hi = np.minimum(np.asarray(cell_hi), brick.cell_hi)
        boxes = draw_boxes(visible, lo, hi, observer, b, odd=odd)
        if boxes:
            plan.append((brick, boxes))
    return plan
