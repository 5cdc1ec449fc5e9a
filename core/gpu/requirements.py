"""What a renderer needs from the GL context, declared once per renderer (or data path).

A renderer module declares ``GL_REQUIRES = requires(410, "geometry_shaders")`` (or a dict of
them, one per data path); :meth:`GLRequirement.unmet` says, for a context's
:class:`~core.gpu.context.GLCapabilities`, why it cannot run there (None when it can), and
:meth:`GLRequirement.check` raises that as :class:`GLRequirementError`. The version is also the
``#version`` its shaders are compiled with (``load_program(..., version=req.version)``), so a
4.1 path cannot use a 4.2+ feature by accident: the compiler refuses it on every driver.

Features are named by what the shaders use and the core version that brought it (the shaders
use core GLSL, not extensions, so a feature is there when the version is):

==========================  =====  ==================================================
feature                     since  used by
==========================  =====  ==================================================
``geometry_shaders``        3.2    HAPT (one point per cell in, 1-4 triangles out)
``float_targets``           3.0    every renderer (RGBA32F blending targets)
``integer_textures``        3.0    PTINT/IPTINT (the Tetrahedra Texture)
``explicit_binding``        4.2    ``layout(binding = n)`` in GLSL
``image_load_store``        4.2    image load/store, atomic counters
``storage_buffers``         4.3    SSBOs (HAPT ``fetch='ssbo'``, ray casters)
``compute_shaders``         4.3    compute renderers
==========================  =====  ==================================================

macOS's core profile stops at 4.1: no storage buffers, no compute (GUIDE.md, Machine).
"""
from __future__ import annotations

from dataclasses import dataclass

#: feature -> (core GL version that has it, words for messages)
FEATURES = {
    "float_targets": (300, "float render targets"),
    "integer_textures": (300, "integer textures"),
    "geometry_shaders": (320, "geometry shaders"),
    "explicit_binding": (420, "layout(binding) in GLSL"),
    "image_load_store": (420, "image load/store"),
    "storage_buffers": (430, "shader storage buffers"),
    "compute_shaders": (430, "compute shaders"),
}


class GLRequirementError(RuntimeError):
    """The context cannot run this renderer; the message says what is missing."""


def _text(code: int) -> str:
    return f"{code // 100}.{code % 100 // 10}"


@dataclass(frozen=True)
class GLRequirement:
    """OpenGL core ``version`` (e.g. 410) and the ``features`` a renderer uses."""

    version: int
    features: tuple = ()

    def __post_init__(self):
        for f in self.features:
            if f not in FEATURES:
                raise ValueError(f"unknown GL feature {f!r}; known: {', '.join(FEATURES)}")
            if FEATURES[f][0] > self.version:
                raise ValueError(f"{f} needs OpenGL {_text(FEATURES[f][0])}, more than the "
                                 f"declared {_text(self.version)}")

    @property
    def text(self) -> str:
        """E.g. 'OpenGL 4.3 (shader storage buffers, compute shaders)'."""
        words = ", ".join(FEATURES[f][1] for f in self.features)
        return f"OpenGL {_text(self.version)}" + (f" ({words})" if words else "")

    def unmet(self, caps) -> str | None:
        """Why a context with ``caps`` (GLCapabilities) cannot run this, or None if it can."""
        if caps.version >= self.version and caps.glsl_version >= self.version:
            return None
        have = _text(min(caps.version, caps.glsl_version))
        missing = [FEATURES[f][1] for f in self.features if FEATURES[f][0] > caps.version]
        lacks = f", without {', '.join(missing)}" if missing else ""
        return f"needs {self.text}; this context has OpenGL {have}{lacks} ({caps.renderer})"

    def check(self, caps) -> None:
        reason = self.unmet(caps)
        if reason is not None:
            raise GLRequirementError(reason)


def requires(version: int, *features: str) -> GLRequirement:
    """``requires(430, "compute_shaders", "storage_buffers")``."""
    return GLRequirement(int(version), tuple(features))


def check_context(requirement: GLRequirement, ctx=None) -> None:
    """Raise :class:`GLRequirementError` unless the process's context (``ctx`` must be it, when
    given) meets ``requirement``."""
    from .context import _capabilities_of, capabilities, get_context

    if ctx is None or ctx is get_context():
        requirement.check(capabilities())
    else:  # a caller's own moderngl context
        requirement.check(_capabilities_of(ctx, "caller"))
