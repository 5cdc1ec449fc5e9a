"""HAPT against VTK's vtkProjectedTetrahedraMapper in one run (thesis 3.4, 5; docs/benchmarks.md).

Same dataset (normalised into [-1, 1], scalars normalised to [0, 1]), same view (parallel,
ParallelScale sqrt 3, azimuth 30 elevation 20, an N-frame rotation azimuth += 36), 512 x 512,
HAPT's default transfer function, unit distance 0.5, black background. The VTK scene is
``bench/vtk_scene.py`` (camera from our Camera, opacity convention per mapper: VTK PT reads the
opacity function as tau x unit distance, 8-bit, so it is handed tau / max tau with unit
distance 1 / max tau; ``SetMultiSamples(0)``), run in a child process so that VTK's EGL window
cannot disturb our context.

The protocol is the same on both sides:

* warm-up: one untimed frame of a view outside the rotation (azimuth 12), each renderer and VTK
  (VTK also renders once at start-up, to create its GL context);
* timed: every view of the rotation once per round, **interleaved view by view** -- all our
  configurations, then VTK, on view k before any renders view k + 1 -- so other jobs' load hits
  both alike; a frame is sort + draw + finish + readback of the image into host memory (ours:
  ``frame_ms`` of the renderer, RGBA32F readback; VTK: ``Render()`` + ``WaitForCompletion()``
  + RGBA8 readback, see ``vtk_scene.py``);
* the view's first frame is timed on both sides; "same view again" rows render it a second time
  (ours reuses the visibility order, VTK re-sorts).

Reported per configuration: medians of the stage times (ms) and of the process CPU time per
frame (all threads of the rendering process, llvmpipe's included: the work per frame, much less
sensitive than wall time to other jobs), the frame-rate ratio HAPT / VTK (ratio of medians, and
the median of the per-view ratios), the ratio without either side's readback (the one asymmetry
left: 16 vs 4 bytes per pixel, measured), and the 1-minute load average over the run (a run over
the core count is marked ``provisional``). Configurations besides HAPT psi (``--no-extras`` drops
them): streamed records, ``ssbo`` fetch, PT-averaging, the null pass (same points and vertex
stage, a geometry stage that emits nothing), the emission floor (unclassified 4-triangle strips
per cell, same fragment stage), the fragment floor (HAPT's geometry, a fragment stage without
shading). Image error of each against ``core.volume.reference`` (exact ray caster) on the first
view, RGB (premultiplied = over black), PSNR over the reference's footprint (alpha > 0) and over
all pixels; VTK PT also with the raw alphas (the setup that gave 19 dB before).

    python bench/hapt_vs_vtk.py [PATH] [--q Q] [--field F] [--size 512] [--frames 10] [--rounds 2]

PATH defaults to ``sample_data/bluntfinxyz.bin`` (density). Prints one JSON line.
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

from bench_common import LoadMonitor, data_file, interleaved, median_row, vtk_ratios  # noqa: E402


def psnr(img_rgb, ref_rgb, mask=None):
    d = np.asarray(img_rgb, np.float64) - np.asarray(ref_rgb, np.float64)
    if mask is not None:
        d = d[mask]
    mse = float(np.mean(d ** 2))
    return float("inf") if mse == 0 else round(10.0 * np.log10(1.0 / mse), 2)


def cube_check(tf_cls, size=128):
    """Constant scalar, constant TF alpha 0.3 on a 5-tet cube [-0.8, 0.8]^3: alpha at the image
    centre, exact 1 - exp(-tau d) vs HAPT vs VTK PT (our convention, and the raw alphas)."""
    from core.render.hapt import render_hapt
    from core.volume.camera import Camera
    from core.volume.model import RegularVolume
    from vtk_scene import VtkProcess

    cube = RegularVolume(dims=(2, 2, 2), spacing=(1.6,) * 3, origin=(-0.8,) * 3,
                         scalars=np.full(8, 0.5), scalar_range=(0.0, 1.0)).to_tets()
    rgba = np.zeros((256, 4), np.float32)
    rgba[:, :3] = 1.0
    rgba[:, 3] = 0.3
    tf = tf_cls(rgba)
    cam = Camera.orbit(30, 20, size=size)
    o, d = cam.pixel_rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (-0.8 - o) / d, (0.8 - o) / d
    depth = np.clip(np.maximum(ta, tb).min(-1) - np.minimum(ta, tb).max(-1), 0, None)
    exact = 1 - np.exp(-tf.attenuation()[0] * depth)
    c = size // 2
    hapt, _ = render_hapt(cube, cam, tf)
    out = {"exact": round(float(exact[c, c]), 4), "hapt": round(float(hapt[c, c, 3]), 4)}
    for raw in (False, True):
        vp = VtkProcess(cube, tf, "pt", (size, size), raw_alpha=raw)
        vp.frame(cam)  # warm-up, as in the timed runs
        _, img = vp.frame(cam, image=True)
        vp.close()
        out["vtk_pt_raw_alpha" if raw else "vtk_pt"] = round(float(img[c, c, 0]), 4)  # white: R = alpha
    return out


def scene(bench: str, args):
    """What the HAPT-vs-VTK benches share: the volume of ``args.path`` (default the blunt fin,
    density) normalised, HAPT's default TF, the ``args.frames``-view rotation and the warm-up
    view (azimuth 12, not one of them), the JSON line's header and, unless ``args.no_vtk``, the
    VTK PT child process (``SetMultiSamples(0)``). Returns ``(vol, tf, cams, warm_cam, out,
    vtk_proc)``."""
    from core.volume.camera import Camera
    from core.volume.io import load_tet_volume
    from core.volume.transfer_function import TransferFunction

    path = args.path or str(data_file("bluntfinxyz.bin"))
    opts = {}
    if args.q:
        opts["q"] = args.q
    if args.field or "bluntfinxyz" in path:
        opts["field"] = args.field or "density"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vol = load_tet_volume(path, **opts).normalized()
    tf = TransferFunction.preset("hapt")
    cams = [Camera.orbit(30.0 + 36.0 * k, 20.0, size=args.size) for k in range(args.frames)]
    warm_cam = Camera.orbit(12.0, 20.0, size=args.size)  # not one of the timed views
    out = {"bench": bench, "dataset": Path(path).name, "tetrahedra": vol.n_tets,
           "size": args.size, "frames": args.frames, "rounds": args.rounds,
           "machine": f"{platform.machine()}, {os.cpu_count()} cpus",
           "utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}
    vtk_proc = None
    if not args.no_vtk:
        from vtk_scene import VtkProcess

        vtk_proc = VtkProcess(vol, tf, "pt", (args.size, args.size))
        out["vtk_version"] = vtk_proc.version
        out["vtk_gl_renderer"] = vtk_proc.gl_renderer
        out["vtk_multisamples"] = vtk_proc.multisamples
    return vol, tf, cams, warm_cam, out, vtk_proc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("path", nargs="?", default=None, help="volume (default: sample_data/bluntfinxyz.bin)")
    ap.add_argument("--q", default=None, help="PLOT3D q file (default: found beside the xyz file)")
    ap.add_argument("--field", default=None)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=2, help="passes over the rotation")
    ap.add_argument("--no-vtk", action="store_true")
    ap.add_argument("--no-reference", action="store_true")
    ap.add_argument("--no-extras", action="store_true", help="skip ssbo/stream/probes/discard/cube")
    args = ap.parse_args(argv)

    from core.gpu import gl_info
    from core.render.hapt import HaptRenderer
    from core.volume.transfer_function import TransferFunction

    vol, tf, cams, warm_cam, out, vtk_proc = scene("hapt_vs_vtk", args)
    load = LoadMonitor()
    hapt = HaptRenderer(vol)  # resident cell records (the default when the mesh fits the budget)
    configs = {"hapt": (hapt, {})}
    if not args.no_extras:
        probe = HaptRenderer(vol)
        floor = HaptRenderer(vol)
        floor.extra_defines = {"FRAGMENT_FLOOR": 1}
        configs.update({"hapt_average": (HaptRenderer(vol), {"integration": "average"}),
                        "hapt_streamed": (HaptRenderer(vol, resident=False), {}),
                        "hapt_ssbo": (HaptRenderer(vol, fetch="ssbo"), {}),
                        "null": (probe, {"null": True}), "emit_floor": (probe, {"null": "emit"}),
                        "fragment_floor": (floor, {})})
    else:
        configs["null"] = (HaptRenderer(vol), {"null": True})
    renders = {name: (lambda c, r=r, kw=kw: r.render(c, tf, **kw)) for name, (r, kw) in configs.items()}
    # the same view again: HAPT reuses its visibility order, VTK re-sorts
    samples, per_view, images = interleaved(renders, cams, warm_cam, vtk_proc, rounds=args.rounds, load=load,
                                            again=("hapt",), vtk_again=True)
    if "vtk_pt_same_view" in images:
        out["vtk_pt_second_frame_max_abs"] = round(
            float(np.abs(images.pop("vtk_pt_same_view") - images["vtk_pt"]).max() * 255), 2)
    out.update(load.summary())
    out["gl_renderer"] = gl_info()["gl_renderer"]
    out["gpu_bytes"] = hapt.gpu_bytes
    for name, ts in samples.items():
        if ts:
            out[name] = median_row(ts)
    hapt_ms = out["hapt"]["frame_ms"]
    out["mtets_per_s"] = round(vol.n_tets / hapt_ms / 1e3, 3)
    out["draw_over_null"] = round(out["hapt"]["draw_ms"] / out["null"]["draw_ms"], 2)
    if vtk_proc is not None:
        ratios = vtk_ratios(out["hapt"], out["vtk_pt"], per_view["hapt"])
        out["frame_rate_ratio_hapt_over_vtk"] = ratios["ratio_over_vtk"]
        out["frame_rate_ratio_per_view_median"] = ratios["ratio_per_view_median"]
        out["frame_rate_ratio_without_readback"] = ratios["ratio_without_readback"]
        out["cpu_ratio_vtk_over_hapt"] = ratios["cpu_ratio_vtk_over"]
        vtk_proc.close()

    if not args.no_reference:
        from core.volume.reference import render_reference

        t0 = time.perf_counter()
        ref = render_reference(vol, cams[0], tf)
        out["reference_s"] = round(time.perf_counter() - t0, 1)
        rgb = ref[..., :3]
        mask = ref[..., 3] > 0
        out["footprint_pixels"] = int(mask.sum())
        psnrs = {}
        for name, img in images.items():
            if name in ("null", "emit_floor", "fragment_floor"):
                continue
            im = img if name == "vtk_pt" else img[..., :3]
            psnrs[name] = {"footprint": psnr(im, rgb, mask), "all": psnr(im, rgb)}
        if vtk_proc is not None:
            from vtk_scene import VtkProcess

            raw = VtkProcess(vol, tf, "pt", (args.size, args.size), raw_alpha=True)
            raw.frame(warm_cam)
            _, img = raw.frame(cams[0], image=True)
            raw.close()
            psnrs["vtk_pt_raw_alpha"] = {"footprint": psnr(img, rgb, mask), "all": psnr(img, rgb)}
        out["psnr_db"] = psnrs
    if not args.no_extras:
        rgba = tf.rgba.copy()  # early discard: a TF transparent below s = 0.3
        rgba[: int(0.3 * 255), 3] = 0.0
        sparse = TransferFunction(rgba, unit_distance=tf.unit_distance)
        for on in (True, False):
            hapt.render(warm_cam, sparse, discard=on)
            ts = [hapt.render(c, sparse, discard=on)[1] for c in cams[:5]]
            out[f"discard_{'on' if on else 'off'}"] = {
                "frame_ms": round(float(np.median([t["frame_ms"] for t in ts])), 1),
                "filter_ms": round(float(np.median([t["filter_ms"] for t in ts])), 1),
                "cells_drawn": ts[0]["cells_drawn"]}
        if vtk_proc is not None:
            out["cube_centre_alpha"] = cube_check(TransferFunction)
    for r in {id(r): r for r, _ in configs.values()}.values():
        r.release()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
