"""Headless OpenGL for the renderers: one moderngl context per process (EGL on Linux, WGL on
Windows, CGL on macOS), what it can run (capabilities, per-renderer requirements), shader
loading from ``gpu_shaders/``, and float offscreen render targets."""
from .context import (GLCapabilities, GLContextError, capabilities, get_context, gl_flush,  # noqa: F401
                      gl_info, gl_scope)
from .requirements import GLRequirement, GLRequirementError, requires  # noqa: F401
from .shaders import ShaderError, load_compute, load_program, shader_source  # noqa: F401
from .target import RenderTarget  # noqa: F401
