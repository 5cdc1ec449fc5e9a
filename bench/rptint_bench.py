"""RPTINT (thesis 3.2, Tables 5.5-5.6) beside HAPT on the same grid tetrahedralized and VTK's GPU
ray caster for image data, in one run (docs/benchmarks.md, "RPTINT").

Datasets: ``neghip`` (sample_data/neghip.nhdr, 66^3 uint8) or ``synthetic`` (an N^3 sum of
Gaussians, float32, :func:`gaussian_blobs`), normalised into [-1, 1]. Same views for everyone:
512 x 512, orthographic (half-height sqrt 3), elevation 20, azimuth 30 + 36 k for ``--frames``
views, HAPT's default transfer function, unit distance 0.5, black background.

The protocol of ``bench/hapt_vs_vtk.py``: one untimed warm-up view (azimuth 12) for every
renderer; then view by view, interleaved, RPTINT, HAPT (the first ``--hapt-frames`` views;
``to_tets()`` of the grid, resident cell records, centroid sort included) and VTK
(``vtkOpenGLGPUVolumeRayCastMapper`` with its defaults -- auto-adjusted sample distances,
trilinear samples -- and again with a fixed sample distance of a quarter of the grid spacing,
each in a child process, ``SetMultiSamples(0)``, Render + WaitForCompletion +
RGBA8 readback; see ``bench/vtk_scene.py``); a frame is everything from the renderer's call to
the image in host memory (ours: ``frame_ms``, RGBA32F readback). Medians of wall time and of
process CPU time per frame (the steadier number on a shared machine), ratios of medians, the
1-minute load average (over the core count: ``provisional``).

Image error on the first view against ``core.volume.reference`` (the exact ray caster) on the
grid tetrahedralized: PSNR over the footprint (pixels either image covers) and over all pixels,
RGB = the premultiplied image over black (VTK's frame buffer).

Table 5.5 in our terms (``table55``): per row verts, tets, fps, nominal M tets/s (all the grid's
tetrahedra / frame time) and effective (those of the bricks drawn): the default TF (everything
drawn), a TF transparent below 30 % of the range (the early discard at work) and the default TF
clipped to the half box x <= 0.5 (the thesis's "tooth-"); Table 5.6's split as ``plan_ms`` (the
CPU part: order, bricks, basis hexahedron, index pattern) vs ``draw_ms`` (GPU, finished).

    python bench/rptint_bench.py [--dataset neghip|synthetic] [--n 256] [--size 512] [--frames 10]
        [--hapt-frames 10] [--budget-mb MB] [--no-hapt] [--no-vtk] [--no-reference] [--variants before,silhouette,...]

Prints one JSON line.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

from bench_common import LoadMonitor, data_file, median_row  # noqa: E402  (the same protocol)
from bench_common import timed as _timed  # noqa: E402
from hapt_vs_vtk import psnr  # noqa: E402

#: (centre x, y, z, 1 / width^2, weight) of the synthetic field's Gaussians, on [-1, 1]^3
BLOBS = ((0.3, -0.2, 0.1, 6.0, 1.0), (-0.45, 0.35, -0.2, 10.0, 0.8), (0.0, 0.5, 0.55, 14.0, 0.6),
         (-0.2, -0.55, -0.5, 8.0, 0.7), (0.6, 0.45, -0.45, 20.0, 0.5))


def gaussian_blobs(n: int):
    """An n^3 RegularVolume on [-1, 1]^3 of the sum of :data:`BLOBS` (float32), built slab by slab."""
    from core.volume.model import RegularVolume

    x = np.linspace(-1.0, 1.0, n, dtype=np.float32)
    out = np.zeros((n, n, n), dtype=np.float32)
    for cx, cy, cz, a, w in BLOBS:
        gx = np.exp(-a * (x - cx) ** 2)
        gy = np.exp(-a * (x - cy) ** 2)
        gz = np.exp(-a * (x - cz) ** 2)
        for k in range(n):  # separable: w gz[k] * gy (x) gx, one z slab at a time
            out[k] += (w * gz[k]) * np.outer(gy, gx)
    h = 2.0 / (n - 1)
    return RegularVolume(dims=(n, n, n), spacing=(h, h, h), origin=(-1.0, -1.0, -1.0),
                         scalars=out.reshape(-1), name=f"gaussians{n}")


def _medians(ts: list) -> dict:
    row = median_row(ts)  # hapt_vs_vtk's stages, and RPTINT's CPU part
    if "plan_ms" in ts[0]:
        row["plan_ms"] = round(float(np.median([t["plan_ms"] for t in ts])), 1)
    return row


def table55_row(name, vol, timings) -> dict:
    """verts, tets, fps, nominal and effective M tets/s (thesis Table 5.5) and Table 5.6's split."""
    ms = float(np.median([t["frame_ms"] for t in timings]))
    drawn = float(np.median([t["tets_drawn"] for t in timings]))
    plan = float(np.median([t["plan_ms"] for t in timings]))
    draw = float(np.median([t["draw_ms"] for t in timings]))
    return {"row": name, "verts": int(vol.n_vertices), "tets": int(vol.n_tets), "fps": round(1e3 / ms, 3),
            "mtets_per_s": round(vol.n_tets / ms / 1e3, 3), "effective_mtets_per_s": round(drawn / ms / 1e3, 3),
            "tets_drawn": int(drawn), "plan_ms": round(plan, 1), "draw_ms": round(draw, 1),
            "render_pct": round(100 * draw / ms, 1), "frames": len(timings)}


#: ``--variants``: RPTINT configurations besides the default (constructor keywords, attributes):
#: ``before`` -- the renderer before issue 14's speed work (the basis fans, the linearly filtered
#: 256-entry TF and 512^2 psi table); ``fan``, ``silhouette`` -- those orthographic paths with
#: today's tables (core/render/rptint.py ORTHO_DVR); ``cell`` -- one triangle per cell (the default
#: before brick casting); ``psi_table`` -- the default path with psi from the table instead of its series
VARIANTS = {
    "before": ({"psi_resolution": 512, "fine_tables": False}, {"ortho_dvr": "fan", "psi_series": 0}),
    "cell": ({}, {"ortho_dvr": "cell"}),
    "fan": ({}, {"ortho_dvr": "fan"}),
    "silhouette": ({}, {"ortho_dvr": "silhouette"}),
    "psi_table": ({}, {"psi_series": 0}),
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", choices=("neghip", "synthetic"), default="neghip")
    ap.add_argument("--n", type=int, default=256, help="synthetic grid points per axis")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--hapt-frames", type=int, default=None, help="views HAPT renders (default: all)")
    ap.add_argument("--table-frames", type=int, default=2, help="views per extra Table 5.5 row")
    ap.add_argument("--budget-mb", type=float, default=None,
                    help="RPTINT's GPU budget (default the renderer's, 256 MB): a grid over it is drawn by memory bricks")
    ap.add_argument("--no-hapt", action="store_true")
    ap.add_argument("--no-vtk", action="store_true")
    ap.add_argument("--no-reference", action="store_true")
    ap.add_argument("--variants", default="",
                    help="extra RPTINT configurations interleaved with the others, comma-separated: "
                         + ", ".join(VARIANTS))
    args = ap.parse_args(argv)

    from core.gpu import gl_info
    from core.render.rptint import RptintRenderer
    from core.volume.camera import Camera
    from core.volume.io import load_volume
    from core.volume.memory import TET_BYTES, available_memory
    from core.volume.transfer_function import TransferFunction

    if args.dataset == "neghip":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            grid = load_volume(data_file("neghip.nhdr")).normalized()
    else:
        grid = gaussian_blobs(args.n).normalized()
    tf = TransferFunction.preset("hapt")
    cams = [Camera.orbit(30.0 + 36.0 * k, 20.0, size=args.size) for k in range(args.frames)]
    warm = Camera.orbit(12.0, 20.0, size=args.size)
    load = LoadMonitor()
    out = {"bench": "rptint", "dataset": args.dataset if args.dataset == "neghip" else f"gaussians {args.n}^3",
           "dims": list(grid.dims), "verts": grid.n_vertices, "cells": grid.n_cells, "tets": grid.n_tets,
           "size": args.size, "frames": args.frames, "machine": f"{platform.machine()}, {os.cpu_count()} cpus",
           "utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()), "gl_renderer": gl_info()["gl_renderer"]}

    budget = {} if args.budget_mb is None else {"budget_bytes": int(args.budget_mb * (1 << 20))}
    r = RptintRenderer(grid, max_image_pixels=args.size * args.size, **budget)
    renders = {"rptint": lambda c: r.render(c, tf)}
    variants = {}
    for name in filter(None, args.variants.split(",")):
        if name not in VARIANTS:
            raise SystemExit(f"unknown variant {name!r}: one of {', '.join(VARIANTS)}")
        ctor, attrs = VARIANTS[name]
        v = RptintRenderer(grid, max_image_pixels=args.size * args.size, **{**budget, **ctor})
        for key, value in attrs.items():
            setattr(v, key, value)
        variants[f"rptint_{name}"] = v
        renders[f"rptint_{name}"] = (lambda rr: lambda c: rr.render(c, tf))(v)
    tets = None
    if not args.no_hapt:
        need = grid.n_tets * TET_BYTES
        avail = available_memory()
        if avail is not None and need > 0.8 * avail:
            out["hapt"] = (f"skipped: the {grid.n_tets:,}-tet mesh needs ~{need / 2**30:.1f} GiB to build "
                           f"(TET_BYTES), {avail / 2**30:.1f} GiB available")
        else:
            from core.render.hapt import HaptRenderer

            t0 = time.perf_counter()
            tets = grid.to_tets()
            out["to_tets_s"] = round(time.perf_counter() - t0, 1)
            h = HaptRenderer(tets, max_image_pixels=args.size * args.size)
            renders["hapt"] = lambda c: h.render(c, tf)
    vtk_procs = {}
    if not args.no_vtk:
        from vtk_scene import FINE_SAMPLES, VtkProcess

        for name, kind in (("vtk_gpu", "gpu"), ("vtk_gpu_fine", "gpu-fine")):
            vtk_procs[name] = VtkProcess(grid, tf, kind, (args.size, args.size))
        p = vtk_procs["vtk_gpu"]
        out.update(vtk_version=p.version, vtk_gl_renderer=p.gl_renderer, vtk_multisamples=p.multisamples,
                   vtk_gpu_fine_sample_distance=f"smallest spacing / {FINE_SAMPLES}")
    for render in renders.values():
        render(warm)
    for p in vtk_procs.values():
        p.frame(warm)
    samples = {k: [] for k in (*renders, *vtk_procs)}
    images = {}
    hapt_frames = args.frames if args.hapt_frames is None else args.hapt_frames
    for k, cam in enumerate(cams):
        for name, render in renders.items():
            if name == "hapt" and k >= hapt_frames:
                continue
            img, t = _timed(render, cam)
            samples[name].append(t)
            images.setdefault(name, img)
        for name, p in vtk_procs.items():
            t, img = p.frame(cam, image=k == 0)
            samples[name].append(t)
            if k == 0:
                images[name] = img
        load.sample()
    for name, ts in samples.items():
        if ts:
            out[name] = _medians(ts)
    first = samples["rptint"][0]
    out["rptint"].update(gpu_bytes=first["gpu_bytes"], bytes_per_voxel=first["bytes_per_voxel"],
                         resident=first["resident"], draws=first["draws"],
                         triangles_per_cell=first["triangles_per_cell"],
                         fps=round(1e3 / out["rptint"]["frame_ms"], 3))
    if samples.get("hapt"):
        n = len(samples["hapt"])
        ratio = [h_["frame_ms"] / r_["frame_ms"] for h_, r_ in zip(samples["hapt"], samples["rptint"][:n])]
        out["rptint_vs_hapt"] = {
            "fps_ratio_of_medians": round(out["hapt"]["frame_ms"] / float(np.median(
                [t["frame_ms"] for t in samples["rptint"][:n]])), 2),
            "fps_ratio_median_per_view": round(float(np.median(ratio)), 2),
            "cpu_ratio_of_medians": round(out["hapt"]["cpu_ms"] / float(np.median(
                [t["cpu_ms"] for t in samples["rptint"][:n]])), 2),
            "hapt_gpu_bytes": samples["hapt"][0]["gpu_bytes"], "views": n}
        for name in variants:
            out[f"{name}_vs_hapt"] = {
                "fps_ratio_of_medians": round(out["hapt"]["frame_ms"] / float(np.median(
                    [t["frame_ms"] for t in samples[name][:n]])), 2),
                "cpu_ratio_of_medians": round(out["hapt"]["cpu_ms"] / float(np.median(
                    [t["cpu_ms"] for t in samples[name][:n]])), 2)}
    for name in variants:
        out[name]["triangles_per_cell"] = samples[name][0]["triangles_per_cell"]
    for name in vtk_procs:
        out[f"rptint_vs_{name}_fps"] = round(out[name]["frame_ms"] / out["rptint"]["frame_ms"], 3)

    if not args.no_reference:
        from core.volume.reference import render_reference

        tets = tets if tets is not None else grid.to_tets()
        t0 = time.perf_counter()
        ref = render_reference(tets, cams[0], tf)
        out["reference_s"] = round(time.perf_counter() - t0, 1)
        foot = ref[..., 3] > 0
        out["psnr_vs_reference"] = {}
        for name, img in images.items():
            rgb = img[..., :3] if img.shape[-1] == 4 else img
            covered = foot | ((img[..., 3] > 0) if img.shape[-1] == 4 else (rgb.max(-1) > 0))
            out["psnr_vs_reference"][name] = {"footprint": psnr(rgb, ref[..., :3], covered),
                                              "all": psnr(rgb, ref[..., :3])}
    elif "hapt" in images:  # no exact reference (too slow at this size): RPTINT against HAPT, same mesh
        out["psnr_rptint_vs_hapt"] = {"footprint": psnr(images["rptint"][..., :3], images["hapt"][..., :3],
                                                        (images["rptint"][..., 3] > 0) | (images["hapt"][..., 3] > 0)),
                                      "all": psnr(images["rptint"][..., :3], images["hapt"][..., :3])}
    rows = [table55_row("default TF", grid, samples["rptint"])]
    rgba = tf.rgba.copy()
    rgba[: int(0.3 * 255) + 1, 3] = 0.0  # transparent below 30 % of the range
    clear = TransferFunction(rgba, unit_distance=tf.unit_distance)
    for name, kw in (("TF transparent below 0.3", {"tf": clear}),
                     ("default TF, clipped to x <= 0.5", {"clip_box": ((0, 0, 0), (0.5, 1, 1))})):
        kw = dict(kw)
        this_tf = kw.pop("tf", tf)
        r.render(warm, this_tf, **kw)
        ts = [r.render(cam, this_tf, **kw)[1] for cam in cams[:args.table_frames]]
        rows.append(table55_row(name, grid, ts))
        load.sample()
    out["table55"] = rows
    for p in vtk_procs.values():
        p.close()
    r.release()
    for v in variants.values():
        v.release()
    out.update(load.summary())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
