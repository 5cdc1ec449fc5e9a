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

The classes live in one module per kind (:mod:`.tet_volume`, :mod:`.grids`, :mod:`.time_series`)
and the value checks in :mod:`.validation`; this module gathers them, so
``from core.volume.model import TetVolume`` names the data model in one place.
"""
from __future__ import annotations

from .errors import VolumeError
from .grids import CurvilinearVolume, RegularVolume
from .tet_volume import TET_FACES, TetVolume, reduction_note, signed_volumes
from .time_series import TimeSeries, same_mesh
from .validation import (FLOAT32_CELL_RESOLUTION, FLOAT32_MAX, FLOAT32_SUSPICIOUS, FOLDED_FRACTION,
                         check_coordinates, check_not_folded, float32_scalars)

__all__ = ["VolumeError", "TetVolume", "RegularVolume", "CurvilinearVolume", "TimeSeries",
           "signed_volumes", "TET_FACES", "FLOAT32_MAX", "FLOAT32_SUSPICIOUS", "FLOAT32_CELL_RESOLUTION",
           "FOLDED_FRACTION", "check_coordinates", "check_not_folded", "float32_scalars",
           "reduction_note", "same_mesh"]
