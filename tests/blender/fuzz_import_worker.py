"""File > Import of fuzz cases in background Blender (issue 17), one JSON line per case.

    python tests/blender/fuzz_import_worker.py EXTENSION.zip < cases.jsonl

Installs the extension from its zip (as a user would, into the sandboxed user folders the
caller's environment names), limits the address space (``FUZZ_MEMORY_BYTES`` beyond what Blender
holds then, ``resource.setrlimit``), then for each case calls ``volsample.volume_import`` with the
file and the raw options the import dialog has (dimensions, type, spacing). Prints
``{"start": id}`` before and ``{"id", "outcome", ...}`` after each case. Outcomes:

* ``imported``: one new object (then removed, with its data);
* ``reported``: the operator was cancelled with an error report naming the file and the cause,
  and nothing was added to the file (objects, meshes, textures, images);
* ``leaked``: cancelled, but datablocks were left behind;
* ``unclear``: a report without the file's name or with a bare library message, or a Python
  traceback escaping the operator;
* ``blowup``: the "Out of memory" report (the reader allocated before checking).
A crash or a hang kills the process; the parent counts it. After the last case the worker
checks Blender still works (a new mesh object) and prints ``{"alive": true}``.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "core"))
from fuzz_worker import BARE, serve  # noqa: E402

MODULE = "bl_ext.user_default.volsample"
COLLECTIONS = ("objects", "meshes", "textures", "images", "materials")


def _counts():
    return {k: len(getattr(bpy.data, k)) for k in COLLECTIONS}


def _operator_args(case) -> dict:
    kw = {"filepath": case["load"]}
    opts = case["options"]
    if "dims" in opts:
        kw["raw_dims"] = [int(x) for x in opts["dims"]]
    if "dtype" in opts:
        kw["raw_dtype"] = opts["dtype"]
    if "spacing" in opts:
        kw["raw_spacing"] = [float(x) for x in opts["spacing"]]
    return kw


def run_case(case) -> dict:
    out = {"id": case["id"]}
    files = list(case["files"].values())
    before = _counts()
    objects = set(bpy.data.objects)
    try:
        result = bpy.ops.volsample.volume_import(**_operator_args(case))
    except RuntimeError as exc:  # the operator's error report
        msg = str(exc)
        out["message"] = msg[:600]
        named = any(f in msg for f in files)
        if "Out of memory" in msg:
            out["outcome"] = "blowup"
        elif _counts() != before:
            out["outcome"] = "leaked"
        elif named and not any(b in msg for b in BARE) and "Traceback" not in msg:
            out["outcome"] = "reported"
        else:
            out["outcome"] = "unclear"
        return out
    except Exception as exc:  # a traceback out of the operator
        out["message"] = f"{type(exc).__name__}: {exc}"[:600]
        out["outcome"] = "unclear"
        return out
    new = set(bpy.data.objects) - objects
    if result == {"FINISHED"} and len(new) == 1:
        out["outcome"] = "imported"
        obj = new.pop()
        mesh, tex = obj.data, obj.volsample_volume.tf_texture
        out["faces"] = len(mesh.polygons)
        bpy.data.objects.remove(obj)
        bpy.data.meshes.remove(mesh)
        if tex is not None and tex.users == 0:
            bpy.data.textures.remove(tex)
        importlib_dc().clear()
    else:
        out["outcome"] = "unclear"
        out["message"] = f"result {sorted(result)} with {len(new)} new objects"
    return out


def importlib_dc():
    import importlib

    return importlib.import_module(f"{MODULE}.addon.volume.data_cache")


def main() -> int:
    zip_path = sys.argv[1]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if MODULE not in bpy.context.preferences.addons:
        res = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                       enable_on_install=True)
        if res != {"FINISHED"}:
            raise SystemExit(f"could not install {zip_path}: {res}")
    serve(run_case, memory_default=1 << 30, seconds_default=30)
    # Blender is alive: it still makes and frees an object
    mesh = bpy.data.meshes.new("alive")
    obj = bpy.data.objects.new("alive", mesh)
    bpy.context.scene.collection.objects.link(obj)
    bpy.data.objects.remove(obj)
    bpy.data.meshes.remove(mesh)
    print(json.dumps({"alive": True}), flush=True)
    sys.stdout.flush()
    os._exit(0)  # bpy 4.2 may crash in its own teardown after an extension ran (tests/conftest.py)


if __name__ == "__main__":
    sys.exit(main())
