"""SAMPLE query and propagation speed (thesis 5.2: one query 0.02 s on 108K vertices; one scale
parameterised in 0.01 s, propagated to 57 scales in 0.26 s; detail transfer 0.29 s).

Mesh: sample_data/bumpy-cube.obj subdivided once (about 80K vertices) so the
query runs at the thesis's size.  Prints one JSON line with medians (seconds).
"""
import json
import os
import platform
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "bench"))

from bench_common import data_file  # noqa: E402

from core.sample.detail import propagate_crater  # noqa: E402
from core.sample.dual_space import DualSpace  # noqa: E402
from core.sample.mesh import load_mesh  # noqa: E402
from core.sample.parameterize import exemplar_parameterization, propagate_parameterization  # noqa: E402
from core.sample.propagate import exemplar_region, plan_propagation  # noqa: E402
from core.sample.query import similar_regions  # noqa: E402


CPU = {}


def median_time(fn, repeat, name=None):
    """Median wall time (and, under ``name`` in CPU, the median process CPU time: the machine is
    shared, and CPU time is less disturbed by other load than wall time)."""
    ts, cs = [], []
    out = None
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        ts.append(time.perf_counter() - t)
        cs.append(time.process_time() - c)
    if name:
        CPU[name] = round(float(np.median(cs)), 4)
    return float(np.median(ts)), out


def main():
    import trimesh

    path = str(data_file("bumpy-cube.obj", "meshes"))
    v, f = load_mesh(path)
    v, f = trimesh.remesh.subdivide(v, f)
    t = time.perf_counter()
    space = DualSpace.build(v, f)
    build_s = time.perf_counter() - t
    # exemplar: the vertex with the largest heightmap relief (a bump top), 50 regions by k
    relief = np.nanmax(space.heightmaps, axis=(1, 2)) - np.nanmin(space.heightmaps, axis=(1, 2))
    ex = int(np.nanargmax(relief))
    q_k_s, res = median_time(lambda: similar_regions(space, ex, k=50), 20, 'query_k50_s')
    tau = space.default_threshold(ex)
    q_tau_s, res_tau = median_time(lambda: similar_regions(space, ex, threshold=tau), 20)
    exemplar = exemplar_region(space, ex)
    param_s, _ = median_time(lambda: exemplar_parameterization(space, exemplar), 5)
    plan_s, plan = median_time(lambda: plan_propagation(space, exemplar, res.centres), 5, 'plan_s')
    uv_s, _ = median_time(lambda: propagate_parameterization(space, exemplar, res.centres), 5, 'propagate_uv_50_s')
    crater_s, _ = median_time(lambda: propagate_crater(space, exemplar, res.centres), 5, 'propagate_crater_50_s')
    print(json.dumps({
        "bench": "sample_edit_speed", "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpus",
        "vertices": space.n_vertices, "build_s": round(build_s, 2),
        "query_k50_s": round(q_k_s, 4), "query_threshold_s": round(q_tau_s, 4),
        "threshold_regions": len(res_tau), "regions": len(res),
        "exemplar_vertices": int(len(exemplar.vertices)),
        "target_vertices": int(len(plan.vertices)),
        "parameterize_exemplar_s": round(param_s, 4), "plan_s": round(plan_s, 4),
        "plan_parts": {k: round(x, 4) for k, x in plan.timings.items()},
        "propagate_uv_50_s": round(uv_s, 4), "propagate_crater_50_s": round(crater_s, 4),
        "cpu_s": CPU, "load_average": round(os.getloadavg()[0], 2),
        "thesis": {"query_s": 0.02, "parameterize_s": 0.01, "propagate_57_s": 0.26, "detail_s": 0.29},
    }))


if __name__ == "__main__":
    main()
