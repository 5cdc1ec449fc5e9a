"""Transfer functions: 256-entry colour/opacity tables (thesis 2.1, eq 2.1; 3.4).

A :class:`TransferFunction` maps a *normalised* scalar ``s`` in [0, 1] (see
``TetVolume.normalized_scalars``) to a colour ``C(s)`` and an attenuation ``tau(s)`` per unit
length. Entry ``i`` of the table sits at ``s = i / 255``; between entries everything is linearly
interpolated (what a GL ``LINEAR`` 1-D texture does, and what the reference ray caster integrates
exactly).

Opacity convention (VTK's scalar opacity unit distance, so results compare with VTK): the alpha
``a`` of an entry is the opacity of a slab of thickness ``unit_distance``, hence

    tau = -ln(1 - min(a, 0.9999)) / unit_distance * opacity_scale.

The emission-absorption model (thesis eq 2.1, glow proportional to attenuation) then gives the
premultiplied radiance ``L = int tau(s(x)) C(s(x)) exp(-int_0^x tau) dx`` of a ray segment.

File format (the original HAPT ``.tf``): a first line ``256``, then 256 rows ``r g b a`` of floats
in [0, 1].
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

#: Number of entries of every table.
TF_SIZE = 256
#: Largest alpha used for the attenuation (alpha = 1 would be infinite attenuation).
MAX_ALPHA = 0.9999


class TransferFunctionError(ValueError):
    """A bad transfer function file or specification (the message names it)."""


def _default_rgba() -> np.ndarray:
    return _hapt_rgba()


@dataclass(eq=False)
class TransferFunction:
    """A 256-entry transfer function (thesis 2.1).

    ``rgba[:, :3]`` is the colour in [0, 1]; ``rgba[:, 3]`` the opacity of a slab of thickness
    ``unit_distance``. ``opacity_scale`` multiplies the attenuation, ``brightness`` the colour.
    """

    rgba: np.ndarray = field(default_factory=_default_rgba)
    unit_distance: float = 0.5
    opacity_scale: float = 1.0
    brightness: float = 1.0
    name: str = "custom"

    def __post_init__(self):
        rgba = np.asarray(self.rgba, dtype=np.float32)
        if rgba.shape != (TF_SIZE, 4):
            raise TransferFunctionError(f"transfer function table must be (256, 4), got {rgba.shape}")
        if not np.all(np.isfinite(rgba)):
            raise TransferFunctionError("transfer function table has NaN or infinite entries")
        if rgba.min() < 0.0 or rgba.max() > 1.0:
            raise TransferFunctionError(
                f"transfer function entries must lie in [0, 1], got [{rgba.min()}, {rgba.max()}]"
            )
        if not self.unit_distance > 0:
            raise TransferFunctionError(f"unit_distance must be positive, got {self.unit_distance}")
        if not self.opacity_scale >= 0:
            raise TransferFunctionError(f"opacity_scale must be >= 0, got {self.opacity_scale}")
        self.rgba = np.ascontiguousarray(rgba)
        self.unit_distance = float(self.unit_distance)
        self.opacity_scale = float(self.opacity_scale)
        self.brightness = float(self.brightness)

    # ------------------------------------------------------------------ tables
    def attenuation(self) -> np.ndarray:
        """(256,) float32 attenuation per unit length, ``-ln(1 - min(a, .9999)) / unit_distance
        * opacity_scale`` (VTK's unit-distance convention)."""
        a = np.minimum(self.rgba[:, 3].astype(np.float64), MAX_ALPHA)
        return (-np.log1p(-a) / self.unit_distance * self.opacity_scale).astype(np.float32)

    def colour(self) -> np.ndarray:
        """(256, 3) float32 colour ``rgb * brightness``."""
        return (self.rgba[:, :3] * np.float32(self.brightness)).astype(np.float32)

    def table(self) -> np.ndarray:
        """(256, 4) float32: colour (3 columns) and attenuation (the GPU texture)."""
        return np.ascontiguousarray(
            np.concatenate([self.colour(), self.attenuation()[:, None]], axis=1), dtype=np.float32
        )

    def sample(self, s):
        """Linear interpolation of :meth:`table` at normalised scalars ``s`` (clamped to [0, 1]).

        Returns ``(rgb (..., 3), tau (...))`` as float64.
        """
        s = np.asarray(s, dtype=np.float64)
        x = np.clip(s, 0.0, 1.0) * (TF_SIZE - 1)
        i0 = np.minimum(np.floor(x).astype(np.int64), TF_SIZE - 2)
        w = (x - i0)[..., None]
        tab = self.table().astype(np.float64)
        v = tab[i0] * (1.0 - w) + tab[i0 + 1] * w
        return v[..., :3], v[..., 3]

    def transparent(self, smin, smax) -> np.ndarray:
        """True where ``tau == 0`` on all of ``[smin, smax]`` (normalised scalars, vectorised).

        Exact for the linear interpolation: the interval touches the entries
        ``floor(255 smin) .. ceil(255 smax)`` (each with positive weight somewhere), and
        ``tau >= 0``, so it is transparent iff all of them are zero.
        """
        lo = np.minimum(smin, smax)
        hi = np.maximum(smin, smax)
        x0 = np.clip(np.asarray(lo, dtype=np.float64), 0.0, 1.0) * (TF_SIZE - 1)
        x1 = np.clip(np.asarray(hi, dtype=np.float64), 0.0, 1.0) * (TF_SIZE - 1)
        i0 = np.floor(x0).astype(np.int64)
        i1 = np.ceil(x1).astype(np.int64)
        opaque = np.concatenate([[0], np.cumsum(self.attenuation() > 0)])
        return (opaque[i1 + 1] - opaque[i0]) == 0

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_points(cls, points, **kw) -> "TransferFunction":
        """From control points ``[(value, (r, g, b), alpha), ...]`` with values in [0, 1],
        linearly interpolated at ``i / 255`` and held constant beyond the end points."""
        pts = sorted(((float(v), tuple(map(float, c)), float(a)) for v, c, a in points), key=lambda p: p[0])
        if not pts:
            raise TransferFunctionError("a transfer function needs at least one control point")
        xs = np.array([p[0] for p in pts])
        cols = np.array([p[1] for p in pts])
        if cols.shape[1] != 3:
            raise TransferFunctionError("control point colours must be (r, g, b)")
        al = np.array([p[2] for p in pts])
        s = np.arange(TF_SIZE) / (TF_SIZE - 1)
        rgba = np.empty((TF_SIZE, 4))
        for c in range(3):
            rgba[:, c] = np.interp(s, xs, cols[:, c])
        rgba[:, 3] = np.interp(s, xs, al)
        return cls(np.clip(rgba, 0, 1).astype(np.float32), **kw)

    @classmethod
    def preset(cls, name: str, **kw) -> "TransferFunction":
        """A named preset: ``hapt`` (the original HAPT default, notes.md), ``grayscale``,
        ``cool-warm`` (Moreland's diverging map, opacity ramp)."""
        key = name.lower().replace("_", "-")
        if key not in PRESETS:
            raise TransferFunctionError(
                f"unknown transfer function preset {name!r}; known: {', '.join(sorted(PRESETS))}"
            )
        kw.setdefault("name", key)
        return cls(PRESETS[key](), **kw)

    @classmethod
    def load(cls, path, **kw) -> "TransferFunction":
        """Read a HAPT ``.tf`` file: ``256`` then 256 rows ``r g b a`` (floats in [0, 1])."""
        path = os.fspath(path)
        try:
            with open(path, "r", encoding="ascii") as f:
                tokens = f.read().split()
        except (OSError, UnicodeDecodeError) as e:
            raise TransferFunctionError(f"{path}: cannot read transfer function ({e})") from e
        if not tokens:
            raise TransferFunctionError(f"{path}: empty transfer function file")
        try:
            n = int(tokens[0])
            vals = np.array([float(t) for t in tokens[1:]], dtype=np.float64)
        except ValueError as e:
            raise TransferFunctionError(f"{path}: not a .tf file (non-numeric token: {e})") from e
        if n != TF_SIZE:
            raise TransferFunctionError(f"{path}: first line must be 256 (entries), got {n}")
        if vals.size != 4 * TF_SIZE:
            raise TransferFunctionError(
                f"{path}: expected 256 rows of 'r g b a' (1024 numbers), got {vals.size} numbers"
            )
        rgba = vals.reshape(TF_SIZE, 4)
        if rgba.min() < 0 or rgba.max() > 1 or not np.all(np.isfinite(rgba)):
            raise TransferFunctionError(
                f"{path}: values must be in [0, 1], got [{rgba.min()}, {rgba.max()}]"
            )
        kw.setdefault("name", os.path.basename(path))
        return cls(rgba.astype(np.float32), **kw)

    def save(self, path) -> None:
        """Write the HAPT ``.tf`` format (``256`` then 256 rows ``r g b a``)."""
        with open(os.fspath(path), "w", encoding="ascii") as f:
            f.write(f"{TF_SIZE}\n")
            for r, g, b, a in self.rgba.astype(np.float64):
                f.write(f"{r:.9g} {g:.9g} {b:.9g} {a:.9g}\n")

    @classmethod
    def from_spec(cls, spec: str, **kw) -> "TransferFunction":
        """A preset name or a path to a ``.tf`` file (the CLI's ``--tf``)."""
        key = str(spec).lower().replace("_", "-")
        if key in PRESETS:
            return cls.preset(key, **kw)
        if os.path.exists(spec):
            return cls.load(spec, **kw)
        raise TransferFunctionError(
            f"--tf {spec!r}: neither a preset ({', '.join(sorted(PRESETS))}) nor an existing .tf file"
        )


# ---------------------------------------------------------------------- presets
def _hapt_rgba() -> np.ndarray:
    """The original HAPT default (notes.md): four quarters of 64 entries, linear inside each.

    [0, .25) red->yellow, alpha .8->.6; [.25, .5) yellow->green, .6->.4;
    [.5, .75) green->cyan, .4->.9; [.75, 1] cyan->blue, .9->.7. The first three quarters run
    from their start colour towards the next quarter's (entry 64 q + j at fraction j / 64); the
    last one reaches blue at entry 255 (fraction j / 63).
    """
    keys = [
        ((1, 0, 0, 0.8), (1, 1, 0, 0.6)),
        ((1, 1, 0, 0.6), (0, 1, 0, 0.4)),
        ((0, 1, 0, 0.4), (0, 1, 1, 0.9)),
        ((0, 1, 1, 0.9), (0, 0, 1, 0.7)),
    ]
    rgba = np.empty((TF_SIZE, 4))
    j = np.arange(64)
    for q, (a, b) in enumerate(keys):
        f = (j / 64.0 if q < 3 else j / 63.0)[:, None]
        rgba[64 * q: 64 * q + 64] = np.asarray(a) * (1 - f) + np.asarray(b) * f
    return rgba.astype(np.float32)


def _grayscale_rgba() -> np.ndarray:
    s = np.arange(TF_SIZE) / (TF_SIZE - 1)
    return np.stack([s, s, s, s], axis=1).astype(np.float32)


def _cool_warm_rgba() -> np.ndarray:
    # Moreland's diverging cool-warm end points and white-ish midpoint, opacity ramp 0.05 -> 0.8.
    s = np.arange(TF_SIZE) / (TF_SIZE - 1)
    xs = [0.0, 0.5, 1.0]
    cols = np.array([[59, 76, 192], [221, 221, 221], [180, 4, 38]]) / 255.0
    rgb = np.stack([np.interp(s, xs, cols[:, c]) for c in range(3)], axis=1)
    a = 0.05 + 0.75 * s
    return np.concatenate([rgb, a[:, None]], axis=1).astype(np.float32)


PRESETS = {"hapt": _hapt_rgba, "grayscale": _grayscale_rgba, "cool-warm": _cool_warm_rgba}
