"""Run one hostile mesh through the SAMPLE command line (build, query, propagate uv / crater / edit)
in this process and print one JSON line per step: {"step", "rc", "stderr", "out"}.

The test (tests/core/test_hostile_meshes.py) starts this script once per mesh in a subprocess, so
a native abort in any step fails that mesh's test instead of killing the test run, and the
imports are paid once per mesh rather than once per step.

    python tests/core/hostile_driver.py MESH OUT_FOLDER
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, ROOT)


def _step(name, argv):
    from core.sample.__main__ import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse
            rc = exc.code
    print(json.dumps({"step": name, "rc": rc, "stderr": err.getvalue(), "out": out.getvalue()}),
          flush=True)
    return rc


def main(mesh, folder):
    space = os.path.join(folder, "space.npz")
    if _step("build", ["build", mesh, "--out", space]) != 0:
        return
    common = [mesh, space, "--vertex", "0", "--k", "3", "--region-radius", "0.1"]
    _step("query", ["query"] + common)
    _step("query_threshold", ["query", mesh, space, "--vertex", "0"])
    for apply in ("uv", "crater"):
        _step(f"propagate_{apply}", ["propagate"] + common
              + ["--apply", apply, "--out", os.path.join(folder, f"{apply}.obj")])
    # an edit: the crater's output is the exemplar edited (same topology, same vertex order)
    crater = os.path.join(folder, "crater.obj")
    if os.path.isfile(crater) and mesh.lower().endswith(".obj"):
        _step("propagate_edit", ["propagate"] + common
              + ["--apply", "edit", "--edited", crater, "--out", os.path.join(folder, "edit.obj")])


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
