"""SAMPLE k = 50 query and UV propagation to 50 regions, this checkout against another one (A/B)
in one process, interleaved (issue 11 section 3; the machine is shared, so a before/after pair is
only fair when both sides run at the same moment under the same load).

The other checkout (``--baseline DIR``: any directory holding a ``core/`` package, e.g. a
``git worktree`` or ``git archive`` of main) is imported as a second package beside ``core``.
Each mesh's dual space is built once (by this checkout) and saved; each side loads it with its own
``DualSpace.load``.  The exemplar, targets and repetitions are those of
``bench/sample_edit_speed.py``; the two sides alternate (A B, then B A, ...).  Medians of wall and
process CPU time, plan stage timings, the 1-minute load average at the start and after each
mesh, whether the two sides returned the same centres, and how far apart their plans are.  Prints one JSON line.

    python bench/sample_edit_ab.py --baseline ../main-snapshot [--meshes scan,cube] [--queries 40]
        [--propagations 10]
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(HERE, "lib"))
sys.path.insert(0, HERE)

from bench_common import cpu_model, data_file  # noqa: E402


def _import_checkout(name, root):
    """The ``core`` package of another checkout, imported under ``name``."""
    path = os.path.join(os.path.abspath(root), "core")
    spec = importlib.util.spec_from_file_location(name, os.path.join(path, "__init__.py"),
                                                  submodule_search_locations=[path])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return name


def _sides(baseline):
    sides = {}
    for tag, pkg in (("baseline", _import_checkout("core_baseline", baseline)), ("this", "core")):
        sides[tag] = {m: importlib.import_module(f"{pkg}.sample.{m}")
                      for m in ("dual_space", "propagate", "query", "parameterize")}
    return sides


def _meshes(names):
    import trimesh

    import sample_meshes
    from core.sample.mesh import load_mesh

    for name in names:
        if name == "cube":
            v, f = load_mesh(str(data_file("bumpy-cube.obj", "meshes")))
            yield "bumpy-cube x4", trimesh.remesh.subdivide(v, f)
        elif name == "scan":
            yield "scan_134k", sample_meshes.scan_134k()
        else:
            raise SystemExit(f"unknown mesh {name!r} (use cube, scan)")


def _median(xs, scale=1.0):
    return round(float(np.median(xs)) * scale, 4)


def measure(sides, name, v, f, queries, propagations, tmp):
    from core.sample.dual_space import DualSpace

    path = os.path.join(tmp, "space.npz")
    DualSpace.build(v, f).save(path)
    spaces = {t: s["dual_space"].DualSpace.load(path, v, f) for t, s in sides.items()}
    space = spaces["this"]
    rng = np.random.default_rng(0)
    probe = rng.choice(space.n_vertices, min(4000, space.n_vertices), replace=False)
    h = space.heightmaps_at(probe)
    ex = int(probe[np.nanargmax(np.nanmax(h, axis=(1, 2)) - np.nanmin(h, axis=(1, 2)))])
    found, plans = {}, {}
    for t, s in sides.items():  # warm-up: caches, the Embree scene, k-d tree, adjacency
        found[t] = s["query"].similar_regions(spaces[t], ex, k=50)
        _, plans[t] = s["parameterize"].propagate_parameterization(
            spaces[t], s["propagate"].exemplar_region(spaces[t], ex), found[t].centres)
    rec = {t: {"query_wall": [], "query_cpu": [], "uv_wall": [], "uv_cpu": [], "parts": []}
           for t in sides}
    tags = list(sides)
    for i in range(queries):
        for t in (tags if i % 2 == 0 else tags[::-1]):
            w, c = time.perf_counter(), time.process_time()
            sides[t]["query"].similar_regions(spaces[t], ex, k=50)
            rec[t]["query_wall"].append(time.perf_counter() - w)
            rec[t]["query_cpu"].append(time.process_time() - c)
    for i in range(propagations):
        for t in (tags if i % 2 == 0 else tags[::-1]):
            s = sides[t]
            region = s["propagate"].exemplar_region(spaces[t], ex)
            w, c = time.perf_counter(), time.process_time()
            _, plan = s["parameterize"].propagate_parameterization(spaces[t], region,
                                                                   found[t].centres)
            rec[t]["uv_wall"].append(time.perf_counter() - w)
            rec[t]["uv_cpu"].append(time.process_time() - c)
            rec[t]["parts"].append(plan.timings)
    a, b = plans["baseline"], plans["this"]
    same_regions = bool(np.array_equal(a.vertices, b.vertices) and np.array_equal(a.owner, b.owner))
    plan_diff = {"same_target_vertices": same_regions}
    if same_regions:
        turn = np.angle(np.exp(1j * (a.alphas - b.alphas)))  # alpha and alpha + 2 pi are one rotation
        plan_diff.update({
            "alpha_max_deg": float(np.rad2deg(np.abs(turn).max(initial=0))),
            "translation_max_over_radius": float(np.abs(a.translations - b.translations).max(initial=0)
                                                 / a.exemplar.radius),
            "corner_rows_differing": int(np.count_nonzero(np.any(a.corners != b.corners, axis=1))),
            "hits_differing": int(np.count_nonzero(a.hit != b.hit)),
            "bary_max": float(np.abs(a.bary - b.bary).max(initial=0))})
    out = {"mesh": name, "vertices": space.n_vertices, "exemplar": ex,
           "same_centres": bool(np.array_equal(found["baseline"].centres, found["this"].centres)),
           "plan_difference": plan_diff}
    for t in sides:
        r = rec[t]
        parts = r["parts"]
        out[t] = {"query_k50_ms": _median(r["query_wall"], 1e3),
                  "query_k50_cpu_ms": _median(r["query_cpu"], 1e3),
                  "propagate_uv_50_s": _median(r["uv_wall"]),
                  "propagate_uv_50_cpu_s": _median(r["uv_cpu"]),
                  "plan_parts_s": {k: _median([p.get(k, np.nan) for p in parts]) for k in parts[0]}}
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", required=True, help="a checkout holding the core/ to compare with")
    ap.add_argument("--meshes", default="cube,scan")
    ap.add_argument("--queries", type=int, default=40)
    ap.add_argument("--propagations", type=int, default=10)
    args = ap.parse_args()
    sides = _sides(args.baseline)
    load = [round(os.getloadavg()[0], 2)]
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, (v, f) in _meshes(args.meshes.split(",")):
            runs.append(measure(sides, name, v, f, args.queries, args.propagations, tmp))
            load.append(round(os.getloadavg()[0], 2))
    print(json.dumps({"bench": "sample_edit_ab", "machine": f"{cpu_model()}, {os.cpu_count()} cpus",
                      "started": started, "baseline": os.path.abspath(args.baseline),
                      "load_avg_1min": load, "runs": runs}))


if __name__ == "__main__":
    main()
