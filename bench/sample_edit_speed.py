"""SAMPLE query and propagation speed, and the saved space (thesis 5.2: one query 0.02 s on 108K
vertices; one scale parameterised in 0.01 s, propagated to 57 scales in 0.26 s; detail transfer
0.29 s; issue 11: the same on a 134K-vertex scan, and the saved space <= 40 MB there).

Meshes: sample_data/bumpy-cube.obj subdivided once (about 80K vertices, the thesis's
size) and the 134K scan of ``bench/lib/sample_meshes.py``.  The exemplar is the vertex with the
largest heightmap relief among 4,000 random vertices (a bump top on the cube), k = 50 regions.
Medians (seconds) of 20 queries and 5 propagations, process CPU time beside them; the first
propagation after ``DualSpace.load`` (which builds the Embree scene) is reported on its own.
Prints one JSON line.
"""
import json
import os
import platform
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(HERE, "lib"))
sys.path.insert(0, HERE)

from bench_common import data_file  # noqa: E402

from core.sample.detail import propagate_crater  # noqa: E402
from core.sample.dual_space import DualSpace  # noqa: E402
from core.sample.mesh import load_mesh  # noqa: E402
from core.sample.parameterize import exemplar_parameterization, propagate_parameterization  # noqa: E402
from core.sample.propagate import exemplar_region, plan_propagation  # noqa: E402
from core.sample.query import similar_regions  # noqa: E402
import sample_meshes  # noqa: E402


def median_time(fn, repeat, cpu=None, name=None):
    """Median wall time (and, under ``name`` in ``cpu``, the median process CPU time: the machine
    is shared, and CPU time is less disturbed by other load than wall time)."""
    ts, cs = [], []
    out = None
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        ts.append(time.perf_counter() - t)
        cs.append(time.process_time() - c)
    if cpu is not None and name:
        cpu[name] = round(float(np.median(cs)), 4)
    return float(np.median(ts)), out


def measure(name, v, f):
    cpu = {}
    t = time.perf_counter()
    space = DualSpace.build(v, f)
    build_s = time.perf_counter() - t
    rng = np.random.default_rng(0)
    probe = rng.choice(space.n_vertices, min(4000, space.n_vertices), replace=False)
    h = space.heightmaps_at(probe)
    ex = int(probe[np.nanargmax(np.nanmax(h, axis=(1, 2)) - np.nanmin(h, axis=(1, 2)))])
    q_k_s, res = median_time(lambda: similar_regions(space, ex, k=50), 20, cpu, "query_k50_s")
    tau = space.default_threshold(ex)
    q_tau_s, res_tau = median_time(lambda: similar_regions(space, ex, threshold=tau), 20, cpu,
                                   "query_threshold_s")
    exemplar = exemplar_region(space, ex)
    param_s, _ = median_time(lambda: exemplar_parameterization(space, exemplar), 5)
    plan_s, plan = median_time(lambda: plan_propagation(space, exemplar, res.centres), 5, cpu,
                               "plan_s")
    uv_s, _ = median_time(lambda: propagate_parameterization(space, exemplar, res.centres), 5,
                          cpu, "propagate_uv_50_s")
    crater_s, _ = median_time(lambda: propagate_crater(space, exemplar, res.centres), 5, cpu,
                              "propagate_crater_50_s")
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "space.npz")
        save_s, _ = median_time(lambda: space.save(path), 3)
        size = os.path.getsize(path)
        load_s, loaded = median_time(lambda: DualSpace.load(path, v, f), 3)
        t = time.perf_counter()
        propagate_parameterization(loaded, exemplar_region(loaded, ex), res.centres)
        first_uv_s = time.perf_counter() - t
    return {
        "mesh": name, "vertices": space.n_vertices, "sampling": space.sampling,
        "build_s": round(build_s, 2), "query_k50_s": round(q_k_s, 4),
        "query_threshold_s": round(q_tau_s, 4), "threshold_regions": len(res_tau),
        "regions": len(res), "exemplar_vertices": int(len(exemplar.vertices)),
        "target_vertices": int(len(plan.vertices)),
        "parameterize_exemplar_s": round(param_s, 4), "plan_s": round(plan_s, 4),
        "plan_parts": {k: round(x, 4) for k, x in plan.timings.items()},
        "propagate_uv_50_s": round(uv_s, 4), "propagate_crater_50_s": round(crater_s, 4),
        "first_propagate_uv_after_load_s": round(first_uv_s, 4),
        "saved_mb": round(size / 2 ** 20, 2), "save_s": round(save_s, 3),
        "load_s": round(load_s, 3), "cpu_s": cpu}


def main():
    import trimesh

    runs = []
    load = [round(os.getloadavg()[0], 2)]
    v, f = load_mesh(str(data_file("bumpy-cube.obj", "meshes")))
    runs.append(measure("bumpy-cube x4", *trimesh.remesh.subdivide(v, f)))
    runs.append(measure("scan_134k", *sample_meshes.scan_134k()))
    load.append(round(os.getloadavg()[0], 2))
    print(json.dumps({
        "bench": "sample_edit_speed",
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpus",
        "runs": runs, "load_avg_1min": load,
        "thesis": {"query_s": 0.02, "parameterize_s": 0.01, "propagate_57_s": 0.26,
                   "detail_s": 0.29},
    }))


if __name__ == "__main__":
    main()
