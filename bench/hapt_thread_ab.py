"""HAPT variants in one process, CPU time per frame split by thread (issue 12 section 2; docs/benchmarks.md).

The variants of ``bench/hapt_variants.py`` (``NAME[:KEY=VALUE,...]``: GLSL defines, render
arguments, ``shaders=REV``, ...), without VTK: the same data, TF, 10-view rotation at 512 x 512
and warm-up view; every variant renders view k before any renders view k + 1, ``--rounds``
times. Per frame it reads each thread's CPU time from ``/proc/self/task/*/schedstat``
(nanoseconds, unlike the 10 ms ticks of ``stat``): the **main** thread (sort, vertex stage,
llvmpipe's triangle setup and binning) and llvmpipe's **rasteriser** threads (rasterisation,
fragment stage, blending) apart, which the process total and the wall time, on a machine other
jobs load, cannot tell apart. Prints one JSON line: per variant the medians of wall, process CPU,
main-thread and rasteriser-thread ms per frame, and the medians of the per-frame ratios to the
first variant.

    python bench/hapt_thread_ab.py [PATH] [--field F] --variant before:shaders=REV --variant after
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

from hapt_variants import build_variants, release_variants, variant_parser  # noqa: E402
from hapt_vs_vtk import scene  # noqa: E402


def thread_ms() -> dict:
    """Thread id -> (name, CPU ms so far) for every thread of this process."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            ns = int(Path(f"/proc/self/task/{tid}/schedstat").read_text().split()[0])
            name = Path(f"/proc/self/task/{tid}/comm").read_text().strip()
        except OSError:  # the thread ended
            continue
        out[tid] = (name, ns / 1e6)
    return out


def main(argv=None):
    args = variant_parser(__doc__.splitlines()[0], rounds=2).parse_args(argv)
    args.no_vtk = True

    vol, tf, cams, warm_cam, out, _ = scene("hapt_thread_ab", args)
    out["load_before"] = os.getloadavg()[0]
    scratch = Path(tempfile.mkdtemp(prefix="hapt_thread_ab_"))
    variants, renders = build_variants(vol, tf, args.variant or ["hapt"], scratch)
    for render in renders.values():
        render(warm_cam)
    main_tid = str(os.getpid())
    rows = {name: {"wall": [], "cpu": [], "main": [], "raster": []} for name in renders}
    for _ in range(args.rounds):
        for cam in cams:
            for name, render in renders.items():
                t0, c0, w0 = thread_ms(), time.process_time(), time.perf_counter()
                render(cam)
                w1, c1, t1 = time.perf_counter(), time.process_time(), thread_ms()
                row = rows[name]
                row["wall"].append((w1 - w0) * 1e3)
                row["cpu"].append((c1 - c0) * 1e3)
                row["main"].append(t1[main_tid][1] - t0[main_tid][1])
                row["raster"].append(sum(ms - t0.get(tid, (name_, 0.0))[1] for tid, (name_, ms) in t1.items()
                                         if name_.startswith("llvmpipe")))
    first = next(iter(rows))
    for name, row in rows.items():
        res = {f"{k}_ms": round(float(np.median(v)), 1) for k, v in row.items()}
        for k in ("wall", "cpu", "main", "raster"):
            ratio = np.asarray(row[k]) / np.maximum(np.asarray(rows[first][k]), 1e-9)
            res[f"{k}_over_{first}"] = round(float(np.median(ratio)), 3)
        out[name] = res
    out["load_after"] = os.getloadavg()[0]
    release_variants(variants, scratch)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
