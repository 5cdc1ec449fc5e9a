"""The skip check of tests/conftest.py (issue 12, section 4): with VOLSAMPLE_STRICT_SKIPS=1
(`make test`, .ci/run) a run fails when a test skips for want of something every machine here
has, or when a whole module is skipped; optional extras (../shared data) may still skip."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parents[1]

CASES = {
    "no_gl": "import pytest\n\ndef test_a():\n    pytest.skip('no headless GL: libEGL missing')\n",
    "no_bpy": "import pytest\nbpy = pytest.importorskip('bpy_that_is_not_there')\n"
              "def test_a():\n    pass\n",
    "module_skipped": "import pytest\npytestmark = pytest.mark.skipif(True, reason='data gone')\n"
                      "def test_a():\n    pass\n\ndef test_b():\n    pass\n",
    "optional_skip": "import pytest\n\ndef test_runs():\n    pass\n\n"
                     "def test_extra():\n    pytest.skip('an extra real mesh is not available')\n",
}


def _run(tmp_path, body, strict):
    path = tmp_path / "test_case.py"
    path.write_text(body)
    env = {**os.environ, "PYTHONPATH": str(TESTS), "VOLSAMPLE_STRICT_SKIPS": "1" if strict else "0"}
    return subprocess.run([sys.executable, "-m", "pytest", str(path), "-q", "-p", "no:cacheprovider",
                           "-p", "conftest", "--rootdir", str(tmp_path)],
                          env=env, capture_output=True, text=True, timeout=300, cwd=str(tmp_path))


@pytest.mark.parametrize("case,strict_fails", [("no_gl", True), ("no_bpy", True),
                                                ("module_skipped", True), ("optional_skip", False)])
def test_strict_run_fails_on_required_skips(tmp_path, case, strict_fails):
    strict = _run(tmp_path, CASES[case], strict=True)
    assert (strict.returncode != 0) == strict_fails, strict.stdout[-3000:] + strict.stderr[-2000:]
    if strict_fails:
        assert "skips not allowed here" in strict.stdout
    if case == "no_gl":  # without the variable the same skip is listed, not failed
        relaxed = _run(tmp_path, CASES[case], strict=False)
        assert relaxed.returncode in (0, 5), relaxed.stdout[-3000:]  # 5: every test skipped
        assert "skips that a strict run" in relaxed.stdout
