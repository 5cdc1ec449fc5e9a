"""Structured volumes (thesis 3.2): :class:`RegularVolume`, a regular grid kept as a grid so
that a regular-grid renderer can use it directly, and :class:`CurvilinearVolume`, a structured grid
with explicit point positions (PLOT3D, VTK STRUCTURED_GRID). ``to_tets()`` splits either into five
tetrahedra per cell with conforming faces (:func:`.tetrahedralize.grid_to_tets`).

Grid scalars are stored flat with x fastest (index ``i + nx * (j + ny * k)``), the order of VTK,
PLOT3D, NRRD and raw files.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import VolumeError
from .memory import TET_BYTES, check_memory
from .tet_volume import TetVolume, _normalisation, _normalized_scalars
from .tetrahedralize import grid_to_tets
from .validation import (FLOAT32_CELL_RESOLUTION, FLOAT32_MAX, _check_grid, _frame_scalars, _where,
                         check_coordinates, check_not_folded, float32_scalars)

__all__ = ["RegularVolume", "CurvilinearVolume"]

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
