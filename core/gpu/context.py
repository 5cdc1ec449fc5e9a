"""The one headless GL context of the process (EGL, OpenGL >= 4.3 core), created lazily.

This module's ``_CONTEXT`` is the only global state in core/ (DEVELOPERS.md, Style).
"""
from __future__ import annotations

import threading

REQUIRED_GL = 430

_CONTEXT = None
_LOCK = threading.Lock()


class GLContextError(RuntimeError):
    """No usable headless OpenGL context; the message says what is missing."""


def _explain(exc: Exception) -> str:
    text = str(exc)
    hints = []
    low = text.lower()
    if "libegl" in low or "egl" in low and ("not found" in low or "cannot" in low or "load" in low):
        hints.append("the EGL library could not be loaded: install libegl1 and libegl-mesa0 "
                     "(Debian/Ubuntu) or your GPU driver's EGL")
    if "libgl" in low and "not found" in low:
        hints.append("libGL is missing: install libgl1 and libgl1-mesa-dri")
    if "version" in low:
        hints.append(f"OpenGL {REQUIRED_GL // 100}.{REQUIRED_GL % 100 // 10} core is required")
    return text + ("" if not hints else " -- " + "; ".join(hints))


def get_context():
    """The process's moderngl context (created on first call).

    Raises :class:`GLContextError` naming the missing library or the GL version found.
    """
    global _CONTEXT
    if _CONTEXT is not None:
        return _CONTEXT
    with _LOCK:
        if _CONTEXT is not None:
            return _CONTEXT
        try:
            import moderngl
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise GLContextError(f"the moderngl package is not installed ({exc})") from exc
        try:
            ctx = moderngl.create_standalone_context(backend="egl", require=REQUIRED_GL)
        except Exception as exc:
            # Try without the version requirement to report what *was* found.
            found = ""
            try:
                probe = moderngl.create_standalone_context(backend="egl")
                found = (f"; found OpenGL {probe.version_code // 100}.{probe.version_code % 100 // 10}"
                         f" ({probe.info.get('GL_RENDERER', '?')})")
                probe.release()
            except Exception:
                pass
            raise GLContextError(
                f"cannot create a headless OpenGL {REQUIRED_GL // 100}.{REQUIRED_GL % 100 // 10} core "
                f"context through EGL: {_explain(exc)}{found}"
            ) from exc
        if ctx.version_code < REQUIRED_GL:
            v = ctx.version_code
            ctx.release()
            raise GLContextError(
                f"OpenGL {REQUIRED_GL // 100}.{REQUIRED_GL % 100 // 10} is required, found {v // 100}.{v % 100 // 10}"
            )
        _CONTEXT = ctx
        return ctx


def gl_info() -> dict:
    """Renderer, vendor and version strings of the context."""
    ctx = get_context()
    return {
        "gl_renderer": ctx.info.get("GL_RENDERER", ""),
        "gl_vendor": ctx.info.get("GL_VENDOR", ""),
        "gl_version": ctx.info.get("GL_VERSION", ""),
    }
