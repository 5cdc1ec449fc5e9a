"""A CT-sized regular grid through ``python -m core.volume info`` and File > Import (issue 14):
wall time and peak memory, with VTK's NRRD reader as the peer for reading the same file.
Prints one JSON line.

    python bench/grid_import.py [--dims 120,120,130] [--runs 3] [--no-blender]

The grid is generated (int16, a CT-like phantom: an ellipsoidal body at 40 HU with bone-like
shells at 1200 HU and air at -1000 HU around it) and written as a detached NRRD (``.nhdr`` +
``.raw``, the way CT volumes are commonly shipped). Each measurement runs in its own process:

* ``info``: the command a user types, wall clock of the whole process (interpreter start and
  imports included; ``import_only_wall_s`` is a process that only imports), ``in_process_s`` the
  command itself, the peak RSS over the RSS after the imports (``rss_over_imports``) and the peak
  of Python and numpy allocations during the command (``tracemalloc``, ``traced_peak``);
* ``import``: background Blender (the ``bpy`` module) with the extension installed from its zip as
  a user would; wall clock of ``bpy.ops.volsample.volume_import`` and the peak-RSS increase it
  causes (after a warm-up import of a tiny grid, so module loading is not counted);
* ``vtk_read``: ``vtkNrrdReader`` reading the same file (``Update()``), wall clock and the peak-RSS
  increase over the process after ``import vtk``.

``voxel_bytes`` is the file's voxel data (nx*ny*nz*2 for int16); ratios are given against it.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable


def phantom(dims) -> np.ndarray:
    """(nz, ny, nx) int16 CT-like phantom in Hounsfield units."""
    nx, ny, nz = dims
    z, y, x = np.meshgrid(np.linspace(-1, 1, nz), np.linspace(-1, 1, ny), np.linspace(-1, 1, nx),
                          indexing="ij", sparse=True)
    r = np.sqrt((x / 0.8) ** 2 + (y / 0.6) ** 2 + (z / 0.9) ** 2)
    hu = np.where(r < 1.0, 40.0, -1000.0)
    hu = np.where(np.abs(r - 0.85) < 0.05, 1200.0, hu)
    hu = hu + 300.0 * np.exp(-((x - 0.2) ** 2 + (y + 0.1) ** 2 + z ** 2) / 0.02)
    return np.broadcast_to(hu, (nz, ny, nx)).astype(np.int16)


def write_nhdr(folder: Path, dims) -> Path:
    raw = folder / "ct.raw"
    phantom(dims).tofile(raw)
    nhdr = folder / "ct.nhdr"
    nhdr.write_text(
        "NRRD0004\ntype: short\ndimension: 3\n"
        f"sizes: {dims[0]} {dims[1]} {dims[2]}\nspacings: 0.7 0.7 1.25\n"
        f"endian: little\nencoding: raw\ndata file: {raw.name}\n\n")
    return nhdr


def _run(code: str, *args, env=None) -> dict:
    """Run ``code`` in a fresh interpreter; it prints one JSON line. Adds wall time and peak RSS."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([PY, "-c", code, *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
    out, err = proc.communicate()
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"child failed ({proc.returncode}): {err.strip()[-2000:]}")
    d = json.loads(out.strip().splitlines()[-1])
    d["wall_s"] = wall
    return d


_INFO = r"""
import json, resource, sys, time, tracemalloc
mode = sys.argv[1]
from core.volume.__main__ import main
import core.volume.io, core.volume.io.nrrd, core.volume.model, core.volume.tetrahedralize
rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
traced = 0
t = time.perf_counter()
if mode == "info":
    import contextlib, io
    tracemalloc.start()
    with contextlib.redirect_stdout(io.StringIO()) as buf:
        rc = main(["info", sys.argv[2]])
    traced = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    info = json.loads(buf.getvalue())
else:
    rc, info = 0, {}
dt = time.perf_counter() - t
print(json.dumps({"rc": rc, "in_process_s": dt, "peak_rss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "rss_after_imports_kb": rss0, "traced_peak_bytes": traced, "info": info}))
"""

_VTK = r"""
import json, resource, sys, time
import vtk
rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
r = vtk.vtkNrrdReader(); r.SetFileName(sys.argv[1]); r.Update()
dt = time.perf_counter() - t
n = r.GetOutput().GetNumberOfPoints()
print(json.dumps({"in_process_s": dt, "points": n, "peak_rss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "rss_after_imports_kb": rss0}))
"""

_BLENDER = r"""
import bpy, importlib, json, resource, sys, time
zip_path, ct, tiny = sys.argv[1:4]
bpy.ops.wm.read_factory_settings(use_empty=True)
assert bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True) == {"FINISHED"}
importlib.import_module("bl_ext.user_default.volsample")
assert bpy.ops.volsample.volume_import(filepath=tiny) == {"FINISHED"}  # warm-up: modules loaded
for o in list(bpy.data.objects):
    bpy.data.objects.remove(o)
rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
res = bpy.ops.volsample.volume_import(filepath=ct)
dt = time.perf_counter() - t
obj = bpy.context.object
print(json.dumps({"result": sorted(res), "import_s": dt, "peak_rss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "rss_before_kb": rss0, "mesh_faces": len(obj.data.polygons), "mesh_vertices": len(obj.data.vertices)}))
"""


def _blender_env(scratch: Path) -> dict:
    env = dict(os.environ)
    for var, sub in (("HOME", "home"), ("XDG_CACHE_HOME", "cache"), ("XDG_CONFIG_HOME", "config"),
                     ("BLENDER_USER_RESOURCES", "blender-user")):
        (scratch / sub).mkdir(parents=True, exist_ok=True)
        env[var] = str(scratch / sub)
    return env


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--dims", default="120,120,130")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--no-blender", action="store_true")
    args = ap.parse_args(argv)
    dims = tuple(int(x) for x in args.dims.split(","))
    voxel_bytes = int(np.prod(dims)) * 2
    out = {"bench": "grid_import", "dims": list(dims), "voxels": int(np.prod(dims)), "voxel_bytes": voxel_bytes,
           "runs": args.runs, "machine": platform.machine(), "cpus": os.cpu_count(),
           "load_average": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory(prefix="grid-import-") as tmp:
        tmp = Path(tmp)
        ct = write_nhdr(tmp, dims)
        base = _run(_INFO, "imports")
        runs = [_run(_INFO, "info", ct) for _ in range(args.runs)]
        rss = statistics.median(r["peak_rss_kb"] for r in runs) * 1024
        over = statistics.median((r["peak_rss_kb"] - r["rss_after_imports_kb"]) * 1024 for r in runs)
        traced = statistics.median(r["traced_peak_bytes"] for r in runs)
        out["info"] = {"wall_s": statistics.median(r["wall_s"] for r in runs),
                       "in_process_s": statistics.median(r["in_process_s"] for r in runs),
                       "import_only_wall_s": base["wall_s"], "peak_rss_bytes": int(rss),
                       "rss_over_imports_bytes": int(over), "over_voxel_bytes": round(over / voxel_bytes, 2),
                       "traced_peak_bytes": int(traced), "traced_over_voxel_bytes": round(traced / voxel_bytes, 2),
                       "summary": {k: runs[0]["info"].get(k) for k in ("kind", "vertices", "cells", "tetrahedra", "boundary_faces")}}
        try:
            import vtk  # noqa: F401
        except ImportError:
            out["vtk_read"] = None
        else:
            vr = [_run(_VTK, ct) for _ in range(args.runs)]
            vover = statistics.median((r["peak_rss_kb"] - r["rss_after_imports_kb"]) * 1024 for r in vr)
            out["vtk_read"] = {"in_process_s": statistics.median(r["in_process_s"] for r in vr),
                               "rss_over_imports_bytes": int(vover), "over_voxel_bytes": round(vover / voxel_bytes, 2)}
        if not args.no_blender:
            build = tmp / "ext"
            build.mkdir()
            subprocess.run([PY, str(ROOT / "tools" / "blender_ext.py"), "build", "--source-dir", str(ROOT),
                            "--output-dir", str(build)], check=True, capture_output=True)
            zip_path = next(build.glob("*.zip"))
            tiny = tmp / "tiny"
            tiny.mkdir()
            tiny_ct = write_nhdr(tiny, (4, 3, 2))
            br = [_run(_BLENDER, zip_path, ct, tiny_ct, env=_blender_env(tmp / f"scratch{i}")) for i in range(args.runs)]
            bover = statistics.median((r["peak_rss_kb"] - r["rss_before_kb"]) * 1024 for r in br)
            out["import"] = {"import_s": statistics.median(r["import_s"] for r in br),
                             "peak_rss_increase_bytes": int(bover), "over_voxel_bytes": round(bover / voxel_bytes, 2),
                             "mesh_faces": br[0]["mesh_faces"], "mesh_vertices": br[0]["mesh_vertices"]}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
