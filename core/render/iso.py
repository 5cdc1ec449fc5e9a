"""Iso-values of the renderers' iso-surface modes (thesis 3.3 "Rendering Iso-surfaces", 3.4).

Every renderer takes up to :data:`MAX_ISO` iso-values in data units, each with an RGBA colour,
and works with them normalised like the scalars (``(s - lo) / (hi - lo)``, the house
convention of :mod:`core.volume.model`), sorted ascending.
"""
from __future__ import annotations

import numpy as np

from .errors import RenderError

#: Iso-values a renderer draws at once (the shaders' fixed-size uniform arrays).
MAX_ISO = 4


def parse_iso(iso, scalar_range, error: type[RenderError] = RenderError) -> tuple[np.ndarray, np.ndarray]:
    """Iso-values in DATA units with RGBA colours -> (normalised values sorted ascending (K,),
    colours (K, 4)). ``iso``: sequence of ``(value, (r, g, b, a))`` or ``value`` (white, opaque).
    Bad input raises ``error`` (the calling renderer's error class)."""
    items = []
    for it in iso:
        if np.isscalar(it):
            value, rgba = float(it), (1.0, 1.0, 1.0, 1.0)
        else:
            value, rgba = it
            value = float(value)
        if not np.isfinite(value):
            raise error(f"iso-value must be a finite number, got {value}")
        rgba = tuple(float(x) for x in rgba)
        if len(rgba) == 3:
            rgba = rgba + (1.0,)
        if len(rgba) != 4 or not all(0.0 <= c <= 1.0 for c in rgba):
            raise error(f"iso colour must be RGB(A) in [0, 1], got {rgba}")
        items.append((value, rgba))
    if len(items) > MAX_ISO:
        raise error(f"at most {MAX_ISO} iso-values, got {len(items)}")
    lo, hi = scalar_range
    span = hi - lo if hi > lo else 1.0
    vals = np.array([(v - lo) / span for v, _ in items], dtype=np.float64)
    cols = np.array([c for _, c in items], dtype=np.float64).reshape(-1, 4)
    order = np.argsort(vals, kind="stable")
    return vals[order], cols[order]
