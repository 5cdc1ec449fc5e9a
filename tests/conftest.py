"""Test session setup shared by tests/core and tests/blender.

Before anything imports bpy or creates a GL context, HOME, XDG_CACHE_HOME, XDG_CONFIG_HOME and
BLENDER_USER_RESOURCES point at a scratch folder, so nothing is written into the user's real
Blender configuration or caches. bpy is imported first when available (pymeshlab ships an older
Embree and must be imported after bpy).
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRATCH = Path(os.environ.get("VOLSAMPLE_TEST_SCRATCH") or tempfile.mkdtemp(prefix="volsample-test-"))
for var, sub in (("HOME", "home"), ("XDG_CACHE_HOME", "cache"), ("XDG_CONFIG_HOME", "config"),
                 ("BLENDER_USER_RESOURCES", "blender-user")):
    os.environ[var] = str(SCRATCH / sub)
    (SCRATCH / sub).mkdir(parents=True, exist_ok=True)

if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

try:  # import order matters: bpy before pymeshlab
    import bpy  # noqa: F401
except ImportError:  # core tests still run without Blender
    pass

SAMPLE_DATA = ROOT / "sample_data"

# ---------------------------------------------------------------------- what may be skipped
# With VOLSAMPLE_STRICT_SKIPS=1 (`make test`, hence .ci/run) a run fails when a test module that
# must run here was skipped as a whole, or when any test skipped for want of something every
# development and CI machine has (REQUIRED_CAPABILITIES, recognised by its skip reason). Only
# the modules in OPTIONAL_MODULES may skip as a whole, and single tests may skip for anything
# else (data beside the repository in ../shared, the bench-only VTK): those are listed, not failed.
STRICT_SKIPS = os.environ.get("VOLSAMPLE_STRICT_SKIPS") == "1"
#: module (relative to the repository) -> why it may be skipped as a whole
OPTIONAL_MODULES = {
    "tests/core/test_real_meshes.py": "real meshes from ../shared/data (extra checks)",
}
#: capability -> skip-reason fragments that mean it is missing
REQUIRED_CAPABILITIES = {
    "headless OpenGL (EGL, GL 4.1+)": ("no headless gl", "glcontexterror", "opengl context"),
    "Blender as the bpy module": ("could not import 'bpy'", "no module named 'bpy'"),
    "Pillow": ("could not import 'pil",),
    "the renderers of core": ("is not in this build",),
}
_SKIPS: list = []  # (module, test id, reason)
_RAN: dict = {}  # module -> number of tests that ran (passed or failed)


def _module_of(report) -> str:
    path = Path(str(report.fspath)).resolve()
    try:
        return path.relative_to(ROOT).as_posix()
    except ValueError:
        return path.as_posix()


def _reason(report) -> str:
    rep = report.longrepr
    if isinstance(rep, tuple) and len(rep) == 3:
        return str(rep[2])
    return str(rep)


def pytest_collectreport(report):
    if report.skipped:
        _SKIPS.append((_module_of(report), report.nodeid, _reason(report)))


def pytest_runtest_logreport(report):
    module = _module_of(report)
    if report.skipped and not hasattr(report, "wasxfail"):
        if report.when in ("setup", "call"):
            _SKIPS.append((module, report.nodeid, _reason(report)))
    elif report.when == "call":
        _RAN[module] = _RAN.get(module, 0) + 1


def skip_violations() -> list[str]:
    """Lines describing the skips a strict run does not allow (empty when there are none)."""
    out = []
    for module, nodeid, reason in _SKIPS:
        low = reason.lower()
        for capability, fragments in REQUIRED_CAPABILITIES.items():
            if any(f in low for f in fragments):
                out.append(f"{nodeid}: skipped without {capability}: {reason}")
                break
    skipped_modules = sorted({m for m, _, _ in _SKIPS if not _RAN.get(m)})
    for module in skipped_modules:
        if module not in OPTIONAL_MODULES:
            reason = next(r for m, _, r in _SKIPS if m == module)
            out.append(f"{module}: the whole module was skipped ({reason}); it must run here")
    return out


# bpy 4.2 LTS (the `make test-lts` run) crashes with SIGSEGV in its own interpreter teardown once an
# extension that registers PropertyGroups on Object has been enabled (even after it is disabled
# again); bpy 4.3+ does not, and a minimal extension does not. The tests have finished and reported
# by then, so on those versions the session ends with pytest's own exit status via os._exit.
_EXIT_STATUS = None


@pytest.hookimpl(tryfirst=True)
def pytest_sessionfinish(session, exitstatus):
    global _EXIT_STATUS
    lines = skip_violations()
    if lines:
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        head = ("skips not allowed here (VOLSAMPLE_STRICT_SKIPS=1)" if STRICT_SKIPS
                else "skips that a strict run (make test, CI) fails on")
        if reporter is not None:
            reporter.write_sep("=", head)
            for line in lines:
                reporter.write_line(line)
        if STRICT_SKIPS and int(session.exitstatus) in (0, 5):
            session.exitstatus = pytest.ExitCode.TESTS_FAILED
    _EXIT_STATUS = int(session.exitstatus)


def pytest_unconfigure(config):
    bpy_module = sys.modules.get("bpy")
    if bpy_module is not None and tuple(bpy_module.app.version) < (4, 3, 0) and _EXIT_STATUS is not None:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS)
