"""Loading GLSL stages from ``gpu_shaders/`` (one file per stage), with readable errors.

A stage file may start with ``#version``; :func:`shader_source` can prepend ``#define`` lines
(after the ``#version`` line) so one file serves several program variants. Compile errors are
re-raised as :class:`ShaderError` naming the file and the line in it.
"""
from __future__ import annotations

import re
from pathlib import Path

SHADER_DIR = Path(__file__).resolve().parent.parent.parent / "gpu_shaders"


class ShaderError(RuntimeError):
    """A shader failed to compile or link; the message names the file and line."""


def shader_source(name: str, defines: dict | None = None, directory: Path | None = None,
                  version: int | None = None) -> str:
    """Text of ``gpu_shaders/<name>`` with ``defines`` inserted after ``#version``.

    ``version`` (e.g. 430) replaces the file's ``#version`` line when it is higher: a file states
    the lowest GLSL version it compiles with (``#version 410`` for the paths that must run on
    macOS), and a program variant that needs more (a storage-buffer path) asks for it, either
    with ``version`` or with the entry ``GLSL_VERSION`` of ``defines`` (read here, not emitted
    as a #define). A ``#line`` directive restores the file's own line numbers for error messages.
    """
    defines = dict(defines or {})
    asked = defines.pop("GLSL_VERSION", None)
    if asked is not None:
        version = max(int(asked), int(version or 0))
    path = Path(directory or SHADER_DIR) / name
    if not path.is_file():
        raise ShaderError(f"shader file not found: {path}")
    text = _expand_includes(path.read_text(), name, Path(directory or SHADER_DIR))
    lines = text.splitlines()
    head, body_start = "", 0
    if lines and lines[0].startswith("#version"):
        head, body_start = lines[0] + "\n", 1
        m = re.match(r"#version\s+(\d+)", lines[0])
        if version is not None and m and int(version) > int(m.group(1)):
            head = f"#version {int(version)}\n"
    elif version is not None:
        head = f"#version {int(version)}\n"
    extra = "".join(f"#define {k} {v}\n" for k, v in (defines or {}).items())
    return head + extra + f"#line {body_start + 1}\n" + "\n".join(lines[body_start:]) + "\n"


def _expand_includes(text: str, name: str, directory: Path, depth: int = 0) -> str:
    """``#include "file.glsl"`` lines replaced by that file's text (itself expanded, 8 levels at
    most), each followed by a ``#line`` back to the including file's numbering."""
    if "#include" not in text:
        return text
    if depth >= 8:
        raise ShaderError(f"{name}: #include nested more than 8 levels")
    out = []
    for number, line in enumerate(text.splitlines(), start=1):
        m = re.match(r'^\s*#include\s+"([^"]+)"\s*$', line)
        if m:
            inc = directory / m.group(1)
            if not inc.is_file():
                raise ShaderError(f"{name}:{number}: included file not found: {inc}")
            out += _expand_includes(inc.read_text(), m.group(1), directory, depth + 1).splitlines()
            out.append(f"#line {number + 1}")
        else:
            out.append(line)
    return "\n".join(out)


_LINE_PATTERNS = (
    re.compile(r"^\s*\d+:(\d+)\(\d+\)"),  # Mesa: 0:12(5): error
    re.compile(r"ERROR:\s*\d+:(\d+)"),  # NVIDIA/AMD style
    re.compile(r"^\s*\d+\((\d+)\)"),  # NVIDIA: 0(12) : error
)




def load_program(ctx, *, vertex: str, fragment: str | None = None, geometry: str | None = None,
                 defines: dict | None = None, varyings: tuple = (), directory: Path | None = None,
                 version: int | None = None):
    """Compile and link a moderngl program from stage files in ``gpu_shaders/`` (``version``:
    the GLSL version the program needs when above the files' own, see :func:`shader_source`).

    On failure the driver's log is rewritten so each message names the failing stage's file and
    line (``hapt.geom:42: ...``), and :class:`ShaderError` is raised.
    """
    import moderngl

    files = {"vertex": vertex, "geometry": geometry, "fragment": fragment}
    files = {k: v for k, v in files.items() if v}
    sources = {k: shader_source(v, defines, directory, version) for k, v in files.items()}
    try:
        return ctx.program(
            vertex_shader=sources["vertex"],
            geometry_shader=sources.get("geometry"),
            fragment_shader=sources.get("fragment"),
            varyings=varyings,
        )
    except moderngl.Error as exc:
        raise _shader_error(exc, files) from exc


def load_compute(ctx, compute: str, *, defines: dict | None = None, directory: Path | None = None,
                 version: int | None = None):
    """Compile a moderngl compute shader from ``gpu_shaders/<compute>`` (GL 4.3; declare
    ``requires(430, "compute_shaders", ...)`` and check it before calling). Errors as
    :func:`load_program`'s."""
    import moderngl

    try:
        return ctx.compute_shader(shader_source(compute, defines, directory, version))
    except moderngl.Error as exc:
        raise _shader_error(exc, {"compute": compute}) from exc


def _shader_error(exc: Exception, files: dict) -> ShaderError:
    """The driver's log with each message naming the failing stage's file and line."""
    msg = str(exc)
    stage = next((s for s in files if s.upper() + "_SHADER" in msg.upper()), None)
    if stage is None and len(files) == 1:
        stage = next(iter(files))
    where = files.get(stage) if stage else None
    lines = []
    for line in msg.splitlines():
        for pat in _LINE_PATTERNS:
            m = pat.search(line)
            if m and where:
                line = f"{where}:{m.group(1)}: {line.strip()}"
                break
        lines.append(line)
    prefix = f"{where}: " if where else ", ".join(files.values()) + ": "
    return ShaderError(prefix + "compile/link error\n" + "\n".join(lines))
