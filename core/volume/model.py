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

import warnings
from dataclasses import dataclass, field
from functools import cached_property
from typing import Sequence

import numpy as np


class VolumeError(ValueError):
    """Bad volume input. The message names the file (when there is one) and what is wrong."""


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
        pos = pos.astype(np.float32, copy=False)
        if not np.all(np.isfinite(pos)):
            bad = int(np.count_nonzero(~np.isfinite(pos).all(axis=1)))
            raise VolumeError(f"{where}{bad} vertex positions are NaN or infinite")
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
        s = s.astype(np.float32, copy=True)
        finite = np.isfinite(s)
        if not finite.all():
            bad = int(np.count_nonzero(~finite))
            if not mask_nonfinite or not finite.any():
                raise VolumeError(
                    f"{where}{bad} scalar values are NaN or infinite"
                    + ("" if mask_nonfinite else " (ask to mask them to load anyway)")
                )
            warnings.warn(f"{where}{bad} non-finite scalars masked to the minimum", stacklevel=2)
            s[~finite] = s[finite].min()
        if len(t) == 0:
            raise VolumeError(f"{where}the volume has no tetrahedra")

        vol6 = signed_volumes(pos, t)
        degenerate = np.abs(vol6) <= degenerate_tolerance * _longest_tet_edges(pos, t) ** 3
        removed = int(np.count_nonzero(degenerate)) if drop_degenerate else 0
        if drop_degenerate:
            t, vol6 = t[~degenerate], vol6[~degenerate]
        if len(t) == 0:
            raise VolumeError(f"{where}every tetrahedron has zero volume")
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
        lo, hi = self.scalar_range
        span = hi - lo if hi > lo else 1.0
        return np.clip((self.scalars - lo) / span, 0.0, 1.0).astype(np.float32)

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
        lo, hi = self.bbox
        center = (lo + hi) / 2.0
        half = float((hi - lo).max()) / 2.0 or 1.0
        pos = ((self.positions.astype(np.float64) - center) / half).astype(np.float32)
        grads = None if self.gradients is None else (self.gradients * half).astype(np.float32)
        return TetVolume(
            positions=pos,
            tets=self.tets,
            scalars=self.scalars,
            scalar_range=self.scalar_range,
            gradients=grads,
            name=self.name,
            source=self.source,
            field_name=self.field_name,
            degenerate_removed=self.degenerate_removed,
            reoriented=self.reoriented,
            duplicates_removed=self.duplicates_removed,
            grid_dims=self.grid_dims,
            center=center,
            scale=half,
        )

    def with_scalars(self, scalars, scalar_range: tuple[float, float] | None = None) -> "TetVolume":
        """The same mesh with other scalars (one time step of a :class:`TimeSeries`)."""
        s = np.asarray(scalars, dtype=np.float32)
        if s.shape != (self.n_vertices,):
            raise VolumeError(
                f"{_where(self.source)}expected {self.n_vertices} scalars, got shape {s.shape}"
            )
        rng = scalar_range or (float(s.min()), float(s.max()))
        return TetVolume(
            positions=self.positions, tets=self.tets, scalars=s, scalar_range=rng,
            gradients=None, name=self.name, source=self.source, field_name=self.field_name,
            degenerate_removed=self.degenerate_removed, reoriented=self.reoriented,
            duplicates_removed=self.duplicates_removed,
            grid_dims=self.grid_dims, center=self.center, scale=self.scale,
        )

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
        return d


def _check_grid(dims, n_values: int, what: str, source: str | None) -> tuple[int, int, int]:
    dims = tuple(int(x) for x in dims)
    if len(dims) != 3 or min(dims) < 1:
        raise VolumeError(f"{_where(source)}grid dimensions must be 3 positive integers, got {dims}")
    if int(np.prod(dims)) != n_values:
        raise VolumeError(
            f"{_where(source)}{what}: grid {dims[0]}x{dims[1]}x{dims[2]} needs {int(np.prod(dims))} "
            f"values, got {n_values}"
        )
    return dims  # type: ignore[return-value]


@dataclass(eq=False)
class RegularVolume:
    """A regular grid: ``dims = (nx, ny, nz)``, ``spacing``, ``origin``, flat scalars (x fastest)."""

    dims: tuple[int, int, int]
    spacing: tuple[float, float, float]
    origin: tuple[float, float, float]
    scalars: np.ndarray
    scalar_range: tuple[float, float] | None = None
    name: str = "volume"
    source: str | None = None
    field_name: str | None = None

    def __post_init__(self):
        self.scalars = np.asarray(self.scalars, dtype=np.float32).reshape(-1)
        self.dims = _check_grid(self.dims, self.scalars.size, "scalars", self.source)
        if not np.all(np.isfinite(self.scalars)):
            raise VolumeError(f"{_where(self.source)}scalars contain NaN or infinite values")
        if self.scalar_range is None:
            self.scalar_range = (float(self.scalars.min()), float(self.scalars.max()))

    @property
    def values(self) -> np.ndarray:
        """Scalars as a (nz, ny, nx) array (a view)."""
        nx, ny, nz = self.dims
        return self.scalars.reshape(nz, ny, nx)

    def point_positions(self) -> np.ndarray:
        """(nx*ny*nz, 3) float32 grid point positions, x fastest."""
        nx, ny, nz = self.dims
        axes = [np.float64(o) + np.float64(h) * np.arange(n) for o, h, n in zip(self.origin, self.spacing, self.dims)]
        z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
        return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1).astype(np.float32)

    def to_tets(self) -> TetVolume:
        """Five tetrahedra per cell with alternating parity, so faces conform (thesis 3.2, appendix C)."""
        from .tetrahedralize import grid_to_tets

        return TetVolume.from_arrays(
            self.point_positions(), grid_to_tets(self.dims), self.scalars, name=self.name,
            source=self.source, field_name=self.field_name, scalar_range=self.scalar_range,
            grid_dims=self.dims,
        )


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
        self.positions = np.asarray(self.positions, dtype=np.float32).reshape(-1, 3)
        self.scalars = np.asarray(self.scalars, dtype=np.float32).reshape(-1)
        self.dims = _check_grid(self.dims, len(self.positions), "points", self.source)
        _check_grid(self.dims, self.scalars.size, "scalars", self.source)
        if self.scalar_range is None:
            fin = self.scalars[np.isfinite(self.scalars)]
            self.scalar_range = (float(fin.min()), float(fin.max())) if fin.size else (0.0, 1.0)

    def point_positions(self) -> np.ndarray:
        return self.positions

    def to_tets(self, **kwargs) -> TetVolume:
        """Five tetrahedra per hexahedral cell, alternating parity (conforming faces)."""
        from .tetrahedralize import grid_to_tets

        tets = grid_to_tets(self.dims, iblank=self.iblank)
        return TetVolume.from_arrays(
            self.positions, tets, self.scalars, name=self.name, source=self.source,
            field_name=self.field_name, scalar_range=self.scalar_range, grid_dims=self.dims,
            **kwargs,
        )


@dataclass(eq=False)
class TimeSeries:
    """Frames on one mesh (``scalars[i]`` per frame) or a sequence of meshes (``volumes``).

    The scalar range is global over all frames, so one transfer function reads the same across
    time.
    """

    mesh: TetVolume | None = None
    scalars: Sequence[np.ndarray] = ()
    volumes: Sequence[TetVolume] = ()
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

    def frame(self, i: int) -> TetVolume:
        """Frame ``i`` (clamped) as a volume with the series' global scalar range."""
        i = int(np.clip(i, 0, len(self) - 1))
        if self.mesh is not None:
            return self.mesh.with_scalars(self.scalars[i], self.scalar_range)
        v = self.volumes[i]
        return v.with_scalars(v.scalars, self.scalar_range)
