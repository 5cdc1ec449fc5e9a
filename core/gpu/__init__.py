"""Headless OpenGL for the renderers: one moderngl EGL context per process, shader loading from
``gpu_shaders/``, and float offscreen render targets."""
from .context import GLContextError, get_context, gl_info  # noqa: F401
from .shaders import ShaderError, load_program, shader_source  # noqa: F401
from .target import RenderTarget  # noqa: F401
