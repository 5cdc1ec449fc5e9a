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
