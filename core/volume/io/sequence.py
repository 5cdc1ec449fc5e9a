"""Time series from numbered files (thesis 3.4, time-varying data): finding the numbered files
beside one, ordering a selection, naming the series, and loading it as one
:class:`..model.TimeSeries` (frames on one mesh or grid when every file has the same points and
cells, otherwise a sequence of volumes).
"""
from __future__ import annotations

import os
import re

from ..model import CurvilinearVolume, RegularVolume, TimeSeries, VolumeError

_NUMBERED = re.compile(r"^(.*?)(\d+)(\D*)$")


def natural_key(name: str):
    """Sort key ordering ``f2`` before ``f10`` (digit runs compared as numbers)."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def numbered_sequence(path) -> list[str]:
    """The numbered files beside ``path`` with the same prefix and suffix (``blob_003.vtk`` ->
    ``blob_000.vtk, blob_001.vtk, ...``), in numeric order; ``[path]`` if its name has no number."""
    path = os.fspath(path)
    folder, name = os.path.split(path)
    m = _NUMBERED.match(name)
    if not m:
        return [path]
    prefix, suffix = m.group(1), m.group(3)
    pat = re.compile(re.escape(prefix) + r"(\d+)" + re.escape(suffix) + r"$")
    found = []
    try:
        names = os.listdir(folder or ".")
    except OSError:
        return [path]
    for other in names:
        mm = pat.match(other)
        if mm:
            found.append((int(mm.group(1)), os.path.join(folder, other)))
    found.sort()
    return [p for _, p in found] or [path]


def series_name(files) -> str:
    """The name of a volume or series: the first file's stem, without the frame number and the
    separator before it when there are several files (``blob_000.vtk, ...`` -> ``blob``)."""
    files = [os.fspath(f) for f in files]
    if not files:
        return "Volume"
    stem = os.path.splitext(os.path.basename(files[0]))[0]
    if len(files) > 1:
        m = _NUMBERED.match(stem)
        if m and m.group(1).rstrip("_-. "):
            stem = m.group(1).rstrip("_-. ")
    return stem or "Volume"


def load_series(files, **options):
    """Load one file or a sequence (one time step per file): ``(volumes, series)``.

    Regular grids stay :class:`RegularVolume` (tetrahedra only when a renderer asks for them),
    curvilinear grids are split into tetrahedra. ``series`` is None for one file, else a
    :class:`TimeSeries` -- on one mesh or grid when every file has the first one's points and
    cells (``volumes`` then keeps only the first), else over the volumes."""
    from . import as_tet_volume, load_volume

    files = [os.fspath(f) for f in files]
    if not files:
        raise VolumeError("no volume file given")
    volumes = []
    for f in files:
        v = load_volume(f, **options)
        if isinstance(v, CurvilinearVolume):
            v = as_tet_volume(v, source=f)
        if volumes and (isinstance(v, RegularVolume) != isinstance(volumes[0], RegularVolume)):
            kinds = {True: "a regular grid", False: "a tetrahedral mesh"}
            raise VolumeError(f"{f}: {kinds[isinstance(v, RegularVolume)]}, but {files[0]} is "
                              f"{kinds[isinstance(volumes[0], RegularVolume)]}: a time series "
                              "needs one kind of volume")
        volumes.append(v)
    if len(volumes) == 1:
        return volumes, None
    series = TimeSeries.from_volumes(volumes, name=series_name(files))
    return ([volumes[0]] if series.mesh is not None else volumes), series


__all__ = ["natural_key", "numbered_sequence", "series_name", "load_series"]
