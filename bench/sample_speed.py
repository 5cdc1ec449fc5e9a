"""SAMPLE dual-space build speed and memory (thesis 4.1 / 5.2 timings; issue 11): one JSON line.

Meshes (``bench/lib/sample_meshes.py``, made by generation, not timed): the Armadillo 43K, a
134K-vertex scan (the Armadillo subdivided and decimated), the Armadillo with three densely refined
spots (67K vertices, up to 8,800 per eps-ball), a 1M-vertex jittered torus, a 1M-vertex subdivided
scan and the 1M-vertex planted sheet.  Each build runs in its own process (``--repeat`` times; the
medians are reported) so that peak memory (the child's ru_maxrss) is per mesh.  Per stage:
wall-clock seconds and process CPU seconds (all threads): on a shared machine the CPU seconds are
the steadier number; the 1-minute load average is recorded before and after each run.

    python bench/sample_speed.py [--threads 2] [--repeat 3] [--meshes a,b] [--sampling auto]
    python bench/sample_speed.py --one NAME [--sampling vertex]     # one build, this process
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(HERE, "lib"))

MESHES = ("armadillo", "scan_134k", "clustered", "torus_1m", "scan_1m", "sheet_1m")


def load(name):
    import sample_meshes

    if name == "sheet_1m":
        s = sample_meshes.planted_sheet(vertices=1_000_000)
        return s.vertices, s.faces
    return getattr(sample_meshes, name)()


def run_one(name, threads, sampling):
    from core.sample.dual_space import DualSpace

    v, f = load(name)
    load_before = os.getloadavg()[0]
    space = DualSpace.build(v, f, threads=threads, sampling=sampling)
    out = {"mesh": name, "vertices": space.n_vertices, "faces": int(len(space.faces)),
           "sampling": space.sampling, "heightmaps": space.report["heightmaps"]}
    out.update({k: round(x, 3) for k, x in space.timings.items()})
    out["peak_memory_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    out["load_avg_1min"] = [round(load_before, 2), round(os.getloadavg()[0], 2)]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--meshes", default=",".join(MESHES))
    ap.add_argument("--sampling", default="auto")
    ap.add_argument("--one", help="build one mesh in this process and print its line")
    args = ap.parse_args()
    if args.one:
        print(json.dumps(run_one(args.one, args.threads, args.sampling)))
        return
    results = []
    for name in args.meshes.split(","):
        load(name)  # make and cache the mesh outside the timed processes
        runs = []
        for _ in range(args.repeat):
            res = subprocess.run([sys.executable, __file__, "--one", name, "--threads",
                                  str(args.threads), "--sampling", args.sampling],
                                 capture_output=True, text=True, check=True)
            runs.append(json.loads(res.stdout.strip().splitlines()[-1]))
        median = {k: float(np.median([r[k] for r in runs])) for k in runs[0]
                  if k.endswith("_s") or k == "peak_memory_mb"}
        results.append({"mesh": name, "vertices": runs[0]["vertices"],
                        "faces": runs[0]["faces"], "sampling": runs[0]["sampling"],
                        "heightmaps": runs[0]["heightmaps"], "median": median,
                        "total_s_runs": [r["total_s"] for r in runs],
                        "load_avg_1min": [r["load_avg_1min"] for r in runs]})
    print(json.dumps({"bench": "sample_speed", "machine": platform.processor() or platform.machine(),
                      "cpus": os.cpu_count(), "threads": args.threads, "repeat": args.repeat,
                      "results": results}))


if __name__ == "__main__":
    main()
