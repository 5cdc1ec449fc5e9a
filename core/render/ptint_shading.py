"""PTINT's step-2 shading inputs (thesis 3.3, "Rendering Iso-surfaces"): the Phong light of the
iso-surfaces and the uniforms IPTINT's fragment stage reads (iso-values, colours, light, the
normal matrix that takes the interpolated world-space gradients to view space).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .errors import PtintError


@dataclasses.dataclass(frozen=True)
class Light:
    """Phong lighting of the iso-surfaces (thesis 3.3): ``colour = rgb (ambient + diffuse
    max(n.L, 0)) + specular max(R.V, 0)^shininess`` with the normal turned towards the viewer
    (two-sided), ``R`` the reflection of ``L`` about ``n``. ``direction``: world-space direction
    *towards* the light (a directional light); None = a head light (``L = V``)."""

    ambient: float = 0.25
    diffuse: float = 0.75
    specular: float = 0.3
    shininess: float = 32.0
    direction: tuple | None = None

    @classmethod
    def coerce(cls, light) -> "Light":
        """A :class:`Light` from a Light, None (default), a dict of its fields or HAPT's
        ``(ambient, diffuse, specular, shininess)`` tuple."""
        if light is None:
            return cls()
        if isinstance(light, cls):
            out = light
        elif isinstance(light, dict):
            out = cls(**light)
        else:
            vals = tuple(float(x) for x in light)
            if len(vals) != 4:
                raise PtintError(f"light must be (ambient, diffuse, specular, shininess), got {light!r}")
            out = cls(*vals)
        if out.direction is not None:
            d = np.asarray(out.direction, dtype=np.float64).reshape(-1)
            if d.size != 3 or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
                raise PtintError(f"light direction must be a non-zero 3-vector, got {out.direction!r}")
        if min(out.ambient, out.diffuse, out.specular) < 0 or not out.shininess > 0:
            raise PtintError(f"light coefficients must be >= 0 and shininess > 0, got {out}")
        return out


def set_iso_uniforms(prog, camera, iso_values, iso_colours, light: Light) -> None:
    """The iso-surface uniforms of an IPTINT step-2 program for ``camera``: normal matrix,
    iso-values and colours, Phong coefficients and the light direction in view space (a head
    light when ``light.direction`` is None)."""
    rot = np.asarray(camera.view, dtype=np.float64)[:3, :3]
    normal_matrix = np.linalg.inv(rot).T
    prog["normal_matrix"].write(np.ascontiguousarray(normal_matrix.T, dtype=np.float32).tobytes())
    prog["iso_value"].write(np.asarray(iso_values, dtype=np.float32).tobytes())
    prog["iso_rgba"].write(np.asarray(iso_colours, dtype=np.float32).tobytes())
    prog["lighting"].value = (light.ambient, light.diffuse, light.specular, light.shininess)
    if light.direction is None:
        prog["head_light"].value = 1
        prog["light_direction"].value = (0.0, 0.0, 1.0)
    else:
        d = rot @ np.asarray(light.direction, dtype=np.float64)
        d /= np.linalg.norm(d)
        prog["head_light"].value = 0
        prog["light_direction"].value = tuple(float(x) for x in d)
