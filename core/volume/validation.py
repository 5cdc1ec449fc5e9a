"""Checks every volume goes through before it is rendered (thesis 3.4: the renderers work in
float32 on the volume scaled into [-1, 1] and on scalars normalised into [0, 1]).

Coordinates and scalars beyond float32, NaN and infinities are refused (or masked, for scalars,
when asked), suspicious magnitudes are warned about; cells that collapse in float32 once the
volume is normalised are found (:func:`_collapsing_in_float32`); a structured grid that folds over
itself is refused (:func:`check_not_folded`); grid dimensions must match the values. Errors name
the source file (``_where``). The data classes (:mod:`.tet_volume`, :mod:`.grids`) call these.
"""
from __future__ import annotations

import warnings

import numpy as np

from .errors import VolumeError

__all__ = ["FLOAT32_MAX", "FLOAT32_SUSPICIOUS", "FLOAT32_CELL_RESOLUTION", "FOLDED_FRACTION",
           "check_coordinates", "float32_scalars", "check_not_folded"]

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


def _frame_scalars(scalars, n: int, source: str | None) -> np.ndarray:
    s = np.asarray(scalars)
    if s.shape != (n,):
        raise VolumeError(f"{_where(source)}expected {n} scalars, got shape {s.shape}")
    return float32_scalars(s, source)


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
