"""VF-Ray-GPU of an earlier commit against the working tree, in one process (docs/benchmarks.md,
"VF-Ray speed-up session"): how much a change bought, measured so that the load of a shared
machine hits both sides alike.

The base commit's ``core/`` and ``gpu_shaders/`` are exported (``git archive``) into a temporary
folder and imported as a second package, ``core_base`` (``core`` uses relative imports only);
both renderers run on the working tree's one GL context. Views as ``bench/vfray_vs_vtk.py``
(512 x 512 orthographic, elevation 20, azimuth 30 + 36 k, HAPT's default TF, its datasets);
every view is rendered once untimed, then timed, base and new alternating which goes first; the
result is the median of the per-frame ratios new / base of the wall and CPU times (the process's
CPU time, llvmpipe's threads included), the largest image difference of the first view and the
new renderer's per-kernel profile of the first view.

    python bench/vfray_ab.py --base 07625fa [--datasets spx,blunt] [--frames 10] [--reps 2]

Prints one JSON line.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402
from bench_common import ROOT, LoadMonitor  # noqa: E402


def base_package(commit: str, into: Path):
    """``core_base``: ``core/`` and ``gpu_shaders/`` of ``commit`` under ``into``."""
    data = subprocess.run(["git", "-C", str(ROOT), "archive", commit, "core", "gpu_shaders"],
                          check=True, capture_output=True).stdout
    archive = into / "base.tar"
    archive.write_bytes(data)
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    shutil.move(str(into / "core"), str(into / "core_base"))
    sys.path.insert(0, str(into))
    return importlib.import_module("core_base.render.vfray").VFRayRenderer


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the commit to compare against")
    ap.add_argument("--datasets", default="spx,blunt")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--reps", type=int, default=2, help="passes over the views")
    ap.add_argument("--size", type=int, default=512)
    args = ap.parse_args(argv)

    from core.gpu import get_context
    from core.render.vfray import VFRayRenderer
    from vfray_vs_vtk import load, rotation

    tf, cams = rotation(args.frames, args.size)
    ctx = get_context()
    monitor = LoadMonitor()
    out = {"bench": "vfray_ab", "base": args.base, "size": args.size, "frames": args.frames,
           "reps": args.reps}
    with tempfile.TemporaryDirectory() as tmp:
        base_cls = base_package(args.base, Path(tmp))
        for name in args.datasets.split(","):
            vol = load(name)
            renderers = {"base": base_cls(vol, max_image_pixels=args.size ** 2, ctx=ctx),
                         "new": VFRayRenderer(vol, max_image_pixels=args.size ** 2, ctx=ctx)}
            times = {k: [] for k in renderers}
            first = {}
            try:
                for r in renderers.values():
                    r.render(cams[0], tf)  # compilation, list sizes
                for rep in range(args.reps):
                    for k, cam in enumerate(cams):
                        monitor.sample()
                        order = list(renderers.items())
                        for key, r in (order if (rep + k) % 2 == 0 else order[::-1]):
                            r.render(cam, tf)
                            c0, w0 = time.process_time(), time.perf_counter()
                            img, _ = r.render(cam, tf)
                            times[key].append(((time.perf_counter() - w0) * 1e3,
                                               (time.process_time() - c0) * 1e3))
                            if rep == 0 and k == 0:
                                first[key] = img
                _, profile = renderers["new"].render(cams[0], tf, profile=True)
            finally:
                for r in renderers.values():
                    r.release()
            base, new = np.array(times["base"]), np.array(times["new"])
            ratio = np.median(new / base, axis=0)
            out[name] = {
                "base_ms": round(float(np.median(base[:, 0])), 1),
                "base_cpu_ms": round(float(np.median(base[:, 1])), 1),
                "new_ms": round(float(np.median(new[:, 0])), 1),
                "new_cpu_ms": round(float(np.median(new[:, 1])), 1),
                "paired_wall_ratio": round(float(ratio[0]), 3),
                "paired_cpu_ratio": round(float(ratio[1]), 3),
                "max_abs_diff": float(np.abs(first["new"] - first["base"]).max()),
                "new_profile_ms": {k: round(v, 2) for k, v in profile.items() if k.endswith("_ms")},
            }
    out.update(monitor.summary())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
