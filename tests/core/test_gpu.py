"""core.gpu: the one headless context, shader loading with file/line errors, float targets."""
from __future__ import annotations

import numpy as np
import pytest

from core.gpu import GLContextError, RenderTarget, ShaderError, get_context, gl_info, load_program, shader_source


def test_one_context_per_process():
    assert get_context() is get_context()
    info = gl_info()
    assert info["gl_renderer"] and get_context().version_code >= 410


def test_context_error_is_clear(monkeypatch):
    import moderngl

    from core.gpu import context

    def fail(*a, **k):
        raise Exception("libEGL.so.1: cannot open shared object file: No such file or directory")

    monkeypatch.setattr(context, "_CONTEXT", None)
    monkeypatch.setattr(moderngl, "create_standalone_context", fail)
    with pytest.raises(GLContextError, match="libegl1"):
        context.get_context()


def test_shader_defines_and_line_numbers(tmp_path):
    (tmp_path / "ok.vert").write_text("#version 430\nin vec2 p;\nvoid main(){ gl_Position = vec4(p * SCALE, 0, 1); }\n")
    src = shader_source("ok.vert", {"SCALE": "2.0"}, directory=tmp_path)
    assert src.splitlines()[0] == "#version 430" and "#define SCALE 2.0" in src and "#line 2" in src
    (tmp_path / "ok.frag").write_text("#version 430\nout vec4 c;\nvoid main(){ c = vec4(1); }\n")
    prog = load_program(get_context(), vertex="ok.vert", fragment="ok.frag", defines={"SCALE": "2.0"}, directory=tmp_path)
    prog.release()
    (tmp_path / "bad.frag").write_text("#version 430\nout vec4 c;\n\nvoid main(){ c = vec4(undefined_thing); }\n")
    with pytest.raises(ShaderError) as err:
        load_program(get_context(), vertex="ok.vert", fragment="bad.frag", defines={"SCALE": "1.0"}, directory=tmp_path)
    assert "bad.frag:4" in str(err.value)
    with pytest.raises(ShaderError, match="not found"):
        shader_source("missing.geom", directory=tmp_path)


def test_render_target_reads_cleared_float_values():
    with RenderTarget(8, 4, attachments=2) as t:
        t.use()
        t.clear((0.5, -2.0, 3.25, 1.0))
        a = t.read(0)
        assert a.shape == (4, 8, 4) and a.dtype == np.float32
        np.testing.assert_array_equal(a, np.broadcast_to(np.float32([0.5, -2.0, 3.25, 1.0]), a.shape))
