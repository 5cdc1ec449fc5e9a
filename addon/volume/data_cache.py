"""In-memory cache: volume object -> loaded core volume (or time series), reloaded lazily.

The object keeps only the link (``settings.filepath`` / ``sequence`` / ``load_options``, saved in
the .blend); the arrays live here, keyed by the files and options, so several objects on the same
data share one copy and a reopened .blend reloads on first use (:func:`entry_for`). A
``load_post`` handler empties the cache when another file is opened.

Each entry holds the volume in the data's coordinates and the normalised copy the renderers use
(thesis 3.4: centred and scaled into [-1, 1]; ``world = p * scale + center``), so the opacity
unit distance is in normalised units. A regular grid stays a
:class:`core.volume.model.RegularVolume` (:meth:`VolumeEntry.grid` for a renderer that draws
grids); its tetrahedra are built the first time a tetrahedral renderer asks
(:meth:`VolumeEntry.normalized`) and kept. A time series on one mesh or grid is a
:class:`core.volume.model.TimeSeries` with one scalar array per step; otherwise a series of
volumes (``core.volume.io.sequence.load_series`` decides).
"""
from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass, field

import numpy as np

import bpy
from bpy.app.handlers import persistent

_CACHE: dict = {}


@dataclass(eq=False)
class VolumeEntry:
    files: tuple
    options: dict
    volumes: list  # TetVolume / RegularVolume per file (data coordinates); one mesh series keeps the first
    series: object = None  # TimeSeries or None
    #: One line per warning the readers gave (masked values, trailing bytes, reduced cells, ...)
    warnings: list = field(default_factory=list)
    _normalized: dict = field(default_factory=dict)
    #: GPU resources a renderer keeps between frames (:func:`.renderers.render`'s session)
    session: dict = field(default_factory=dict)

    def release(self) -> None:
        from .renderers import release_session

        release_session(self.session)

    @property
    def n_frames(self) -> int:
        return len(self.series) if self.series is not None else 1

    @property
    def first(self):
        """The first (or only) volume in data coordinates (its boundary is the object's mesh)."""
        return self.series.frame(0) if self.series is not None else self.volumes[0]

    @property
    def scalar_range(self):
        return self.series.scalar_range if self.series is not None else self.volumes[0].scalar_range

    def normalized(self, step: int = 0):
        """The normalised TetVolume of time step ``step`` (clamped), cached; a grid's tetrahedra
        are built here, once (the renderers that need them ask)."""
        step = int(np.clip(step, 0, self.n_frames - 1))
        got = self._normalized.get(step)
        if got is not None:
            return got
        if self.series is None:
            vol = _tets(self.volumes[0]).normalized()
        elif self.series.mesh is not None:
            base = self._normalized.get("mesh")
            if base is None:
                base = self._normalized["mesh"] = _tets(self.series.mesh).normalized()
            vol = base.with_scalars(self.series.scalars[step], self.series.scalar_range)
        else:
            vol = _tets(self.series.frame(step)).normalized()
        self._normalized[step] = vol
        return vol

    def grid(self, step: int = 0):
        """The normalised RegularVolume of time step ``step`` (clamped), or None when the data is
        not a regular grid (for a renderer that draws grids as they are)."""
        from ...core.volume.model import RegularVolume

        step = int(np.clip(step, 0, self.n_frames - 1))
        vol = self.series.frame(step) if self.series is not None else self.volumes[0]
        return vol.normalized() if isinstance(vol, RegularVolume) else None


def _tets(volume):
    """A TetVolume of ``volume`` (a RegularVolume is split 5 tetrahedra per cell)."""
    return volume if hasattr(volume, "tets") else volume.to_tets()


def resolve(path: str) -> str:
    """An absolute path (Blender's ``//`` relative paths resolved against the .blend)."""
    return os.path.normpath(bpy.path.abspath(path)) if path else path


def cache_key(files, options) -> tuple:
    return tuple(resolve(f) for f in files), json.dumps(options, sort_keys=True)


def load(files, options: dict) -> VolumeEntry:
    """Load one file or a numbered sequence (one time step per file) with
    ``core.volume.io.sequence.load_series`` (grids stay grids). Raises VolumeError (naming the
    file), MemoryError. The readers' warnings are kept in ``entry.warnings``."""
    from ...core.volume.io.sequence import load_series

    files = tuple(resolve(f) for f in files)
    kwargs = {k: v for k, v in options.items() if v not in (None, "")}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        volumes, series = load_series(files, **kwargs)
    notes = list(dict.fromkeys(str(w.message) for w in caught))
    for w in caught:  # still on the console, as before
        warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    return VolumeEntry(files=files, options=dict(options), volumes=volumes, series=series, warnings=notes)


def discard(settings) -> None:
    """Drop (and free) the cached data under the settings' current link, if no other volume
    object uses that link."""
    key = cache_key(settings.files(), settings.options_dict())
    users = [o for o in bpy.data.objects if getattr(o, "volsample_volume", None) is not None
             and o.volsample_volume.is_volume and o.volsample_volume != settings
             and cache_key(o.volsample_volume.files(), o.volsample_volume.options_dict()) == key]
    entry = None if users else _CACHE.pop(key, None)
    if entry is not None:
        entry.release()


def put(settings, entry: VolumeEntry) -> None:
    key = cache_key(settings.files(), settings.options_dict())
    old = _CACHE.get(key)
    if old is not None and old is not entry:
        old.release()
    _CACHE[key] = entry


def entry_for(obj) -> VolumeEntry:
    """The loaded data of a volume object (loaded now from its stored link if not cached)."""
    settings = obj.volsample_volume
    if not settings.is_volume:
        from ...core.volume.model import VolumeError

        raise VolumeError(f"object {obj.name!r} is not a VolSample volume")
    key = cache_key(settings.files(), settings.options_dict())
    entry = _CACHE.get(key)
    if entry is None:
        entry = load(settings.files(), settings.options_dict())
        _CACHE[key] = entry
    return entry


def is_loaded(obj) -> bool:
    settings = obj.volsample_volume
    return cache_key(settings.files(), settings.options_dict()) in _CACHE


def time_step(obj, scene) -> int:
    """The time step shown at the scene's current frame (clamped to the series)."""
    settings = obj.volsample_volume
    n = max(int(settings.n_frames), 1)
    return int(np.clip(scene.frame_current - settings.frame_start, 0, n - 1))


def clear() -> None:
    """Forget every loaded volume and free the GPU resources kept for them."""
    for entry in _CACHE.values():
        try:
            entry.release()
        except Exception:  # a lost GL context must not stop the cache from emptying
            pass
    _CACHE.clear()


@persistent
def _on_load_post(*_args):
    clear()


HANDLERS = (("load_post", _on_load_post),)


def on_unregister():
    clear()
