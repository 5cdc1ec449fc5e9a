"""The tetrahedral volume (thesis 2.1, 3.4): one scalar per vertex, the input of every
cell-projection renderer (HAPT, PT, PTINT, IPTINT) and of the reference ray caster.

A tetrahedron ``(a, b, c, d)`` is *positively oriented* when ``det[b - a, c - a, d - a] > 0``;
face ``i`` of a tetrahedron is the face opposite its vertex ``i`` (:data:`TET_FACES`, outward);
``face_adjacency[t, i]`` is the tetrahedron on the other side of that face, or ``-1`` on the
boundary. Conventions shared with the grids: :mod:`.model`.
"""
from __future__ import annotations

import warnings
import dataclasses
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import VolumeError
from .validation import (_collapsing_in_float32, _frame_scalars, _precision_hint, _where,
                         check_coordinates, float32_scalars)

__all__ = ["TET_FACES", "signed_volumes", "TetVolume", "reduction_note"]

#: Local vertex indices of face ``i`` (the face opposite vertex ``i``), ordered so that the
#: face normal (right-hand rule) points *out* of a positively oriented tetrahedron.
TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]], dtype=np.int64)


def signed_volumes(positions: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Six times the signed volume of each tetrahedron, ``det[b-a, c-a, d-a]`` (float64)."""
    p = np.asarray(positions, dtype=np.float64)
    a, b, c, d = (p[tets[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a)


def _longest_tet_edges(positions: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """(M,) float64 longest edge length of each tetrahedron."""
    p = np.asarray(positions, dtype=np.float64)
    best = np.zeros(len(tets))
    for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)):
        np.maximum(best, np.linalg.norm(p[tets[:, i]] - p[tets[:, j]], axis=1), out=best)
    return best


@dataclass(eq=False)
class TetVolume:
    """A tetrahedral volume with per-vertex scalars (optionally gradients).

    Build one with :meth:`from_arrays`, which validates the input, drops zero-volume tetrahedra
    and reorients inverted ones (both counted in :attr:`degenerate_removed` and
    :attr:`reoriented`). Derived data (boundary faces, face adjacency, bounding box, longest edge)
    is computed on first use and cached.
    """

    positions: np.ndarray
    tets: np.ndarray
    scalars: np.ndarray
    scalar_range: tuple[float, float]
    gradients: np.ndarray | None = None
    name: str = "volume"
    source: str | None = None
    field_name: str | None = None
    degenerate_removed: int = 0
    reoriented: int = 0
    duplicates_removed: int = 0
    grid_dims: tuple[int, ...] | None = None
    #: For a normalised copy: world = positions * scale + center (see :meth:`normalized`).
    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    scale: float = 1.0
    #: Higher-order cells the reader reduced to their corner vertices, ``{"tetra10": count}``,
    #: and how many of their nodes (edge / face / body nodes) are no longer in the volume.
    reduced_cells: dict = field(default_factory=dict)
    dropped_nodes: int = 0

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(
        cls,
        positions,
        tets,
        scalars,
        *,
        name: str = "volume",
        source: str | None = None,
        field_name: str | None = None,
        scalar_range: tuple[float, float] | None = None,
        gradients=None,
        mask_nonfinite: bool = False,
        drop_degenerate: bool = True,
        grid_dims: tuple[int, ...] | None = None,
        degenerate_tolerance: float = 1e-10,
    ) -> "TetVolume":
        """Validate arrays and build a volume.

        * ``positions`` (N, 3) finite; ``tets`` (M, 4) with indices in [0, N); ``scalars`` (N,).
        * Non-finite scalars are an error unless ``mask_nonfinite``: then they are replaced by
          the minimum finite scalar (the transparent end of most transfer functions) and a
          warning is issued.
        * Tetrahedra with ``|6 V| <= degenerate_tolerance * e**3``, ``e`` the tetrahedron's own
          longest edge (a scale-free shape measure, so one corrupt coordinate elsewhere does not
          flag every cell), are dropped (counted); negatively oriented ones get two vertices
          swapped (counted). Thin but valid slivers (measure ~1e-7 at the blunt fin's wall) stay.
        * A tetrahedron on the same four vertices as an earlier one (a duplicated cell, in any
          vertex order) is dropped, counted in ``duplicates_removed`` and warned about: drawn
          twice it would double the opacity there, and its faces would pair with its twin's.
        """
        where = _where(source)
        pos = np.asarray(positions)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise VolumeError(f"{where}positions must be (N, 3), got shape {pos.shape}")
        check_coordinates(pos, "vertex positions", source)
        pos = pos.astype(np.float32, copy=False)
        t = np.asarray(tets)
        if t.ndim != 2 or t.shape[1] != 4:
            raise VolumeError(f"{where}tetrahedra must be (M, 4), got shape {t.shape}")
        if t.size and not np.issubdtype(t.dtype, np.integer):
            if not np.all(np.equal(np.mod(t, 1), 0)):
                raise VolumeError(f"{where}tetrahedron indices are not integers")
        t = t.astype(np.int64, copy=False)
        n = len(pos)
        if t.size and (t.min() < 0 or t.max() >= n):
            lo, hi = int(t.min()), int(t.max())
            raise VolumeError(
                f"{where}tetrahedron vertex index out of range: indices span [{lo}, {hi}] "
                f"but there are {n} vertices"
            )
        s = np.asarray(scalars)
        if s.ndim != 1 or len(s) != n:
            raise VolumeError(f"{where}expected {n} scalars (one per vertex), got shape {s.shape}")
        s = float32_scalars(s, source, mask_nonfinite=mask_nonfinite).copy()
        if len(t) == 0:
            raise VolumeError(f"{where}the volume has no tetrahedra")

        vol6 = signed_volumes(pos, t)
        longest = _longest_tet_edges(pos, t)
        degenerate = np.abs(vol6) <= degenerate_tolerance * longest ** 3
        if drop_degenerate:
            degenerate |= _collapsing_in_float32(pos, t, longest, where)
        removed = int(np.count_nonzero(degenerate)) if drop_degenerate else 0
        if drop_degenerate:
            t, vol6 = t[~degenerate], vol6[~degenerate]
        if len(t) == 0:
            raise VolumeError(f"{where}every tetrahedron has zero volume"
                              + _precision_hint(pos, longest))
        key = np.sort(t, axis=1)
        order = np.lexsort(key.T[::-1])
        twin = np.zeros(len(t), dtype=bool)
        twin[order[1:]] = np.all(key[order[1:]] == key[order[:-1]], axis=1)
        duplicates = int(np.count_nonzero(twin))
        if duplicates:
            warnings.warn(f"{where}{duplicates} duplicated tetrahedra (the same four vertices as "
                          "another) removed", stacklevel=2)
            t, vol6 = t[~twin], vol6[~twin]
        inverted = vol6 < 0
        t = t.copy()
        t[inverted, 2], t[inverted, 3] = t[inverted, 3], t[inverted, 2].copy()

        if scalar_range is None:
            scalar_range = (float(s.min()), float(s.max()))
        lo, hi = (float(x) for x in scalar_range)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise VolumeError(f"{where}scalar range must be finite with min <= max, got {scalar_range}")
        g = None
        if gradients is not None:
            g = np.asarray(gradients, dtype=np.float32)
            if g.shape != (n, 3):
                raise VolumeError(f"{where}gradients must be ({n}, 3), got {g.shape}")
        return cls(
            positions=np.ascontiguousarray(pos),
            tets=np.ascontiguousarray(t, dtype=np.int32),
            scalars=s,
            scalar_range=(float(scalar_range[0]), float(scalar_range[1])),
            gradients=g,
            name=name,
            source=source,
            field_name=field_name,
            degenerate_removed=removed,
            reoriented=int(np.count_nonzero(inverted)),
            duplicates_removed=duplicates,
            grid_dims=grid_dims,
        )

    # ------------------------------------------------------------------ sizes
    @property
    def n_vertices(self) -> int:
        return len(self.positions)

    @property
    def n_tets(self) -> int:
        return len(self.tets)

    # ------------------------------------------------------------------ derived, cached
    @cached_property
    def bbox(self) -> np.ndarray:
        """(2, 3) float64: min and max corner."""
        p = self.positions.astype(np.float64)
        return np.stack([p.min(axis=0), p.max(axis=0)])

    @cached_property
    def longest_edge(self) -> float:
        """Length of the longest tetrahedron edge."""
        return float(_longest_tet_edges(self.positions, self.tets).max())

    @cached_property
    def centroids(self) -> np.ndarray:
        """(M, 3) float32 tetrahedron centroids."""
        return self.positions[self.tets].mean(axis=1, dtype=np.float64).astype(np.float32)

    @cached_property
    def normalized_scalars(self) -> np.ndarray:
        """Scalars mapped to [0, 1] by :attr:`scalar_range` (the transfer function's domain)."""
        return _normalized_scalars(self.scalars, self.scalar_range)

    @cached_property
    def _faces(self):
        """All 4M faces as sorted vertex triples, with a grouping of equal faces."""
        m = self.n_tets
        faces = self.tets[:, TET_FACES].reshape(-1, 3).astype(np.int64)  # (4M, 3), outward
        key = np.sort(faces, axis=1)
        order = np.lexsort((key[:, 2], key[:, 1], key[:, 0]))
        sk = key[order]
        same_next = np.all(sk[1:] == sk[:-1], axis=1)
        return faces, order, same_next, m

    @cached_property
    def face_adjacency(self) -> np.ndarray:
        """(M, 4) int32: the tetrahedron across face ``i`` (opposite vertex ``i``), or -1."""
        faces, order, same_next, m = self._faces
        if same_next.size > 1 and np.any(same_next[1:] & same_next[:-1]):
            n_bad = int(np.count_nonzero(same_next[1:] & same_next[:-1]))
            raise VolumeError(
                f"{_where(self.source)}non-manifold mesh: {n_bad} faces are shared by more than "
                "two tetrahedra"
            )
        adj = np.full(4 * m, -1, dtype=np.int64)
        first = order[:-1][same_next]
        second = order[1:][same_next]
        adj[first] = second // 4
        adj[second] = first // 4
        return adj.reshape(m, 4).astype(np.int32)

    @cached_property
    def boundary_faces(self) -> np.ndarray:
        """(K, 3) int32 boundary triangles, oriented with outward normals."""
        faces = self._faces[0]
        return faces[self.face_adjacency.reshape(-1) < 0].astype(np.int32)

    @cached_property
    def boundary_face_tets(self) -> np.ndarray:
        """(K,) int32: the tetrahedron owning each boundary face (same order as boundary_faces)."""
        flat = np.flatnonzero(self.face_adjacency.reshape(-1) < 0)
        return (flat // 4).astype(np.int32)

    # ------------------------------------------------------------------ transforms
    def normalized(self) -> "TetVolume":
        """A copy centred on the bounding-box centre and scaled into [-1, 1] (thesis 3.4).

        ``world = positions * scale + center`` maps the copy back to the data's coordinates.
        Scalars, their range and the tetrahedra are shared (not copied).
        """
        center, half = _normalisation(self.bbox)
        pos = ((self.positions.astype(np.float64) - center) / half).astype(np.float32)
        grads = None if self.gradients is None else (self.gradients * half).astype(np.float32)
        return dataclasses.replace(self, positions=pos, gradients=grads, center=center, scale=half)

    def with_scalars(self, scalars, scalar_range: tuple[float, float] | None = None) -> "TetVolume":
        """The same mesh with other scalars (one time step of a :class:`TimeSeries`)."""
        s = _frame_scalars(scalars, self.n_vertices, self.source)
        rng = scalar_range or (float(s.min()), float(s.max()))
        return dataclasses.replace(self, scalars=s, scalar_range=rng, gradients=None)

    def boundary_surface(self) -> tuple[np.ndarray, np.ndarray]:
        """``(vertices (n, 3) float32, triangles (k, 3) int64)``: the boundary faces, outward, on
        their own vertices (the volume's other vertices dropped), in the data's coordinates."""
        faces = np.asarray(self.boundary_faces, dtype=np.int64)
        used, inverse = np.unique(faces.reshape(-1), return_inverse=True)
        return self.positions[used], inverse.reshape(-1, 3)

    def info(self) -> dict:
        """The summary printed by ``python -m core.volume info``."""
        d = {
            "vertices": self.n_vertices,
            "tetrahedra": self.n_tets,
            "degenerate_removed": self.degenerate_removed,
            "reoriented": self.reoriented,
            "duplicates_removed": self.duplicates_removed,
            "scalar_range": [float(self.scalar_range[0]), float(self.scalar_range[1])],
            "bbox": self.bbox.tolist(),
            "boundary_faces": int(len(self.boundary_faces)),
        }
        if self.field_name:
            d["field"] = self.field_name
        if self.grid_dims is not None:
            d["grid_dims"] = list(self.grid_dims)
        if self.reduced_cells:
            d["reduced_cells"] = dict(self.reduced_cells)
            d["dropped_nodes"] = int(self.dropped_nodes)
        return d

    def reduction_note(self) -> str:
        """One sentence on the higher-order cells reduced to their corners ('' when none)."""
        return reduction_note(self.reduced_cells, self.dropped_nodes)


def reduction_note(reduced_cells: dict, dropped_nodes: int) -> str:
    """'1,200 tetra10 cells reduced to their corner vertices (1,850 nodes dropped)' or ''."""
    if not reduced_cells:
        return ""
    cells = ", ".join(f"{n:,} {kind}" for kind, n in sorted(reduced_cells.items()))
    return (f"{cells} cells reduced to their corner vertices ({dropped_nodes:,} nodes dropped: "
            "the renderers interpolate linearly)")


def _normalisation(bbox) -> tuple[np.ndarray, float]:
    """(centre, half of the largest extent) mapping a bounding box into [-1, 1] (thesis 3.4)."""
    lo, hi = np.asarray(bbox, dtype=np.float64)
    return (lo + hi) / 2.0, float((hi - lo).max()) / 2.0 or 1.0


def _normalized_scalars(scalars: np.ndarray, scalar_range) -> np.ndarray:
    """Scalars mapped to [0, 1] by ``scalar_range``, computed in float64 (no float32 overflow of
    ``s - lo`` for values near the float32 limits), returned as float32."""
    lo, hi = (float(x) for x in scalar_range)
    span = hi - lo if hi > lo else 1.0
    return np.clip((scalars.astype(np.float64) - lo) / span, 0.0, 1.0).astype(np.float32)
