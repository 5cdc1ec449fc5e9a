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

SHARED_DATA = ROOT.parent / "shared" / "data"
SAMPLE_DATA = ROOT / "sample_data"


# bpy 4.2 LTS (the `make test-lts` run) crashes with SIGSEGV in its own interpreter teardown once an
# extension that registers PropertyGroups on Object has been enabled (even after it is disabled
# again); bpy 4.3+ does not, and a minimal extension does not. The tests have finished and reported
# by then, so on those versions the session ends with pytest's own exit status via os._exit.
_EXIT_STATUS = None


def pytest_sessionfinish(session, exitstatus):
    global _EXIT_STATUS
    _EXIT_STATUS = int(exitstatus)


def pytest_unconfigure(config):
    bpy_module = sys.modules.get("bpy")
    if bpy_module is not None and tuple(bpy_module.app.version) < (4, 3, 0) and _EXIT_STATUS is not None:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS)
