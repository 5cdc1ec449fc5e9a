"""RPTINT's visibility order of a regular grid, without sorting (thesis 3.2 "Cell Sorting").

A regular grid is "implicitly sorted as a 3D array": the back-to-front order of its cells comes
from where the observer is, axis by axis, in the grid's index space (cell ``i`` spans
``[i, i + 1]``; the map from index space to the world is affine, and the side of a plane a
point lies on does not change under an affine map, so every test below is made there):

* **orthographic** (the thesis): with the viewing vector ``v`` pointing to the observer, a
  positive ``v_x`` means ascending ``i``, a negative one descending; likewise ``j``, ``k``;
  8 traversal orders in all, and the nesting of the three loops does not matter;
* **perspective** (the eye at index-space position ``e``): per axis, the cells below the eye's
  cell ascending, the cells above it descending, the eye's own cell last. Lexicographic nesting
  of three such sequences (``k`` outer, ``i`` inner) puts every cell after the face-neighbour
  behind it, for every axis, so it is a topological order of the grid's "behind" relation over
  shared faces; the grid is convex, so such an order is a visibility order (Williams' MPVO).

Both are the same rule written once: ``split`` = how many cells of an axis are traversed
ascending before the rest are traversed descending (all of them, none, or the cells below the
eye), :func:`axis_split`. It holds at every level of a hierarchy of boxes aligned to a
partition of the axes (memory bricks, brick runs, cells: :func:`partition_split`), because each
level's sequences are monotone towards the observer too.

Inside a cell the five tetrahedra of ``core.volume.tetrahedralize.FIVE_TET_TEMPLATES`` (the
central one first, then one per corner of the other parity, tip first) are drawn as: the corner
tetrahedra behind the central one, the central one, the corner tetrahedra in front of it
(:func:`behind_central`). A corner tetrahedron shares one face with the central one and none
with the others, so this respects every face inside the cell.

:func:`tet_sequence` expands a list of boxes into the full order of the tetrahedra of
:func:`core.volume.tetrahedralize.grid_to_tets` (the indices of ``RegularVolume.to_tets()``), with
the same formulas as the vertex stage (``gpu_shaders/rptint.vert``): the tests check it face by
face against the geometry.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..volume.tetrahedralize import _CORNERS, FIVE_TET_TEMPLATES

#: (2, 4) for each parity: the corner (0-7) at the tip of corner tetrahedra 1-4
TIPS = FIVE_TET_TEMPLATES[:, 1:, 0]
#: (2, 4, 3) the index-space normal of the face a corner tetrahedron shares with the central one,
#: pointing to its tip: the face through the tip's three neighbours, ``sigma . x = |tip| - 1``
#: with ``sigma_a = +1`` where the tip's coordinate is 1, else -1, in cell-local coordinates
FACE_NORMALS = np.where(_CORNERS[TIPS] == 1, 1.0, -1.0)
#: (2, 4) the plane offset ``|tip| - 1`` of those faces (cell-local coordinates)
FACE_OFFSETS = _CORNERS[TIPS].sum(axis=-1).astype(np.float64) - 1.0


@dataclass(frozen=True)
class Observer:
    """Where the observer is, in the grid's index space.

    ``eye``: the perspective eye's index-space position (cell ``i`` spans ``[i, i + 1]``), or
    None for orthographic; ``toward``: the viewing vector (index space) pointing to the observer
    (orthographic; for perspective it is the direction to the eye from the grid's centre, unused).
    """

    toward: np.ndarray
    eye: np.ndarray | None = None

    @classmethod
    def of_view(cls, grid_to_view, perspective: bool) -> "Observer":
        """From the map of index space to view space (any affine view, e.g. with an object's
        non-uniform scale in it): the eye is the view-space origin, the orthographic viewing
        vector the view's +z, both taken back to index space."""
        m = np.linalg.inv(np.asarray(grid_to_view, dtype=np.float64))
        if perspective:
            return cls(toward=np.zeros(3), eye=m[:3, 3].copy())
        return cls(toward=m[:3, 2].copy())

    @property
    def perspective(self) -> bool:
        return self.eye is not None

    def eye_cell(self, axis: int) -> float:
        """The index of the cell the observer is in along ``axis`` (+-inf for orthographic:
        beyond the top end when the viewing vector points up the axis)."""
        if self.eye is not None:
            return float(np.floor(self.eye[axis]))
        return np.inf if self.toward[axis] >= 0 else -np.inf


def partition_split(edges, observer: Observer, axis: int) -> int:
    """Of the intervals ``[edges[m], edges[m + 1])`` partitioning an axis, how many lie wholly
    below the observer's cell: they are traversed ascending, the others descending (the one
    holding the observer's cell last)."""
    c = observer.eye_cell(axis)
    ends = np.asarray(edges[1:], dtype=np.float64)
    return int(np.count_nonzero(ends <= c))


def axis_split(lo: int, hi: int, observer: Observer, axis: int) -> int:
    """:func:`partition_split` for the cells ``lo .. hi - 1`` of one axis."""
    return partition_split(np.arange(lo, hi + 1), observer, axis)


def axis_sequence(n: int, split: int) -> np.ndarray:
    """Positions ``0 .. n - 1`` in traversal order: ``0 .. split - 1``, then ``n - 1`` down to
    ``split`` (the formula of the vertex stage)."""
    a = np.arange(n)
    return np.where(a < split, a, n - 1 - (a - split))


@dataclass(frozen=True)
class Box:
    """Cells ``lo <= (i, j, k) < hi`` drawn in one call, and per axis the number of cells
    traversed ascending (``split``)."""

    lo: tuple
    hi: tuple
    split: tuple

    @property
    def size(self) -> tuple:
        return tuple(int(b - a) for a, b in zip(self.lo, self.hi))

    @property
    def cells(self) -> int:
        return int(np.prod(self.size))

    @classmethod
    def of(cls, lo, hi, observer: Observer) -> "Box":
        lo = tuple(int(x) for x in lo)
        hi = tuple(int(x) for x in hi)
        return cls(lo, hi, tuple(axis_split(lo[a], hi[a], observer, a) for a in range(3)))

    def start_parity(self) -> int:
        """Parity ``(i + j + k) % 2`` of the box's first cell in traversal order."""
        first = [self.lo[a] if self.split[a] > 0 else self.hi[a] - 1 for a in range(3)]
        return int(sum(first) % 2)

    def odd_boxes(self, observer: Observer) -> list["Box"]:
        """This box as up to four boxes in traversal order whose x and y extents are odd, so the
        parity of the cells alternates along the draw (cell ``n`` of a box has parity
        ``(n + start) % 2``; the orthographic index pattern relies on it). An even extent loses
        its top layer to a box of its own, drawn before the rest when the top layer is not the
        last in the axis's sequence (split < n - 1), else after."""
        boxes = [self]
        for axis in (0, 1):
            out = []
            for b in boxes:
                n = b.size[axis]
                if n % 2 == 1:
                    out.append(b)
                    continue
                top_hi = list(b.hi)
                rest_hi = list(b.hi)
                rest_hi[axis] -= 1
                top_lo = list(b.lo)
                top_lo[axis] = b.hi[axis] - 1
                rest = Box.of(b.lo, rest_hi, observer)
                top = Box.of(top_lo, top_hi, observer)
                out += [rest, top] if b.split[axis] >= n - 1 else [top, rest]
            boxes = out
        return boxes

    def cell_sequence(self) -> np.ndarray:
        """(cells, 3) int64 cell indices (i, j, k) in the vertex stage's traversal order."""
        nx, ny, nz = self.size
        n = np.arange(self.cells)
        a = np.stack([n % nx, (n // nx) % ny, n // (nx * ny)], axis=1)
        out = np.empty_like(a)
        for axis in range(3):
            out[:, axis] = self.lo[axis] + axis_sequence(self.size[axis], self.split[axis])[a[:, axis]]
        return out


def behind_central(observer: Observer, cells=None, parity=None) -> np.ndarray:
    """(..., 4) bool: whether corner tetrahedron 1-4 of a cell lies behind its central
    tetrahedron, i.e. the observer is on the far side of their shared face from the tip.

    Orthographic: (2, 4) for the two parities (the basis hexahedra). Perspective: ``cells``
    (N, 3) and their ``parity`` (N,) give (N, 4)."""
    if not observer.perspective:
        return np.einsum("pta,a->pt", FACE_NORMALS, observer.toward) < 0
    cells = np.asarray(cells, dtype=np.float64)
    parity = np.asarray(parity, dtype=np.int64)
    rel = observer.eye[None, :] - cells  # the eye in each cell's local coordinates
    side = np.einsum("nta,na->nt", FACE_NORMALS[parity], rel) - FACE_OFFSETS[parity]
    return side < 0


def within_cell_order(behind: np.ndarray) -> np.ndarray:
    """(..., 5) the five tetrahedra (0 = central) in drawing order from :func:`behind_central`:
    the corner tetrahedra behind the central one (in index order), the central one, the others."""
    behind = np.asarray(behind, dtype=bool)
    # key: behind corners 0, central 1, front corners 2; stable within each group
    key = np.concatenate([np.ones(behind.shape[:-1] + (1,)), np.where(behind, 0.0, 2.0)], axis=-1)
    return np.argsort(key, axis=-1, kind="stable")


def tet_sequence(boxes, dims, observer: Observer) -> np.ndarray:
    """The indices of :func:`core.volume.tetrahedralize.grid_to_tets` (``5 * cell + t``, cell
    ``i + (nx - 1) * (j + (ny - 1) * k)``) in the order the boxes draw them."""
    ncx, ncy = int(dims[0]) - 1, int(dims[1]) - 1
    out = []
    for box in boxes:
        cells = box.cell_sequence()
        parity = cells.sum(axis=1) % 2
        if observer.perspective:
            order = within_cell_order(behind_central(observer, cells, parity))
        else:
            order = within_cell_order(behind_central(observer))[parity]
        flat = cells[:, 0] + ncx * (cells[:, 1] + ncy * cells[:, 2])
        out.append((5 * flat[:, None] + order).reshape(-1))
    return np.concatenate(out) if out else np.zeros(0, dtype=np.int64)
