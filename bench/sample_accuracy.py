"""SAMPLE descriptor accuracy, surface-sampled vs per-vertex heightmaps (issue 11 section 3): one
JSON line.  The measurements behind the design choice (docs/benchmarks.md):

* descriptor error on the planted sheet (tests/core/sample_synthetic.py, seed 1, 20K vertices):
  surface samples at several spacings against the per-vertex descriptors (the thesis) and
  against a fine surface reference (spacing eps/12), as the relative error |z_s - z_v| / |z_v| on
  the featured vertices (|z_v| >= 10% of its 99th percentile) and as the dual-distance shift
  relative to the copies' default threshold tau;
* precision / recall of one default-threshold query from every copy centre (the test's metric),
  worst over the queries, on sheets with seeds 1-8 (every copy differently triangulated), for
  both samplings, and on the same sheet at 1M vertices (surface sampling; per-vertex would cast
  1M heightmaps); and with one copy refined three times (T-junction midpoint subdivision, ~7K
  more vertices in one eps-ball: tessellation independence);
* the 134K scan: surface vs per-vertex descriptors and the agreement of the two designs' query
  results (Jaccard index of the vertex sets under the default threshold, 20 random queries), and
  of float32 against float16 descriptors (the saved precision);
* propagation on re-triangulated copies with either sampling (``tests/core/
  test_propagate_frames.py``'s mapping error, seeds 0-19, both normal weightings) and how far
  the k-query's target centres lie from the true copy centres (what "auto" is decided by).

    python bench/sample_accuracy.py [--seeds 1-8] [--propagation-seeds 0-19] [--no-scan] [--no-1m]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(HERE, "lib"))
sys.path.insert(0, os.path.join(ROOT, "tests", "core"))

from core.sample.dual_space import DualSpace  # noqa: E402
from sample_synthetic import planted_surface, query_precision_recall  # noqa: E402


def build(v, f, **kw):
    t = time.perf_counter()
    space = DualSpace.build(v, f, **kw)
    return space, time.perf_counter() - t


def errors(reference, other, featured, tau):
    e = np.linalg.norm(reference.astype(np.float64) - other, axis=1)
    norm = np.linalg.norm(reference.astype(np.float64), axis=1)
    rel = e[featured] / norm[featured]
    return {"relative_median": round(float(np.median(rel)), 4),
            "relative_p95": round(float(np.percentile(rel, 95)), 4),
            "shift_over_tau_p95": round(float(np.percentile(e / tau, 95)), 4),
            "shift_over_tau_p99": round(float(np.percentile(e / tau, 99)), 4)}


def descriptor_errors(spacings):
    s = planted_surface(copies=6, distractors=6, seed=1)
    vertex, t_vertex = build(s.vertices, s.faces, sampling="vertex")
    fine, _ = build(s.vertices, s.faces, sampling="surface", spacing=1 / 12)
    z = vertex.descriptors
    norm = np.linalg.norm(z, axis=1)
    featured = norm >= 0.1 * np.percentile(norm, 99)
    tau = float(np.median([vertex.default_threshold(q) for q in s.centre_vertices]))
    out = {"vertices": vertex.n_vertices, "featured": int(featured.sum()),
           "per_vertex_heightmaps": vertex.n_vertices, "per_vertex_build_s": round(t_vertex, 2),
           "per_vertex_vs_fine": errors(fine.descriptors, z, featured, tau), "spacings": []}
    for spacing in spacings:
        space, t = build(s.vertices, s.faces, sampling="surface", spacing=spacing)
        out["spacings"].append({"spacing_eps": round(spacing, 4),
                                "heightmaps": space.report["heightmaps"], "build_s": round(t, 2),
                                "vs_per_vertex": errors(z, space.descriptors, featured, tau),
                                "vs_fine": errors(fine.descriptors, space.descriptors, featured,
                                                  tau)})
    return out


def refined(s, levels=3):
    import trimesh

    v, f = s.vertices, s.faces
    for _ in range(levels):
        near = np.linalg.norm(v[f].mean(axis=1)[:, :2] - s.centres[0, :2], axis=1) \
            < 1.2 * s.feature_radius
        v, f = trimesh.remesh.subdivide(v, f, face_index=np.flatnonzero(near))
    xy = v[:, :2]
    sets = [np.flatnonzero(np.hypot(*(xy - c[:2]).T) <= s.feature_radius) for c in s.centres]
    queries = [int(np.argmin(np.hypot(*(xy - c[:2]).T))) for c in s.centres]
    return np.asarray(v), np.asarray(f), sets, queries


def worst(precisions, recalls):
    return {"precision": round(min(precisions), 3), "recall": round(min(recalls), 3)}


def planted_queries(seeds, with_1m):
    out = {"seeds": {}, "refined_copy": {}}
    for seed in seeds:
        s = planted_surface(copies=6, distractors=6, seed=seed)
        row = {}
        for sampling in ("surface", "vertex"):
            space, _ = build(s.vertices, s.faces, sampling=sampling)
            row[sampling] = worst(*query_precision_recall(s, space))
        out["seeds"][seed] = row
    s = planted_surface(copies=6, distractors=6, seed=1)
    v, f, sets, queries = refined(s)
    out["refined_copy"]["vertices"] = int(len(v))
    for sampling in ("surface", "vertex"):
        space, _ = build(v, f, sampling=sampling)
        out["refined_copy"][sampling] = worst(*query_precision_recall(
            s, space, points=v, vertex_sets=sets, query_vertices=queries))
    if with_1m:
        import sample_meshes

        big = sample_meshes.planted_sheet(vertices=1_000_000, seed=1)
        space, t = build(big.vertices, big.faces)
        out["sheet_1m"] = {"vertices": space.n_vertices, "sampling": space.sampling,
                           "heightmaps": space.report["heightmaps"], "build_s": round(t, 1),
                           **worst(*query_precision_recall(big, space))}
    return out


def scan_agreement(queries=20):
    import sample_meshes

    v, f = sample_meshes.scan_134k()
    surface, t_surface = build(v, f, sampling="surface")
    vertex, t_vertex = build(v, f, sampling="vertex")
    z = vertex.descriptors.astype(np.float64)
    rel = np.linalg.norm(z - surface.descriptors, axis=1) / np.linalg.norm(z, axis=1)
    rng = np.random.default_rng(0)
    jaccard = []
    for q in rng.choice(vertex.n_vertices, queries, replace=False):
        sets = []
        for space in (surface, vertex):
            d = space.dual_distances(q)
            sets.append(d < space.default_threshold(q, distances=d))
        jaccard.append(float(np.sum(sets[0] & sets[1]) / max(np.sum(sets[0] | sets[1]), 1)))
    half = []
    for q in rng.choice(vertex.n_vertices, queries, replace=False):
        sets = []
        for desc in (surface.descriptors, surface.descriptors.astype(np.float16)):
            d = np.linalg.norm(desc.astype(np.float32) - desc[q].astype(np.float32), axis=1)
            sets.append(d < 0.2 * np.median(d))
        half.append(float(np.sum(sets[0] & sets[1]) / max(np.sum(sets[0] | sets[1]), 1)))
    return {"vertices": vertex.n_vertices, "surface_heightmaps": surface.report["heightmaps"],
            "float16_query_jaccard_min": round(float(np.min(half)), 4),
            "surface_build_s": round(t_surface, 1), "vertex_build_s": round(t_vertex, 1),
            "relative_median": round(float(np.median(rel)), 4),
            "relative_p95": round(float(np.percentile(rel, 95)), 4),
            "query_jaccard_median": round(float(np.median(jaccard)), 3),
            "query_jaccard_min": round(float(np.min(jaccard)), 3)}


def propagation_errors(sampling, seeds=range(20)):
    """Propagation of the planted copies' coordinates from copy 0 to the three copies the k = 3
    query returns (``test_propagate_frames._mapping_errors``), with spaces of the given
    sampling; and how far those target centres lie from the true copy centres."""
    import test_propagate_frames

    errs, misses, offsets = [], 0, []
    for seed in seeds:
        for weighting in ("angle", "area"):
            try:
                e, space, _, targets = test_propagate_frames._mapping_errors(seed, weighting,
                                                                             sampling=sampling)
            except AssertionError:  # the k = 3 query did not return the three other copies
                misses += 1
                continue
            errs.append(e)
            if weighting == "angle":
                ps = planted_surface(copies=4, distractors=2, seed=seed)
                xy = space.vertices[targets, :2]
                offsets.extend(np.min(np.linalg.norm(xy[:, None] - ps.centres[None, 1:, :2],
                                                     axis=2), axis=1) / ps.feature_radius)
    errs = np.concatenate(errs)
    offsets = np.asarray(offsets)
    return {"copies": int(len(errs)), "query_misses": misses,
            "median_eps": round(float(np.median(errs)), 4),
            "worst_eps": round(float(np.max(errs)), 4),
            "above_0.2_eps": int(np.count_nonzero(errs > 0.2)),
            "target_centre_offset_median_R": round(float(np.median(offsets)), 3),
            "target_centre_offset_p90_R": round(float(np.percentile(offsets, 90)), 3),
            "target_centre_offset_max_R": round(float(np.max(offsets)), 3)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="1-8")
    ap.add_argument("--no-scan", action="store_true")
    ap.add_argument("--no-1m", action="store_true")
    ap.add_argument("--propagation-seeds", default="0-19")
    args = ap.parse_args()

    def seed_range(text):
        lo, _, hi = text.partition("-")
        return list(range(int(lo), int(hi or lo) + 1))

    seeds = seed_range(args.seeds)
    load = [round(os.getloadavg()[0], 2)]
    out = {"bench": "sample_accuracy", "machine": platform.processor() or platform.machine(),
           "cpus": os.cpu_count(),
           "descriptor_error": descriptor_errors([1 / 3, 1 / 4, 1 / 6]),
           "planted_queries": planted_queries(seeds, not args.no_1m)}
    out["propagation_retriangulated"] = {
        m: propagation_errors(m, seed_range(args.propagation_seeds)) for m in ("surface", "vertex")}
    if not args.no_scan:
        out["scan_134k"] = scan_agreement()
    load.append(round(os.getloadavg()[0], 2))
    out["load_avg_1min"] = load
    print(json.dumps(out))


if __name__ == "__main__":
    main()
