"""Time-varying volumes (thesis 3.4, time-varying rendering): frames on one mesh or grid, or a
sequence of volumes, with one scalar range over every frame."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Sequence

import numpy as np

from .errors import VolumeError
from .grids import RegularVolume
from .tet_volume import TetVolume
from .validation import _where

__all__ = ["TimeSeries", "same_mesh"]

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
