"""The one headless GL context of the process, created lazily the way each platform supports it.

* Linux: EGL (glcontext's ``egl`` backend: a surfaceless context on the first EGL device, no
  display server needed; Mesa llvmpipe on a machine without a GPU).
* Windows: WGL (glcontext's default backend there: a hidden window and
  ``wglCreateContextAttribsARB``, core profile).
* macOS: CGL (glcontext's default backend there: ``kCGLOGLPVersion_GL4_Core``, the highest core
  profile the system has, OpenGL 4.1 on every Mac; glcontext takes no version there).

The context asks for the highest core version first (4.6, then 4.5 ... 3.3; a driver refuses a
version it lacks) and records what it got: :func:`capabilities` gives the version, the GLSL
version, the backend and the features the renderers name in their requirements
(:mod:`core.gpu.requirements`). ``GLCONTEXT_GLVERSION`` in the environment (glcontext's own
variable) overrides the version asked for.

A host application (Blender) may have its own GL context current on the calling thread.
Creating ours does not leave it current in the host's place: the host's context is made current
again afterwards, and :func:`gl_scope` makes ours current for a piece of GL work and gives the
host its context back at the end (WGL, CGL, GLX and EGL host contexts; on Linux a GLX host
context is released first, since libglvnd keeps one API's context current per thread). Without a
host context (background Blender, the CLI, tests) ours simply stays current.

This module's ``_CONTEXT`` (with the capabilities and handle recorded with it) is the only global
state in core/ (DEVELOPERS.md, Style).
"""
from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import sys
import threading
from dataclasses import dataclass

#: Versions asked for, highest first (the first the driver grants is kept).
VERSIONS = (460, 450, 440, 430, 420, 410, 330)
#: The lowest version a renderer of ours runs on (macOS core profile).
MIN_GL = 410

_CONTEXT = None
_CAPABILITIES = None
_OWN_HANDLE = None
_LOCK = threading.Lock()


class GLContextError(RuntimeError):
    """No usable headless OpenGL context; the message says what is missing."""


def platform_backend(system: str | None = None) -> tuple[str, str | None]:
    """(name, glcontext backend argument) for ``sys.platform`` (or ``system``): ``('egl', 'egl')``
    on Linux, ``('wgl', None)`` on Windows and ``('cgl', None)`` on macOS (glcontext's default
    backend on those)."""
    system = system or sys.platform
    if system.startswith("win"):
        return "wgl", None
    if system == "darwin":
        return "cgl", None
    return "egl", "egl"


def _version_text(code: int) -> str:
    return f"{code // 100}.{code % 100 // 10}"


def _explain(exc: Exception, backend: str) -> str:
    text = str(exc)
    hints = []
    low = text.lower()
    if backend == "egl" and ("libegl" in low or "egl" in low and ("not found" in low or "cannot" in low or "load" in low)):
        hints.append("the EGL library could not be loaded: install libegl1 and libegl-mesa0 "
                     "(Debian/Ubuntu) or your GPU driver's EGL")
    if "libgl" in low and "not found" in low:
        hints.append("libGL is missing: install libgl1 and libgl1-mesa-dri")
    if backend == "wgl":
        hints.append("update the graphics driver (OpenGL 4.1 core is needed)")
    return text + ("" if not hints else " -- " + "; ".join(hints))


# ---------------------------------------------------------------- the host's current context
def _lib(name: str, fallback: str):
    try:
        if sys.platform.startswith("win"):
            return ctypes.WinDLL(name)
        return ctypes.CDLL(ctypes.util.find_library(name) or fallback)
    except OSError:
        return None


def _fn(lib, name, restype=ctypes.c_void_p, argtypes=()):
    f = getattr(lib, name)
    f.restype, f.argtypes = restype, list(argtypes)
    return f


def _current_bindings() -> list[tuple[int, object, object]]:
    """The contexts current on this thread, per window-system API, as ``(handle, release,
    restore)`` (``release`` None where nothing must be released for ours to become current)."""
    vp = ctypes.c_void_p
    found = []
    try:
        if sys.platform.startswith("win"):
            gl = _lib("opengl32", "opengl32")
            if gl is not None:
                hglrc, hdc = _fn(gl, "wglGetCurrentContext")(), _fn(gl, "wglGetCurrentDC")()
                make = _fn(gl, "wglMakeCurrent", ctypes.c_int, (vp, vp))
                if hglrc:
                    found.append((hglrc, None, lambda m=make, d=hdc, c=hglrc: m(d, c)))
            return found
        if sys.platform == "darwin":
            cgl = _lib("OpenGL", "/System/Library/Frameworks/OpenGL.framework/OpenGL")
            if cgl is not None:
                cur = _fn(cgl, "CGLGetCurrentContext")()
                if cur:
                    set_current = _fn(cgl, "CGLSetCurrentContext", ctypes.c_int, (vp,))
                    found.append((cur, None, lambda f=set_current, c=cur: f(c)))
            return found
        egl = _lib("EGL", "libEGL.so.1")
        if egl is not None:
            ctx = _fn(egl, "eglGetCurrentContext")()
            if ctx:
                dpy = _fn(egl, "eglGetCurrentDisplay")()
                surface = _fn(egl, "eglGetCurrentSurface", vp, (ctypes.c_int,))
                draw, read = surface(0x3059), surface(0x305A)  # EGL_DRAW, EGL_READ
                make = _fn(egl, "eglMakeCurrent", ctypes.c_uint, (vp, vp, vp, vp))
                found.append((ctx, None, lambda m=make, a=(dpy, draw, read, ctx): m(*a)))
        glx = _lib("GL", "libGL.so.1")
        if glx is not None and hasattr(glx, "glXGetCurrentContext"):
            ctx = _fn(glx, "glXGetCurrentContext")()
            if ctx:
                dpy = _fn(glx, "glXGetCurrentDisplay")()
                drawable = _fn(glx, "glXGetCurrentDrawable", ctypes.c_ulong)()
                make = _fn(glx, "glXMakeCurrent", ctypes.c_int, (vp, ctypes.c_ulong, vp))
                found.append((ctx, lambda m=make, d=dpy: m(d, 0, None),
                              lambda m=make, a=(dpy, drawable, ctx): m(*a)))
    except (AttributeError, OSError):  # an API that this system lacks: nothing current there
        pass
    return found


def _host_bindings() -> list:
    """Current contexts on this thread that are not ours."""
    return [b for b in _current_bindings() if b[0] != _OWN_HANDLE]


def _give_back(ctx, host) -> None:
    """Make the host's contexts current again (ours released first where the host's API is
    another one: libglvnd refuses a GLX context while an EGL one is current)."""
    if any(release is not None for _h, release, _r in host):
        ctx.__exit__(None, None, None)
    for _handle, _release, restore in host:
        restore()


def _own_handle():
    """The handle of the context current right after ours was made (ours)."""
    for handle, release, _restore in _current_bindings():
        if release is None:  # WGL, CGL or EGL: the API of our context
            return handle
    return None


# ---------------------------------------------------------------- creation
@dataclass(frozen=True)
class GLCapabilities:
    """What the process's context can do: OpenGL and GLSL versions (e.g. 450), the window-system
    backend ('egl', 'wgl', 'cgl'), the driver's strings and a few limits."""

    version: int
    glsl_version: int
    backend: str
    renderer: str
    vendor: str
    version_string: str
    max_texture_size: int
    max_geometry_output_vertices: int

    @property
    def version_text(self) -> str:
        return _version_text(self.version)


def _glsl_code(text: str) -> int:
    try:
        major, minor = text.split()[0].split(".")[:2]
        return int(major) * 100 + int(minor[:2].ljust(2, "0"))
    except (ValueError, IndexError):
        return 0


def _capabilities_of(ctx, backend: str) -> GLCapabilities:
    info = ctx.info
    glsl = _glsl_code(str(info.get("GL_SHADING_LANGUAGE_VERSION", "")))
    return GLCapabilities(
        version=int(ctx.version_code),
        glsl_version=glsl or int(ctx.version_code),
        backend=backend,
        renderer=str(info.get("GL_RENDERER", "")),
        vendor=str(info.get("GL_VENDOR", "")),
        version_string=str(info.get("GL_VERSION", "")),
        max_texture_size=int(info.get("GL_MAX_TEXTURE_SIZE", 0) or 0),
        max_geometry_output_vertices=int(info.get("GL_MAX_GEOMETRY_OUTPUT_VERTICES", 0) or 0),
    )


def _create(moderngl, backend_name: str, backend: str | None):
    """The highest core version the driver grants (see :data:`VERSIONS`)."""
    kw = {"backend": backend} if backend else {}
    versions = VERSIONS
    if backend_name == "cgl" or os.environ.get("GLCONTEXT_GLVERSION"):
        versions = (330,)  # CGL takes no version (it gives 4.1); glcontext's variable wins
    error = None
    for version in versions:
        try:
            return moderngl.create_standalone_context(require=version, **kw)
        except Exception as exc:  # this version refused, or no context at all
            error = exc
    raise error


def get_context():
    """The process's moderngl context (created on first call, see the module docstring).

    Raises :class:`GLContextError` naming the missing library, or the version found when it is
    below :data:`MIN_GL`.
    """
    global _CONTEXT, _CAPABILITIES, _OWN_HANDLE
    if _CONTEXT is not None:
        return _CONTEXT
    with _LOCK:
        if _CONTEXT is not None:
            return _CONTEXT
        try:
            import moderngl
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise GLContextError(f"the moderngl package is not installed ({exc})") from exc
        name, backend = platform_backend()
        host = _host_bindings()
        for _handle, release, _restore in host:
            if release is not None:
                release()
        try:
            ctx = _create(moderngl, name, backend)
        except Exception as exc:
            for _handle, _release, restore in host:
                restore()
            raise GLContextError(
                f"cannot create a headless OpenGL core context through {name.upper()}: "
                f"{_explain(exc, name)}") from exc
        if ctx.version_code < MIN_GL:
            v = ctx.version_code
            renderer = ctx.info.get("GL_RENDERER", "?")
            ctx.release()
            for _handle, _release, restore in host:
                restore()
            raise GLContextError(f"OpenGL {_version_text(MIN_GL)} core is required, found "
                                 f"{_version_text(v)} ({renderer})")
        _OWN_HANDLE = _own_handle()
        _CAPABILITIES = _capabilities_of(ctx, name)
        _CONTEXT = ctx
        _give_back(ctx, host)
        return ctx


def capabilities() -> GLCapabilities:
    """The process's context's :class:`GLCapabilities` (creates the context)."""
    get_context()
    return _CAPABILITIES


@contextlib.contextmanager
def gl_scope():
    """Our context current for the block, the host's (if any) current again after it.

    Renderers called from an application that draws with its own GL context (Blender's UI)
    run inside this; without a host context it only yields the context."""
    ctx = get_context()
    host = _host_bindings()
    if not host:
        yield ctx
        return
    for _handle, release, _restore in host:
        if release is not None:
            release()
    ctx.__enter__()
    try:
        yield ctx
    finally:
        _give_back(ctx, host)


_FLUSH = None


def gl_flush() -> None:
    """``glFlush`` on the current context: queue the commands issued so far to the driver without
    waiting for them (moderngl has ``finish`` only). The symbol comes from the window-system
    library of the platform (``eglGetProcAddress`` on Linux, ``opengl32`` on Windows, the OpenGL
    framework on macOS); where it cannot be found the call does nothing (a flush changes when the
    driver starts the work, never the result)."""
    global _FLUSH
    if _FLUSH is None:
        _FLUSH = _load_flush() or (lambda: None)
    _FLUSH()


def _load_flush():
    try:
        if sys.platform.startswith("win"):
            gl = _lib("opengl32", "opengl32")
            return None if gl is None else _fn(gl, "glFlush", None)
        if sys.platform == "darwin":
            gl = _lib("OpenGL", "/System/Library/Frameworks/OpenGL.framework/OpenGL")
            return None if gl is None else _fn(gl, "glFlush", None)
        egl = _lib("EGL", "libEGL.so.1")
        if egl is None:
            return None
        address = _fn(egl, "eglGetProcAddress", ctypes.c_void_p, (ctypes.c_char_p,))(b"glFlush")
        return ctypes.CFUNCTYPE(None)(address) if address else None
    except (AttributeError, OSError):
        return None


def gl_info() -> dict:
    """Renderer, vendor and version strings of the context, and the backend."""
    caps = capabilities()
    return {
        "gl_renderer": caps.renderer,
        "gl_vendor": caps.vendor,
        "gl_version": caps.version_string,
        "gl_backend": caps.backend,
    }
