"""A transfer-function table as a few colour-ramp stops (thesis 2.1: the table C(s), tau(s)).

An editor's colour ramp holds a handful of stops with linear interpolation between them (Blender:
at most 32), while the renderers take a 256-entry table. :func:`ramp_stops` chooses the stops of
a table greedily: starting from both ends, the entry where the piecewise-linear interpolation of
the stops chosen so far is worst becomes a stop, until every entry is within ``tol`` or the
ramp is full. A piecewise-linear table whose knots are table entries (the presets of
:class:`.transfer_function.TransferFunction`: HAPT 8 knots, grayscale and cool-warm 2-3) is
reproduced exactly; :func:`table_from_stops` is the interpolation itself.
"""
from __future__ import annotations

import numpy as np

__all__ = ["MAX_STOPS", "fit_stops", "ramp_stops", "table_from_stops"]

#: Blender's colour ramp limit.
MAX_STOPS = 32


def table_from_stops(positions, colours, size: int = 256) -> np.ndarray:
    """(size, C) float64: the stops (positions in [0, 1], sorted; colours (K, C)) interpolated
    linearly at ``i / (size - 1)`` (constant beyond the first and last stop)."""
    pos = np.asarray(positions, dtype=np.float64).ravel()
    col = np.asarray(colours, dtype=np.float64).reshape(len(pos), -1)
    x = np.linspace(0.0, 1.0, int(size))
    return np.stack([np.interp(x, pos, col[:, c]) for c in range(col.shape[1])], axis=1)


def fit_stops(table, max_stops: int = MAX_STOPS, tol: float = 1e-5) -> list[int]:
    """Indices (sorted) of at most ``max_stops`` (>= 2) entries of ``table`` (N, C) whose
    piecewise-linear interpolation reproduces it best (greedy, module docstring)."""
    t = np.asarray(table, dtype=np.float64)
    if t.ndim != 2 or len(t) < 2:
        raise ValueError(f"a transfer-function table is (N >= 2, channels), got shape {t.shape}")
    if max_stops < 2:
        raise ValueError(f"a ramp needs at least 2 stops, got max_stops={max_stops}")
    x = np.arange(len(t))
    knots = {0, len(t) - 1}
    while len(knots) < max_stops:
        k = np.array(sorted(knots))
        approx = np.stack([np.interp(x, k, t[k, c]) for c in range(t.shape[1])], axis=1)
        err = np.abs(approx - t).max(axis=1)
        worst = int(np.argmax(err))
        if err[worst] <= tol:
            break
        knots.add(worst)
    return sorted(knots)


def ramp_stops(table, max_stops: int = MAX_STOPS, tol: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """(positions (K,) in [0, 1], colours (K, C) clipped to [0, 1]) of the ramp stops that
    reproduce ``table`` (N, C) (values outside [0, 1] are clipped first, as a ramp holds them)."""
    t = np.clip(np.asarray(table, dtype=np.float64), 0.0, 1.0)
    knots = np.asarray(fit_stops(t, max_stops, tol))
    return knots / (len(t) - 1), t[knots]
