"""GL versions and capabilities (issue 12, section 3): the context records what it got, every
renderer declares what it needs, and the 4.1 paths (macOS's core profile) render on a GL 4.1
context exactly as on the development machine's 4.5 -- tested with Mesa's version override in a
subprocess (tests/core/gl_matrix.py)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.gpu import GLCapabilities, GLRequirementError, capabilities, requires, shader_source
from core.gpu.context import platform_backend

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
from gl_matrix import GL41_ENV, render_matrix  # noqa: E402


def _caps(version, glsl=None):
    return GLCapabilities(version=version, glsl_version=glsl or version, backend="test",
                          renderer="Test GL", vendor="test", version_string=str(version),
                          max_texture_size=16384, max_geometry_output_vertices=1024)


def test_backend_per_platform():
    assert platform_backend("linux") == ("egl", "egl")
    assert platform_backend("win32") == ("wgl", None)
    assert platform_backend("darwin") == ("cgl", None)


def test_context_records_the_highest_version():
    caps = capabilities()
    assert caps.backend == platform_backend()[0]
    assert caps.version >= 410 and caps.glsl_version >= caps.version // 10 * 10
    # what the driver reports as its version string starts with the recorded version
    assert caps.version_string.startswith(caps.version_text)


def test_requirements_say_what_is_missing():
    compute = requires(430, "compute_shaders", "storage_buffers")
    assert compute.unmet(_caps(450)) is None and compute.unmet(_caps(430)) is None
    reason = compute.unmet(_caps(410))
    assert "4.3" in reason and "compute shaders" in reason and "4.1" in reason and "Test GL" in reason
    with pytest.raises(GLRequirementError, match="needs OpenGL 4.3"):
        compute.check(_caps(410))
    assert requires(410, "geometry_shaders").unmet(_caps(410)) is None
    assert "4.1" in requires(410, "geometry_shaders").unmet(_caps(330))
    with pytest.raises(ValueError, match="storage_buffers needs OpenGL 4.3"):
        requires(410, "storage_buffers")  # a declaration below its own features
    with pytest.raises(ValueError, match="unknown GL feature"):
        requires(410, "ray_tracing")


def test_renderers_declare_their_gl():
    from core.render import hapt, ptint

    assert hapt.GL_REQUIRES["attributes"].version == 410
    assert "geometry_shaders" in hapt.GL_REQUIRES["attributes"].features
    assert hapt.GL_REQUIRES["ssbo"].version == 430
    assert "storage_buffers" in hapt.GL_REQUIRES["ssbo"].features
    assert ptint.GL_REQUIRES.version == 410
    from core.render import vfray

    assert vfray.GL_REQUIRES.version == 430
    assert set(vfray.GL_REQUIRES.features) == {"compute_shaders", "storage_buffers"}


def test_shader_version_line_raised_only_when_asked(tmp_path):
    (tmp_path / "a.vert").write_text("#version 410\nvoid main(){}\n")
    assert shader_source("a.vert", directory=tmp_path).splitlines()[0] == "#version 410"
    assert shader_source("a.vert", directory=tmp_path, version=430).splitlines()[0] == "#version 430"
    assert shader_source("a.vert", directory=tmp_path, version=330).splitlines()[0] == "#version 410"


def test_shaders_of_the_41_paths_are_glsl_410():
    """The files state the lowest version they compile with; only HAPT's ssbo path asks for
    more (through its requirement). Compute shaders (VF-Ray) exist from 4.3 on."""
    for path in sorted((ROOT / "gpu_shaders").glob("*")):
        first = path.read_text().splitlines()[0]
        if path.suffix != ".glsl":  # included snippets have no #version
            assert first == ("#version 430" if path.suffix == ".comp" else "#version 410"), (path.name, first)


@pytest.fixture(scope="module")
def gl41(tmp_path_factory):
    out = tmp_path_factory.mktemp("gl41") / "matrix.npz"
    env = {**os.environ, **GL41_ENV}
    res = subprocess.run([sys.executable, str(HERE / "gl_matrix.py"), str(out)], env=env,
                         capture_output=True, text=True, timeout=600, cwd=str(ROOT))
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    return dict(np.load(out)), json.loads(out.with_suffix(".json").read_text())


def test_gl41_context_is_41_and_says_why_43_paths_are_missing(gl41):
    _, report = gl41
    assert report["version"] == 410 and report["glsl_version"] == 410
    assert "needs OpenGL 4.3" in report["compute_unmet"] and "compute shaders" in report["compute_unmet"]
    assert report["ssbo_error"] and "ssbo" in report["ssbo_error"] and "4.3" in report["ssbo_error"]
    # VF-Ray on the 4.1 context: refused with the reason, before any compute shader is compiled
    for key in ("vfray_problem", "vfray_error"):
        assert report[key].startswith("VF-Ray needs OpenGL 4.3 (compute shaders"), report[key]
        assert "this context has OpenGL 4.1" in report[key], report[key]


def test_41_paths_render_at_gl41_as_at_gl45(gl41):
    images41, _ = gl41
    here = render_matrix()  # this process: the development context (4.5 on llvmpipe)
    assert sorted(here) == sorted(images41)
    for name, image in here.items():
        assert image[..., 3].max() > 0.2, name  # something was drawn
        np.testing.assert_allclose(images41[name], image, rtol=0, atol=1e-6, err_msg=name)


def test_gl_scope_gives_a_host_context_back():
    """A host (Blender's UI) with its own EGL context current: our work runs on ours, and the
    host's is current again afterwards (and after our context is created)."""
    import ctypes
    import ctypes.util

    import moderngl

    from core.gpu import get_context, gl_scope

    egl = ctypes.CDLL(ctypes.util.find_library("EGL") or "libEGL.so.1")
    egl.eglGetCurrentContext.restype = ctypes.c_void_p
    ours = get_context()
    with gl_scope():
        own_handle = egl.eglGetCurrentContext()
    host = moderngl.create_standalone_context(backend="egl")  # now current, like a host's
    try:
        host_handle = egl.eglGetCurrentContext()
        assert host_handle and host_handle != own_handle
        with gl_scope() as ctx:
            assert ctx is ours and egl.eglGetCurrentContext() == own_handle
            buf = ctx.buffer(np.arange(4, dtype="f4").tobytes())
            assert np.frombuffer(buf.read(), dtype="f4").tolist() == [0, 1, 2, 3]
            buf.release()
        assert egl.eglGetCurrentContext() == host_handle
    finally:
        host.release()
        ours.__enter__()  # ours current again for the rest of the session (no host any more)
    assert egl.eglGetCurrentContext() == own_handle


def test_creating_our_context_leaves_the_hosts_current():
    script = (
        "import ctypes, ctypes.util, sys, moderngl\n"
        f"sys.path.insert(0, {str(ROOT)!r})\n"
        "egl = ctypes.CDLL(ctypes.util.find_library('EGL') or 'libEGL.so.1')\n"
        "egl.eglGetCurrentContext.restype = ctypes.c_void_p\n"
        "host = moderngl.create_standalone_context(backend='egl')\n"
        "before = egl.eglGetCurrentContext()\n"
        "from core.gpu import capabilities, gl_scope\n"
        "caps = capabilities()\n"
        "after = egl.eglGetCurrentContext()\n"
        "with gl_scope() as ctx:\n"
        "    inside = egl.eglGetCurrentContext()\n"
        "print(bool(before), before == after, inside != before, egl.eglGetCurrentContext() == before,"
        " caps.version >= 410)\n")
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.split() == ["True"] * 5, res.stdout


def test_compute_shader_loading_names_file_and_line(tmp_path):
    from core.gpu import ShaderError, get_context, load_compute

    ctx = get_context()
    if requires(430, "compute_shaders").unmet(capabilities()):
        pytest.skip("this context has no compute shaders")  # not reached on the 4.5 machines here
    (tmp_path / "ok.comp").write_text(
        "#version 430\nlayout(local_size_x = 4) in;\nlayout(std430, binding = 0) buffer B { float v[]; };\n"
        "void main() { v[gl_GlobalInvocationID.x] = float(gl_GlobalInvocationID.x) * SCALE; }\n")
    cs = load_compute(ctx, "ok.comp", defines={"SCALE": "2.0"}, directory=tmp_path)
    buf = ctx.buffer(reserve=16)
    buf.bind_to_storage_buffer(0)
    cs.run(group_x=1)
    assert np.frombuffer(buf.read(), dtype="f4").tolist() == [0.0, 2.0, 4.0, 6.0]
    buf.release()
    cs.release()
    (tmp_path / "bad.comp").write_text("#version 430\nlayout(local_size_x = 1) in;\n\nvoid main() { nope = 1; }\n")
    with pytest.raises(ShaderError, match="bad.comp:4"):
        load_compute(ctx, "bad.comp", directory=tmp_path)
