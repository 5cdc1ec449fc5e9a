"""Heightmap frames: pymeshlab's quadric fitting vs the least-squares shape operator (one JSON line).

Issue 11 section 1: pymeshlab's ``compute_curvature_principal_directions_per_vertex`` aborts the
process (double free) on open jittered sheets, folds and 1e-30 / 1e30 scales, so the default
frames must not depend on it unless it is no worse.  This script measures both estimates of the
first principal direction (``core.sample.frames``), each case in its own child process so that an
abort is recorded instead of ending the run:

* ``analytic``: angle between the estimated direction and the exact maximal-|curvature| direction
  (mod 180 degrees) and to the nearest principal direction (mod 90), at vertices where the two
  principal curvatures differ clearly (|k1 - k2| > 0.3 (|k1| + |k2|)), away from the border, on
  a Monge patch z = f(x, y) (exact shape operator I^-1 II) and a cylinder, each on a regular grid
  with stretched cells and on a jittered Delaunay triangulation;
* ``planted``: the planted-copies sheets of tests/core/sample_synthetic.py: query precision and
  recall from every copy centre (default threshold), and the propagation mapping error of
  re-triangulated copies in eps (test_propagate_frames' metric) over several seeds;
* ``real``: the meshes of ../shared/data/meshes (``VOLSAMPLE_MESHES``): bumpy-cube (the 6 bump
  tips, k = 5 query from each tip), the cycloidal gear's lobes (tests/core/test_real_meshes.py's
  ground truth and metric: precision and lobe recall of a k = 73 query from every tip vertex), the
  armadillo (its hit rate: is the build clean, fraction of fallback frames);
* ``hostile:*``: open sheets of tests/core/hostile_meshes.py at the issue's size (220 x 220,
  48K vertices; jittered, with and without bumps, folded) and a sphere scaled to 1e-30 / 1e30,
  each in its own process: does the frame step exit cleanly (``exit`` -6 is SIGABRT).

    python bench/sample_frames.py [--quick]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "core"))
MESHES = Path(os.environ.get("VOLSAMPLE_MESHES", str(ROOT.parent / "shared" / "data" / "meshes")))
METHODS = ("pymeshlab", "shape_operator")


def pymeshlab_directions(vertices, faces, normals=None):
    """The peer: pymeshlab's quadric-fitting first principal direction per vertex (the frames'
    estimate before issue 11), None when pymeshlab raises (it may also abort the process: each
    case runs in a child).  ``autoclean`` off so pymeshlab keeps the vertex order and count."""
    import numpy as np
    import pymeshlab

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int32)
    try:
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v, face_matrix=f))
        ms.compute_curvature_principal_directions_per_vertex(method="Quadric Fitting",
                                                             autoclean=False)
        d1 = np.asarray(ms.current_mesh().vertex_curvature_principal_dir1_matrix(), np.float64)
    except Exception:
        return None
    return d1 if d1.shape == v.shape else None


def _method(name):
    return pymeshlab_directions if name == "pymeshlab" else name


# ----------------------------------------------------------------------------- analytic surfaces
def _monge(n, jitter, stretch, seed=0):
    """z = f(x, y) over [-1, 1]^2 with its exact maximal-|k| direction per vertex."""
    import numpy as np
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.linspace(-1, 1, int(n * stretch)), np.linspace(-1, 1, n))
    p = np.column_stack([gx.ravel(), gy.ravel()])
    if jitter:
        p += rng.uniform(-jitter, jitter, p.shape) * (2.0 / n)
    faces = Delaunay(p).simplices
    x, y = p[:, 0], p[:, 1]
    f = 0.3 * np.sin(2 * x) * np.cos(3 * y) + 0.4 * x * x - 0.1 * y * y
    fx = 0.6 * np.cos(2 * x) * np.cos(3 * y) + 0.8 * x
    fy = -0.9 * np.sin(2 * x) * np.sin(3 * y) - 0.2 * y
    fxx = -1.2 * np.sin(2 * x) * np.cos(3 * y) + 0.8
    fyy = -2.7 * np.sin(2 * x) * np.cos(3 * y) - 0.2
    fxy = -1.8 * np.cos(2 * x) * np.sin(3 * y)
    w = np.sqrt(1 + fx * fx + fy * fy)
    first = np.stack([np.stack([1 + fx * fx, fx * fy], -1), np.stack([fx * fy, 1 + fy * fy], -1)], -2)
    second = np.stack([np.stack([fxx, fxy], -1), np.stack([fxy, fyy], -1)], -2) / w[:, None, None]
    shape = np.linalg.solve(first, second)
    lam, vec = np.linalg.eig(shape)
    lam, vec = lam.real, vec.real
    big = np.argmax(np.abs(lam), axis=1)
    d2 = vec[np.arange(len(p)), :, big]  # parameter-space eigenvector of the largest |k|
    d1_3 = np.column_stack([d2[:, 0], d2[:, 1], fx * d2[:, 0] + fy * d2[:, 1]])
    other = vec[np.arange(len(p)), :, 1 - big]
    d2_3 = np.column_stack([other[:, 0], other[:, 1], fx * other[:, 0] + fy * other[:, 1]])
    k1, k2 = lam[np.arange(len(p)), big], lam[np.arange(len(p)), 1 - big]
    keep = (np.abs(k1 - k2) > 0.3 * (np.abs(k1) + np.abs(k2))) & np.all(np.abs(p) < 0.85, axis=1)
    v = np.column_stack([p, f])
    return v, faces, d1_3, d2_3, keep


def _cylinder(n, jitter, seed=0):
    import numpy as np
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    a, z = np.meshgrid(np.linspace(0, 2 * np.pi, 4 * n, endpoint=False), np.linspace(-1, 1, n))
    a, z = a.ravel(), z.ravel()
    if jitter:
        a = a + rng.uniform(-jitter, jitter, a.shape) * (2 * np.pi / (4 * n))
        z = z + np.where(np.abs(z) < 1, rng.uniform(-jitter, jitter, z.shape) * (2.0 / n), 0)
    # triangulate the unrolled strip (periodic in a: copy a margin, keep triangles of the inner)
    pa = np.concatenate([a, a + 2 * np.pi])
    pz = np.concatenate([z, z])
    tri = Delaunay(np.column_stack([pa, pz])).simplices
    idx = np.concatenate([np.arange(len(a)), np.arange(len(a))])
    centre_a = pa[tri].mean(axis=1)
    tri = idx[tri[(centre_a >= np.pi) & (centre_a < 3 * np.pi)]]
    v = np.column_stack([np.cos(a), np.sin(a), z])
    d1 = np.column_stack([-np.sin(a), np.cos(a), np.zeros_like(a)])
    d2 = np.tile([0.0, 0.0, 1.0], (len(a), 1))
    keep = np.abs(z) < 0.8
    return v, tri, d1, d2, keep


def analytic_case(method):
    import numpy as np

    from core.sample.frames import vertex_frames

    out = {}
    for name, build in (("monge_grid", lambda: _monge(60, 0.0, 1.0)),
                        ("monge_stretched", lambda: _monge(40, 0.0, 3.0)),
                        ("monge_jittered", lambda: _monge(60, 0.4, 1.0)),
                        ("cylinder_grid", lambda: _cylinder(30, 0.0)),
                        ("cylinder_jittered", lambda: _cylinder(30, 0.4))):
        v, f, d1, d2, keep = build()
        t0 = time.perf_counter()
        n, u, _, used = vertex_frames(v, f, method=_method(method))
        seconds = time.perf_counter() - t0

        def tangent(d):
            d = d - np.sum(d * n, axis=1, keepdims=True) * n
            return d / np.linalg.norm(d, axis=1, keepdims=True)

        t1, t2 = tangent(d1), tangent(d2)
        c1 = np.abs(np.sum(u * t1, axis=1)).clip(0, 1)
        c2 = np.abs(np.sum(u * t2, axis=1)).clip(0, 1)
        max_k = np.degrees(np.arccos(c1))[keep]
        nearest = np.degrees(np.arccos(np.maximum(c1, c2)))[keep]
        out[name] = {"vertices": int(len(v)), "scored": int(keep.sum()),
                     "max_k_deg_median": round(float(np.median(max_k)), 2),
                     "max_k_deg_p90": round(float(np.percentile(max_k, 90)), 2),
                     "principal_deg_median": round(float(np.median(nearest)), 2),
                     "principal_deg_p90": round(float(np.percentile(nearest, 90)), 2),
                     "fallback_frames": int(np.count_nonzero(~used)),
                     "frames_s": round(seconds, 3)}
    return out


# ----------------------------------------------------------------------------- planted sheets
def _with_method(method):
    """DualSpace.build with the given frame method (patched in this child process only)."""
    import functools

    from core.sample import dual_space, frames

    dual_space.vertex_frames = functools.partial(frames.vertex_frames, method=_method(method))
    return dual_space.DualSpace


def planted_case(method, seeds):
    import numpy as np

    from core.sample.propagate import exemplar_region, propagate_attribute
    from core.sample.query import similar_regions
    from sample_synthetic import planted_surface

    DualSpace = _with_method(method)
    out = {"query": [], "mapping_eps": []}
    for seed in (1, 2):
        s = planted_surface(copies=6, distractors=6, seed=seed)
        space = DualSpace.build(s.vertices, s.faces)
        xy = s.vertices[:, :2]
        centres = np.vstack([s.centres, s.distractor_centres])[:, :2]
        dist = np.linalg.norm(xy[:, None] - centres[None], axis=2)
        nearest = np.argmin(dist, axis=1)
        label = np.where(dist[np.arange(len(xy)), nearest] < 2 * s.feature_radius, nearest, -1)
        on_copy = (label >= 0) & (label < len(s.centres))
        for q in s.centre_vertices:
            d = space.dual_distances(q)
            found = d < space.default_threshold(q, distances=d)
            out["query"].append((float(np.mean(on_copy[found])),
                                 float(np.mean([found[vs].any() for vs in s.vertex_sets]))))
    for seed in seeds:  # test_propagate_frames' mapping error of re-triangulated copies
        ps = planted_surface(copies=4, distractors=2, seed=seed)
        space = DualSpace.build(ps.vertices, ps.faces, radius=0.025)
        ex = space.vertex_map[ps.centre_vertices[0]]
        targets = similar_regions(space, ex, k=3).centres
        xy = space.vertices[:, :2]
        copy_of = np.argmin(np.linalg.norm(xy[targets][:, None] - ps.centres[None, :, :2], axis=2), axis=1)
        region = exemplar_region(space, ex, radius=0.8 * space.eps)
        values = np.zeros((space.n_vertices, 2))
        values[region.vertices] = xy[region.vertices]
        res, plan = propagate_attribute(space, region, targets, values, blend=False)
        for t in range(len(targets)):
            vs = plan.vertices[plan.owner == t]
            a = ps.rotations[0] - ps.rotations[copy_of[t]]
            R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
            expected = ps.centres[0, :2] + (xy[vs] - ps.centres[copy_of[t], :2]) @ R.T
            err = np.median(np.linalg.norm(res[vs] - expected, axis=1)) / ps.feature_radius
            out["mapping_eps"].append(float(err))
    q = np.array(out["query"])
    m = np.array(out["mapping_eps"])
    return {"queries": int(len(q)), "precision_min": round(float(q[:, 0].min()), 3),
            "recall_min": round(float(q[:, 1].min()), 3),
            "precision_mean": round(float(q[:, 0].mean()), 3),
            "mapped_copies": int(len(m)), "mapping_eps_median": round(float(np.median(m)), 4),
            "mapping_eps_max": round(float(m.max()), 4),
            "mapping_above_0.2eps": int(np.count_nonzero(m > 0.2))}


# ----------------------------------------------------------------------------- real meshes
def real_case(method):
    import numpy as np

    from core.sample.mesh import load_mesh
    from core.sample.query import similar_regions

    DualSpace = _with_method(method)
    out = {}
    # bumpy cube: the 6 bump tips (max |coordinate| strict local maxima, as tests/blender do)
    v, f = load_mesh(str(MESHES / "bumpy-cube.obj"))
    space = DualSpace.build(v, f)
    h = np.abs(v).max(axis=1)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    nb = np.full(len(v), -np.inf)
    np.maximum.at(nb, e[:, 0], h[e[:, 1]])
    np.maximum.at(nb, e[:, 1], h[e[:, 0]])
    level = np.median(h)
    tips = np.flatnonzero((h > nb) & (h > level + 0.5 * (h.max() - level)))
    hits = []
    for t in tips:
        c = similar_regions(space, int(space.vertex_map[t]), k=5).centres
        p = space.vertices[c]
        hits.append(int(np.sum(np.linalg.norm(p[:, None] - v[tips][None], axis=2).min(axis=1)
                               < 0.25 * space.eps)))
    out["bumpy_cube"] = {"tips": int(len(tips)), "k5_hits_on_tips_min": int(min(hits)),
                         "fallback_frames": space.report["fallback_frames"],
                         "frames_s": round(space.timings["frames_s"], 3)}
    # cycloidal gear lobes (tests/core/test_real_meshes.py ground truth and metric)
    import test_real_meshes as trm

    gv, gf = load_mesh(str(MESHES / "cycloidal.ply"))
    gear = trm.Gear(gv, gf)
    gspace = DualSpace.build(gv, gf, radius=trm._lobe_radius_fraction(gear))
    precision, recall = trm._lobe_queries(gear, gspace)
    out["cycloidal"] = {"queries": int(len(precision)),
                        "precision_p10_median": [round(float(np.percentile(precision, 10)), 3),
                                                 round(float(np.median(precision)), 3)],
                        "recall_p10_median": [round(float(np.percentile(recall, 10)), 3),
                                              round(float(np.median(recall)), 3)],
                        "fallback_frames": gspace.report["fallback_frames"],
                        "frames_s": round(gspace.timings["frames_s"], 3)}
    av, af = load_mesh(str(MESHES / "armadillo.obj"))
    aspace = DualSpace.build(av, af)
    out["armadillo"] = {"vertices": aspace.n_vertices,
                        "fallback_frames": aspace.report["fallback_frames"],
                        "frames_s": round(aspace.timings["frames_s"], 3)}
    return out


HOSTILE = ("sheet_j0_bumps", "sheet_j35_bumps", "sheet_j50_bumps", "sheet_j50_plain",
           "sheet_fold", "sphere_1e-30", "sphere_1e30")


def hostile_case(method, sub):
    """One hostile mesh (tests/core/hostile_meshes.py at the issue's size) through the frames."""
    from hostile_meshes import icosphere, sheet

    from core.sample.frames import vertex_frames

    if sub.startswith("sphere"):
        v, f = icosphere(4)
        v = v * float(sub.split("_")[1])
    elif sub == "sheet_fold":
        v, f = sheet(220, jitter=0.4, bumps=True, fold=True, seed=2)
    else:
        _, j, kind = sub.split("_")
        v, f = sheet(220, jitter=int(j[1:]) / 100, bumps=kind == "bumps", seed=1)
    _, _, _, used = vertex_frames(v, f, method=_method(method))
    return {"vertices": int(len(v)), "fallback_frames": int((~used).sum())}


CASES = {"analytic": lambda m, a: analytic_case(m), "planted": lambda m, a: planted_case(m, a.seeds),
         "real": lambda m, a: real_case(m)}
CASES.update({f"hostile:{h}": (lambda m, a, h=h: hostile_case(m, h)) for h in HOSTILE})


def _child(case, method, args):
    cmd = [sys.executable, __file__, "--case", case, "--method", method, "--seeds",
           ",".join(map(str, args.seeds))]
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True)
    seconds = round(time.perf_counter() - t0, 1)
    if res.returncode != 0:
        tail = (res.stderr.strip().splitlines() or ["(no output)"])[-1]
        return {"exit": res.returncode, "error": tail[:200], "child_s": seconds}
    out = json.loads(res.stdout.strip().splitlines()[-1])
    out["child_s"] = seconds
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", choices=sorted(CASES))
    ap.add_argument("--method", choices=METHODS)
    ap.add_argument("--seeds", default="0,1,2,3,4,5,6,7,8,9")
    ap.add_argument("--quick", action="store_true", help="analytic and planted (3 seeds) only")
    args = ap.parse_args()
    args.seeds = [int(s) for s in args.seeds.split(",") if s]
    if args.case:
        print(json.dumps(CASES[args.case](args.method, args)))
        return
    if args.quick:
        args.seeds = args.seeds[:3]
    cases = ["analytic", "planted"] + ([] if args.quick else ["real"] + [f"hostile:{h}" for h in HOSTILE])
    result = {"bench": "sample_frames", "machine": platform.processor() or platform.machine(),
              "cpus": os.cpu_count(), "load_avg_1min_start": round(os.getloadavg()[0], 2)}
    for case in cases:
        result[case] = {m: _child(case, m, args) for m in METHODS}
    result["load_avg_1min_end"] = round(os.getloadavg()[0], 2)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
