"""HAPT variants against VTK PT in one run: what each change buys (issue 12 section 2; docs/benchmarks.md).

The protocol of ``bench/hapt_vs_vtk.py`` (same data, TF, views, warm-up, timing boundary, VTK
child with ``SetMultiSamples(0)``), with several HAPT configurations interleaved view by view
with VTK PT, so that each one's ratio to VTK is measured under the same load:

    python bench/hapt_variants.py [PATH] --variant NAME[:KEY=VALUE,...] ... [--frames 10]

A variant's KEY=VALUE pairs are GLSL defines handed to the renderer's ``extra_defines`` (bench
probes and switches of the shaders), except ``integration`` / ``null`` (render arguments) and
``silhouette=0|1`` (the renderer's attribute: orthographic DVR by silhouette or by the fan) and
``psi_resolution=N`` (a constructor argument).
Environment variables (``LP_NUM_THREADS``) are per process: run the bench once per setting.
``--variant hapt`` (no pairs) is the renderer as shipped. Image error of each variant against
``core.volume.reference`` on the first view (footprint PSNR, RGB over black); ``--reference-cache
FILE.npy`` keeps the reference image between runs (it depends on the data, view and TF only).
Prints one JSON line: per variant the medians of frame / draw / sort / CPU ms, the frame-rate
ratio variant / VTK PT (ratio of medians and median of per-view ratios) and the PSNR.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

from bench_common import LoadMonitor  # noqa: E402
from hapt_vs_vtk import _median_row, _timed, psnr, scene  # noqa: E402

RENDER_KEYS = ("integration", "null")
#: renderer attributes a variant may set (0 / 1)
ATTRIBUTES = ("silhouette",)
#: HaptRenderer constructor arguments a variant may set (integers)
CONSTRUCTOR = ("psi_resolution",)


def parse_variant(text: str):
    name, _, rest = text.partition(":")
    defines, render_kw, attributes, constructor = {}, {}, {}, {}
    for pair in filter(None, rest.split(",")):
        key, _, value = pair.partition("=")
        if key in RENDER_KEYS:
            render_kw[key] = value
        elif key in ATTRIBUTES:
            attributes[key] = bool(int(value))
        elif key in CONSTRUCTOR:
            constructor[key] = int(value)
        else:
            defines[key] = value or 1
    return name, defines, render_kw, attributes, constructor


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("path", nargs="?", default=None)
    ap.add_argument("--q", default=None)
    ap.add_argument("--field", default=None)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--variant", action="append", default=None)
    ap.add_argument("--reference-cache", default=None)
    ap.add_argument("--no-vtk", action="store_true")
    args = ap.parse_args(argv)

    from core.gpu import gl_info
    from core.render.hapt import HaptRenderer

    vol, tf, cams, warm_cam, out, vtk_proc = scene("hapt_variants", args)
    load = LoadMonitor()
    variants = {}
    for text in args.variant or ["hapt"]:
        name, defines, render_kw, attributes, constructor = parse_variant(text)
        r = HaptRenderer(vol, **constructor)
        r.extra_defines = defines
        for key, value in attributes.items():
            setattr(r, key, value)
        variants[name] = (r, render_kw)
    renders = {name: (lambda c, r=r, kw=kw: r.render(c, tf, **kw)) for name, (r, kw) in variants.items()}
    for render in renders.values():
        render(warm_cam)
    if vtk_proc is not None:
        vtk_proc.frame(warm_cam)
    samples = {k: [] for k in (*renders, "vtk_pt")}
    per_view = {k: [] for k in renders}
    images = {}
    for rnd in range(args.rounds):
        for k, cam in enumerate(cams):
            first = rnd == 0 and k == 0
            for name, render in renders.items():
                img, t = _timed(render, cam)
                samples[name].append(t)
                if first:
                    images[name] = img
            if vtk_proc is not None:
                t, _ = vtk_proc.frame(cam)
                samples["vtk_pt"].append(t)
                for name in renders:
                    per_view[name].append(t["frame_ms"] / samples[name][-1]["frame_ms"])
            load.sample()
    out.update(load.summary())
    out["gl_renderer"] = gl_info()["gl_renderer"]
    for name, ts in samples.items():
        if ts:
            out[name] = _median_row(ts)
    if vtk_proc is not None:
        vtk_proc.close()
        for name in renders:
            out[name]["ratio_over_vtk"] = round(out["vtk_pt"]["frame_ms"] / out[name]["frame_ms"], 3)
            out[name]["ratio_per_view_median"] = round(float(np.median(per_view[name])), 3)
            out[name]["cpu_ratio_vtk_over"] = round(out["vtk_pt"]["cpu_ms"] / out[name]["cpu_ms"], 3)
    cache = Path(args.reference_cache) if args.reference_cache else None
    if cache is not None and cache.is_file():
        ref = np.load(cache)
    else:
        from core.volume.reference import render_reference

        ref = render_reference(vol, cams[0], tf)
        if cache is not None:
            np.save(cache, ref)
    mask = ref[..., 3] > 0
    for name, img in images.items():
        if "null" in variants[name][1] or "FRAGMENT_FLOOR" in variants[name][0].extra_defines:
            continue
        out[name]["psnr_footprint_db"] = psnr(img[..., :3], ref[..., :3], mask)
    for r, _ in variants.values():
        r.release()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
