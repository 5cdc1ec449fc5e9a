"""Run Blender's own extension tool (``blender_ext.py``, shipped inside the bpy wheel).

Usage: ``python tools/blender_ext.py build|validate ...`` (same arguments as Blender's tool).
``find_blender_ext()`` is used by the test harness and tools/package.py.
"""
from __future__ import annotations

import glob
import importlib.util
import os
import runpy
import sys


def find_blender_ext() -> str:
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("bpy is not installed in this Python: run `make venv` first")
    root = list(spec.submodule_search_locations)[0]
    hits = sorted(glob.glob(os.path.join(root, "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py")))
    if not hits:
        raise SystemExit(f"blender_ext.py not found under {root}")
    return hits[-1]


if __name__ == "__main__":
    path = find_blender_ext()
    sys.argv = [path] + sys.argv[1:]
    runpy.run_path(path, run_name="__main__")
