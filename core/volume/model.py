"""The volume data model shared by every reader and renderer (thesis 2.1, 3.4).

* :class:`TetVolume` -- a tetrahedral mesh with one scalar per vertex, the input of every
  cell-projection renderer (HAPT, PT, PTINT, IPTINT) and of the reference ray caster.
* :class:`RegularVolume` -- a regular grid (dims, spacing, origin), kept as a grid so that a
  regular-grid renderer can use it directly; ``to_tets()`` splits it conformingly.
* :class:`CurvilinearVolume` -- a structured grid with explicit point positions (PLOT3D,
  VTK STRUCTURED_GRID); ``to_tets()`` likewise.
* :class:`TimeSeries` -- a sequence of scalar arrays on one mesh (or a sequence of meshes).

Conventions
-----------
* Positions are float32 ``(N, 3)``, tetrahedra int32 ``(M, 4)``, scalars float32 ``(N,)``.
* A tetrahedron ``(a, b, c, d)`` is *positively oriented* when
  ``det[b - a, c - a, d - a] > 0``.
* Face ``i`` of a tetrahedron is the face opposite its vertex ``i``; ``face_adjacency[t, i]``
  is the tetrahedron on the other side of that face, or ``-1`` on the boundary.
* Grid scalars are stored flat with x fastest (index ``i + nx * (j + ny * k)``), the order of
  VTK, PLOT3D, NRRD and raw files.
* Transfer functions are indexed by *normalised* scalars ``(s - lo) / (hi - lo)`` in [0, 1], where
  ``(lo, hi) = scalar_range`` (the original range of the data, kept through normalisation).
"""
from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from typing import Sequence

import numpy as np

from .errors import VolumeError
from .memory import TET_BYTES, check_memory
from .tetrahedralize import grid_to_tets

__all__ = ["VolumeError", "TetVolume", "RegularVolume", "CurvilinearVolume", "TimeSeries",
           "signed_volumes", "TET_FACES", "FLOAT32_MAX", "FLOAT32_SUSPICIOUS", "FLOAT32_CELL_RESOLUTION"]

# ---------------------------------------------------------------------------- valid values
#: What the renderers can hold (thesis 3.4): they work in float32 on the volume scaled into
#: [-1, 1] and on scalars normalised into [0, 1]. A coordinate or scalar beyond float32 is refused.
FLOAT32_MAX = float(np.finfo(np.float32).max)
#: Magnitudes above sqrt(float32 max) (1.8e19) load with a warning: their squares (lengths,
#: gradient magnitudes) overflow float32, and in real files they are corrupt bytes or fill values.
FLOAT32_SUSPICIOUS = float(np.sqrt(FLOAT32_MAX))
#: A cell whose longest edge is below this fraction of the volume's half-extent collapses in float32
#: once the volume is scaled into [-1, 1] (about 8 float32 steps at 1.0): such cells are dropped,
#: and a volume that is mostly such cells (one corrupt coordinate far away) is refused.
FLOAT32_CELL_RESOLUTION = 2.0 ** -20


def check_coordinates(values, what: str, source: str | None) -> None:
    """Refuse NaN, infinite and beyond-float32 coordinates (and extents); warn above
    :data:`FLOAT32_SUSPICIOUS`. ``values`` is any array of coordinates, spacings or corners."""
    where = _where(source)
    a = np.asarray(values)
    a = a.reshape(-1, a.shape[-1]) if a.ndim > 1 else a.reshape(-1, 1)
    if a.size == 0:
        return
    lo = a.min(axis=0).astype(np.float64)  # NaN and infinities show in the extremes
    hi = a.max(axis=0).astype(np.float64)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        finite = np.isfinite(a)
        raise VolumeError(f"{where}{int(np.count_nonzero(~finite.all(axis=1)))} {what} are NaN or infinite")
    big = float(max(np.abs(lo).max(), np.abs(hi).max()))
    if big > FLOAT32_MAX:
        raise VolumeError(f"{where}{what} reach {big:.3g}, beyond float32's range ({FLOAT32_MAX:.3g}) "
                          "in which the volume is rendered")
    extent = float((hi - lo).max())
    if extent > FLOAT32_MAX:
        raise VolumeError(f"{where}{what} span {extent:.3g}, beyond float32's range ({FLOAT32_MAX:.3g})")
    if big > FLOAT32_SUSPICIOUS:
        warnings.warn(f"{where}{what} reach {big:.3g}: suspicious (a corrupt value or a fill value?); "
                      "the volume is scaled into [-1, 1] for rendering", stacklevel=3)


def float32_scalars(values, source: str | None, *, mask_nonfinite: bool = False) -> np.ndarray:
    """The scalars as float32 (a copy only when the type changes), checked: NaN, infinite and
    beyond-float32 values are an error, or with ``mask_nonfinite`` replaced by the minimum of the
    others (a warning); magnitudes above :data:`FLOAT32_SUSPICIOUS` give a warning."""
    where = _where(source)
    a = np.asarray(values)
    if a.dtype == bool:
        a = a.astype(np.uint8)
    if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
        raise VolumeError(f"{where}scalars must be real numbers, got {a.dtype}")
    # min and max carry NaN and infinities: the whole-array masks are made only when they are bad
    lo, hi = (float(a.min()), float(a.max())) if a.size else (0.0, 0.0)
    if np.issubdtype(a.dtype, np.floating) and not (-FLOAT32_MAX <= lo and hi <= FLOAT32_MAX):
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(a) | (np.abs(a) > FLOAT32_MAX)
        if bad.any():
            n_bad = int(np.count_nonzero(bad))
            if not mask_nonfinite or bad.all():
                raise VolumeError(
                    f"{where}{n_bad} scalar values are NaN or infinite, or beyond float32's range"
                    + ("" if mask_nonfinite else " (ask to mask them to load anyway)"))
            warnings.warn(f"{where}{n_bad} non-finite scalars masked to the minimum", stacklevel=3)
            a = a.copy()
            a[bad] = a[~bad].min()
            lo, hi = float(a.min()), float(a.max())
    out = np.asarray(a, dtype=np.float32).reshape(-1)
    if out.size:
        big = max(abs(lo), abs(hi))
        if big > FLOAT32_SUSPICIOUS:
            warnings.warn(f"{where}scalar values reach {big:.3g}: suspicious (a corrupt value or a fill "
                          "value?); the transfer function spans the whole range", stacklevel=3)
    return out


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


def _where(source: str | None) -> str:
    return f"{source}: " if source else ""


def _collapsing_in_float32(positions, tets, longest, where: str) -> np.ndarray:
    """(M,) bool: tetrahedra smaller than :data:`FLOAT32_CELL_RESOLUTION` of the volume's
    half-extent, which collapse once the volume is scaled into [-1, 1] in float32 (thesis 3.4).
    A few are reported; a volume made mostly of them is refused (a corrupt coordinate far away)."""
    lo, hi = positions.min(axis=0).astype(np.float64), positions.max(axis=0).astype(np.float64)
    half = float((hi - lo).max()) / 2.0
    small = longest < half * FLOAT32_CELL_RESOLUTION
    n_small = int(np.count_nonzero(small))
    if n_small:
        p = positions.astype(np.float64)
        far = int(np.argmax(np.abs(p - np.median(p, axis=0)).max(axis=1)))
        what = (f"{n_small} of {len(tets)} tetrahedra are smaller than {FLOAT32_CELL_RESOLUTION:.2g} of "
                f"the volume's size (it spans {2 * half:.3g}; vertex {far} is farthest from the "
                f"others, at {positions[far].tolist()}): they collapse in float32 once the volume is scaled into "
                "[-1, 1] for rendering")
        if 2 * n_small > len(tets):
            raise VolumeError(f"{where}{what}; a coordinate is probably corrupt")
        warnings.warn(f"{where}{what}; dropped", stacklevel=3)
    return small


def _precision_hint(positions, longest) -> str:
    """Why every tetrahedron can have zero volume: float32 cannot resolve cells far from 0."""
    big = float(np.abs(positions.astype(np.float64)).max()) if positions.size else 0.0
    edge = float(longest.max()) if longest.size else 0.0
    if big > 0 and edge < big * FLOAT32_CELL_RESOLUTION:
        return (f" (the cells are at most {edge:.3g} across at coordinates up to {big:.3g}: float32 "
                "cannot resolve them there)")
    return ""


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


def _frame_scalars(scalars, n: int, source: str | None) -> np.ndarray:
    s = np.asarray(scalars)
    if s.shape != (n,):
        raise VolumeError(f"{_where(source)}expected {n} scalars, got shape {s.shape}")
    return float32_scalars(s, source)


def _normalized_scalars(scalars: np.ndarray, scalar_range) -> np.ndarray:
    """Scalars mapped to [0, 1] by ``scalar_range``, computed in float64 (no float32 overflow of
    ``s - lo`` for values near the float32 limits), returned as float32."""
    lo, hi = (float(x) for x in scalar_range)
    span = hi - lo if hi > lo else 1.0
    return np.clip((scalars.astype(np.float64) - lo) / span, 0.0, 1.0).astype(np.float32)


def _check_grid(dims, n_values: int, what: str, source: str | None) -> tuple[int, int, int]:
    """Three integers >= 2 (a volume needs a cell) whose product is ``n_values``."""
    try:
        dims = tuple(int(x) for x in dims)
    except (TypeError, ValueError):
        raise VolumeError(f"{_where(source)}grid dimensions must be three integers, got {dims!r}") from None
    if len(dims) != 3 or min(dims) < 1:
        raise VolumeError(f"{_where(source)}grid dimensions must be 3 positive integers, got {dims}")
    if min(dims) < 2:
        raise VolumeError(
            f"{_where(source)}a grid of {dims[0]}x{dims[1]}x{dims[2]} points has no cells: a volume "
            "needs at least 2 points along each axis")
    if int(np.prod(dims, dtype=np.int64)) != n_values:
        raise VolumeError(
            f"{_where(source)}{what}: grid {dims[0]}x{dims[1]}x{dims[2]} needs "
            f"{int(np.prod(dims, dtype=np.int64))} values, got {n_values}"
        )
    return dims  # type: ignore[return-value]


#: The 8 corners of the unit cube (x fastest) and its 6 faces as outward quads (counter-clockwise
#: seen from outside): -x, +x, -y, +y, -z, +z.
_BOX_CORNERS = np.array([[c & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)], dtype=np.float64)
_BOX_QUADS = np.array([[0, 4, 6, 2], [1, 3, 7, 5], [0, 1, 5, 4], [2, 6, 7, 3], [0, 2, 3, 1],
                       [4, 5, 7, 6]], dtype=np.int64)


@dataclass(eq=False)
class RegularVolume:
    """A regular grid: ``dims = (nx, ny, nz)`` points, ``spacing``, ``origin``, flat scalars (x
    fastest), kept as a grid (thesis 3.2: RPTINT positions each cell from its indices).

    Nothing per cell or per tetrahedron is stored: :attr:`n_tets` and :meth:`info` are computed,
    :meth:`boundary_surface` is the box (8 corners, 6 quads), and :meth:`to_tets` builds the
    5-tetrahedra-per-cell split only when a renderer that needs tetrahedra asks for it. Time steps
    on one grid are a :class:`TimeSeries` with this grid as ``mesh`` (:meth:`with_scalars`).
    ``normalized()`` gives the grid scaled into [-1, 1] with ``world = p * scale + center``, the
    same centre and scale as ``to_tets().normalized()``.
    """

    dims: tuple[int, int, int]
    spacing: tuple[float, float, float]
    origin: tuple[float, float, float]
    scalars: np.ndarray
    scalar_range: tuple[float, float] | None = None
    name: str = "volume"
    source: str | None = None
    field_name: str | None = None
    #: For a normalised copy: world = p * scale + center (see :meth:`normalized`).
    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    scale: float = 1.0

    def __post_init__(self):
        where = _where(self.source)
        self.scalars = float32_scalars(np.asarray(self.scalars).reshape(-1), self.source)
        self.dims = _check_grid(self.dims, self.scalars.size, "scalars", self.source)
        try:
            self.spacing = tuple(float(x) for x in self.spacing)
            self.origin = tuple(float(x) for x in self.origin)
        except (TypeError, ValueError):
            raise VolumeError(f"{where}spacing and origin must be numbers, got {self.spacing!r}, "
                              f"{self.origin!r}") from None
        if len(self.spacing) != 3 or len(self.origin) != 3:
            raise VolumeError(f"{where}spacing and origin need three values each, got "
                              f"{self.spacing}, {self.origin}")
        if not all(np.isfinite(self.spacing)) or max(abs(h) for h in self.spacing) > FLOAT32_MAX:
            raise VolumeError(f"{where}grid spacings must be finite in float32, got {self.spacing}")
        if min(self.spacing) <= 0:
            raise VolumeError(f"{where}grid spacings must be positive, got {self.spacing}")
        check_coordinates(self._corners64(), "grid corners", self.source)
        # the tetrahedra (to_tets) hold float32 positions in the data's coordinates
        lo, hi = self.bbox
        half = float((hi - lo).max()) / 2.0
        big = float(np.abs(self.bbox).max())
        h = min(self.spacing)
        if h < half * FLOAT32_CELL_RESOLUTION or h < big * FLOAT32_CELL_RESOLUTION:
            raise VolumeError(
                f"{where}grid spacing {h:.3g} is below float32's resolution for a volume spanning "
                f"{2 * half:.3g} at coordinates up to {big:.3g}: the grid points cannot be told apart "
                "(a corrupt spacing or origin?)")
        if self.scalar_range is None:
            self.scalar_range = (float(self.scalars.min()), float(self.scalars.max()))

    def _corners64(self) -> np.ndarray:
        extent = np.asarray(self.spacing) * (np.asarray(self.dims) - 1)
        return np.asarray(self.origin) + _BOX_CORNERS * extent

    # ------------------------------------------------------------------ sizes
    @property
    def n_vertices(self) -> int:
        """Grid points."""
        return int(np.prod(self.dims, dtype=np.int64))

    @property
    def n_cells(self) -> int:
        nx, ny, nz = self.dims
        return (nx - 1) * (ny - 1) * (nz - 1)

    @property
    def n_tets(self) -> int:
        """Tetrahedra of :meth:`to_tets` (five per cell; computed, not built)."""
        return 5 * self.n_cells

    @cached_property
    def bbox(self) -> np.ndarray:
        """(2, 3) float64 min and max corner, rounded to float32 like :meth:`point_positions`
        (so the normalisation equals that of ``to_tets()``)."""
        c = self._corners64().astype(np.float32).astype(np.float64)
        return np.stack([c.min(axis=0), c.max(axis=0)])

    @property
    def values(self) -> np.ndarray:
        """Scalars as a (nz, ny, nx) array (a view)."""
        nx, ny, nz = self.dims
        return self.scalars.reshape(nz, ny, nx)

    @cached_property
    def normalized_scalars(self) -> np.ndarray:
        """Scalars mapped to [0, 1] by :attr:`scalar_range` (the transfer function's domain)."""
        return _normalized_scalars(self.scalars, self.scalar_range)

    def point_positions(self) -> np.ndarray:
        """(nx*ny*nz, 3) float32 grid point positions, x fastest."""
        axes = [np.float64(o) + np.float64(h) * np.arange(n) for o, h, n in zip(self.origin, self.spacing, self.dims)]
        z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
        return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1).astype(np.float32)

    # ------------------------------------------------------------------ transforms
    def normalized(self) -> "RegularVolume":
        """The grid scaled into [-1, 1] about its bounding-box centre (thesis 3.4); scalars shared."""
        center, half = _normalisation(self.bbox)
        origin = (np.asarray(self.origin) - center) / half
        spacing = np.asarray(self.spacing) / half
        return dataclasses.replace(self, origin=tuple(origin.tolist()), spacing=tuple(spacing.tolist()),
                                   center=center, scale=half)

    def with_scalars(self, scalars, scalar_range: tuple[float, float] | None = None) -> "RegularVolume":
        """The same grid with other scalars (one time step of a :class:`TimeSeries`)."""
        s = _frame_scalars(scalars, self.n_vertices, self.source)
        rng = scalar_range or (float(s.min()), float(s.max()))
        return dataclasses.replace(self, scalars=s, scalar_range=rng)

    def same_grid(self, other) -> bool:
        """Whether ``other`` is a grid with the same points (dims, spacing, origin)."""
        return (isinstance(other, RegularVolume) and other.dims == self.dims
                and np.allclose(other.spacing, self.spacing, rtol=1e-6, atol=0)
                and np.allclose(other.origin, self.origin, rtol=0, atol=1e-6 * min(self.spacing)))

    def boundary_surface(self) -> tuple[np.ndarray, np.ndarray]:
        """``(vertices (8, 3) float32, quads (6, 4) int64)``: the grid's box, outward, in the
        data's coordinates."""
        lo, hi = self.bbox
        return (lo + _BOX_CORNERS * (hi - lo)).astype(np.float32), _BOX_QUADS.copy()

    def to_tets(self) -> TetVolume:
        """Five tetrahedra per cell with alternating parity, so faces conform (thesis 3.2,
        appendix C). Built on each call: the caller keeps it (it is ~100x the grid's memory)."""
        nx, ny, nz = self.dims
        check_memory(self.source, self.n_tets * TET_BYTES,
                     f"splitting the {nx}x{ny}x{nz} grid into {self.n_tets:,} tetrahedra")
        tv = TetVolume.from_arrays(
            self.point_positions(), grid_to_tets(self.dims), self.scalars, name=self.name,
            source=self.source, field_name=self.field_name, scalar_range=self.scalar_range,
            grid_dims=self.dims,
        )
        tv.center, tv.scale = np.asarray(self.center, dtype=np.float64), float(self.scale)
        return tv

    def info(self) -> dict:
        """The summary printed by ``python -m core.volume info`` (nothing is tetrahedralized:
        ``tetrahedra`` is what the 5-per-cell split gives, ``boundary_faces`` the box's quads)."""
        d = {
            "vertices": self.n_vertices,
            "cells": self.n_cells,
            "tetrahedra": self.n_tets,
            "degenerate_removed": 0,
            "reoriented": 0,
            "scalar_range": [float(self.scalar_range[0]), float(self.scalar_range[1])],
            "bbox": self.bbox.tolist(),
            "boundary_faces": len(_BOX_QUADS),
            "boundary_face_vertices": 4,
            "grid_dims": list(self.dims),
            "spacing": list(self.spacing),
            "origin": list(self.origin),
        }
        if self.field_name:
            d["field"] = self.field_name
        return d


@dataclass(eq=False)
class CurvilinearVolume:
    """A structured grid with explicit points (PLOT3D, VTK STRUCTURED_GRID), x fastest."""

    dims: tuple[int, int, int]
    positions: np.ndarray
    scalars: np.ndarray
    scalar_range: tuple[float, float] | None = None
    name: str = "volume"
    source: str | None = None
    field_name: str | None = None
    #: Optional per-point blanking (PLOT3D IBLANK): cells touching a 0 point are dropped.
    iblank: np.ndarray | None = None

    def __post_init__(self):
        positions = np.asarray(self.positions)
        self.dims = _check_grid(self.dims, positions.size // 3 if positions.size % 3 == 0 else -1,
                                "points", self.source)
        check_coordinates(positions.reshape(-1, 3), "grid point positions", self.source)
        self.positions = positions.astype(np.float32, copy=False).reshape(-1, 3)
        self.scalars = float32_scalars(np.asarray(self.scalars).reshape(-1), self.source)
        _check_grid(self.dims, self.scalars.size, "scalars", self.source)
        if self.scalar_range is None:
            self.scalar_range = (float(self.scalars.min()), float(self.scalars.max()))

    @property
    def n_vertices(self) -> int:
        return len(self.positions)

    def point_positions(self) -> np.ndarray:
        return self.positions

    def to_tets(self, **kwargs) -> TetVolume:
        """Five tetrahedra per hexahedral cell, alternating parity (conforming faces). A grid that
        folds over itself is refused (:func:`check_not_folded`)."""
        nx, ny, nz = self.dims
        n = 5 * (nx - 1) * (ny - 1) * (nz - 1)
        check_memory(self.source, n * TET_BYTES, f"splitting the {nx}x{ny}x{nz} grid into {n:,} tetrahedra")
        tets = grid_to_tets(self.dims, iblank=self.iblank)
        if len(tets) == 0:
            raise VolumeError(f"{_where(self.source)}every cell of the grid is blanked (IBLANK 0)")
        tv = TetVolume.from_arrays(
            self.positions, tets, self.scalars, name=self.name, source=self.source,
            field_name=self.field_name, scalar_range=self.scalar_range, grid_dims=self.dims,
            **kwargs,
        )
        check_not_folded(tv.reoriented, tv.n_tets, self.dims, self.source)
        return tv


#: A structured grid whose minority orientation exceeds this fraction of its tetrahedra is refused.
FOLDED_FRACTION = 0.01


def check_not_folded(inverted: int, total: int, dims, source: str | None) -> None:
    """A structured grid is a map from index space: in a valid grid every cell has the same
    orientation (all positive, or all negative for a left-handed grid). Cells of both
    orientations mean the grid folds over itself, so cells overlap and the scalar field has
    several values at one point -- most often dimensions read in the wrong order (40x32x32 read
    as 32x40x32 has the same number of points). More than :data:`FOLDED_FRACTION` of the cells
    on the minority side is refused; a few are accepted with a warning (a poor but usable grid)."""
    minority = min(inverted, total - inverted)
    if minority == 0:
        return
    d = "x".join(str(x) for x in dims)
    what = (f"the {d} grid folds over itself: {minority:,} of its {total:,} tetrahedra are oriented "
            "against the others")
    if minority > FOLDED_FRACTION * total:
        raise VolumeError(f"{_where(source)}{what}, so its cells overlap (are the dimensions in the "
                          "right order? the point count is the same in any order)")
    warnings.warn(f"{_where(source)}{what}; rendered as they are", stacklevel=3)


@dataclass(eq=False)
class TimeSeries:
    """Frames on one mesh or grid (``scalars[i]`` per frame) or a sequence of volumes (``volumes``).

    ``mesh`` is a :class:`TetVolume` or a :class:`RegularVolume` (time steps of a grid stay a
    grid). The scalar range is global over all frames, so one transfer function reads the same
    across time. :meth:`from_volumes` builds one from the volumes of a file sequence.
    """

    mesh: "TetVolume | RegularVolume | None" = None
    scalars: Sequence[np.ndarray] = ()
    volumes: Sequence = ()
    name: str = "series"

    def __post_init__(self):
        if (self.mesh is None) == (len(self.volumes) == 0):
            raise VolumeError("a time series needs either one mesh with scalar frames, or volumes")
        if self.mesh is not None and len(self.scalars) == 0:
            raise VolumeError(f"{_where(self.mesh.source)}a time series needs at least one frame")

    def __len__(self) -> int:
        return len(self.scalars) if self.mesh is not None else len(self.volumes)

    @cached_property
    def scalar_range(self) -> tuple[float, float]:
        arrays = self.scalars if self.mesh is not None else [v.scalars for v in self.volumes]
        lo = min(float(np.min(a)) for a in arrays)
        hi = max(float(np.max(a)) for a in arrays)
        return lo, hi

    @classmethod
    def from_volumes(cls, volumes, name: str | None = None) -> "TimeSeries":
        """One series from the volumes of a file sequence: frames on one mesh when every volume
        has the first one's points and cells (positions and tetrahedra equal, or the same grid),
        otherwise a sequence of volumes."""
        volumes = list(volumes)
        if not volumes:
            raise VolumeError("a time series needs at least one volume")
        v0 = volumes[0]
        name = name or v0.name
        if all(same_mesh(v0, v) for v in volumes[1:]):
            return cls(mesh=v0, scalars=[v.scalars for v in volumes], name=name)
        return cls(volumes=volumes, name=name)

    def frame(self, i: int):
        """Frame ``i`` (clamped) as a volume with the series' global scalar range."""
        i = int(np.clip(i, 0, len(self) - 1))
        if self.mesh is not None:
            return self.mesh.with_scalars(self.scalars[i], self.scalar_range)
        v = self.volumes[i]
        return v.with_scalars(v.scalars, self.scalar_range)


def same_mesh(a, b) -> bool:
    """Whether two volumes have the same points and cells, so one can carry the other's scalars:
    equal positions and tetrahedra (:class:`TetVolume`), or the same grid (:class:`RegularVolume`)."""
    if isinstance(a, RegularVolume) or isinstance(b, RegularVolume):
        return isinstance(a, RegularVolume) and a.same_grid(b)
    return (type(a) is type(b) and a.positions.shape == b.positions.shape
            and a.tets.shape == b.tets.shape and np.array_equal(a.positions, b.positions)
            and np.array_equal(a.tets, b.tets))
