"""HAPT against VTK's vtkProjectedTetrahedraMapper in one run (thesis 3.4, 5; docs/benchmarks.md).

Same dataset (normalised into [-1, 1], scalars normalised to [0, 1]), same view (parallel,
ParallelScale sqrt 3, azimuth 30 elevation 20, an N-frame rotation azimuth += 36), 512 x 512,
HAPT's default transfer function, unit distance 0.5, black background. The VTK scene is
``bench/vtk_scene.py`` (camera from our Camera, opacity convention per mapper: VTK PT reads the
opacity function as tau x unit distance, 8-bit, so it is handed tau / max tau with unit
distance 1 / max tau), run in a child process so that VTK's EGL window cannot disturb our
context and both can be timed alternately, round after round, in one run.

Per configuration, medians over rounds x frames of the wall time (ms) and of the process CPU
time (ms, all threads of the process that renders, i.e. llvmpipe's too: the work per frame,
much less sensitive than wall time to other jobs on a shared machine):
HAPT psi (resident cells + index buffer, the default; streamed records; ssbo fetch), the null
pass (same points and vertex stage, a geometry stage that emits nothing), the emission floor
(unclassified 4-triangle strips per cell, same fragment stage), the fragment floor (HAPT's
geometry, a fragment stage without shading: rasterisation + blending), HAPT PT-averaging, a
repeated view (the cached visibility order), VTK PT (a warm frame: 2 renders of each view first).
Image error of each against ``core.volume.reference`` (exact ray caster) on the first view, RGB
(premultiplied = over black), PSNR over the reference's footprint (alpha > 0) and over all
pixels; VTK PT also with the raw alphas (the setup that gave 19 dB before).

    python bench/hapt_vs_vtk.py [PATH] [--q Q] [--field F] [--size 512] [--frames 10] [--rounds 2]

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

DATA = (Path(__file__).resolve().parents[1].parent / "shared" / "data") / "volumes"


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
        _, _, img = vp.frames([cam], read_first=True)
        vp.close()
        out["vtk_pt_raw_alpha" if raw else "vtk_pt"] = round(float(img[c, c, 0]), 4)  # white: R = alpha
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("path", nargs="?", default=str(DATA / "bluntfinxyz.bin"))
    ap.add_argument("--q", default=None, help="PLOT3D q file (default: bluntfinq.bin for the blunt fin)")
    ap.add_argument("--field", default=None)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=2, help="alternations of all configurations")
    ap.add_argument("--no-vtk", action="store_true")
    ap.add_argument("--no-reference", action="store_true")
    ap.add_argument("--no-extras", action="store_true", help="skip ssbo/stream/probes/discard/cube")
    args = ap.parse_args(argv)

    from core.gpu import gl_info
    from core.render.hapt import HaptRenderer
    from core.volume.camera import Camera
    from core.volume.io import load_tet_volume
    from core.volume.transfer_function import TransferFunction

    opts = {}
    if "bluntfinxyz" in args.path:
        opts = {"q": args.q or str(DATA / "bluntfinq.bin"), "field": args.field or "density"}
    elif args.q:
        opts["q"] = args.q
    if args.field and "field" not in opts:
        opts["field"] = args.field
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vol = load_tet_volume(args.path, **opts).normalized()
    tf = TransferFunction.preset("hapt")
    cams = [Camera.orbit(30.0 + 36.0 * k, 20.0, size=args.size) for k in range(args.frames)]
    warm_cam = Camera.orbit(12.0, 20.0, size=args.size)  # not one of the timed views
    out = {"bench": "hapt_vs_vtk", "dataset": Path(args.path).name, "tetrahedra": vol.n_tets,
           "size": args.size, "frames": args.frames, "rounds": args.rounds,
           "machine": f"{platform.machine()}, {os.cpu_count()} cpus", "load_before": os.getloadavg()[0]}

    vtk_proc = None
    if not args.no_vtk:
        from vtk_scene import VtkProcess

        vtk_proc = VtkProcess(vol, tf, "pt", (args.size, args.size))
        out["vtk_version"] = vtk_proc.version
        out["vtk_gl_renderer"] = vtk_proc.gl_renderer

    attr = HaptRenderer(vol)  # resident cell records (the default when the mesh fits the budget)
    configs = {"hapt": (attr, {}), "null": (attr, {"null": True})}
    if not args.no_extras:
        stream = HaptRenderer(vol, resident=False)
        ssbo = HaptRenderer(vol, fetch="ssbo")
        floor = HaptRenderer(vol)
        floor.extra_defines = {"FRAGMENT_FLOOR": 1}
        configs.update({"hapt_streamed": (stream, {}), "hapt_ssbo": (ssbo, {}),
                        "emit_floor": (attr, {"null": "emit"}), "fragment_floor": (floor, {}),
                        "hapt_average": (attr, {"integration": "average"})})
    samples = {k: [] for k in configs}
    samples["vtk_pt"] = []
    samples["hapt_same_view"] = []
    images = {}
    for rnd in range(args.rounds):
        for name, (r, kw) in configs.items():
            r.render(warm_cam, tf, **kw)  # compile, upload; a view of its own
            for k, cam in enumerate(cams):
                c0 = time.process_time()
                img, t = r.render(cam, tf, **kw)
                t["cpu_ms"] = (time.process_time() - c0) * 1e3
                samples[name].append(t)
                if rnd == 0 and k == 0:
                    images[name] = img
        for cam in cams[:5]:  # the view did not change: the order is reused
            attr.render(cam, tf)
            c0 = time.process_time()
            _, t = attr.render(cam, tf)
            t["cpu_ms"] = (time.process_time() - c0) * 1e3
            samples["hapt_same_view"].append(t)
        if vtk_proc is not None:
            wall, cpu, first = vtk_proc.frames(cams, warm=2, read_first=(rnd == 0))
            samples["vtk_pt"] += [{"frame_ms": w * 1e3, "cpu_ms": c * 1e3} for w, c in zip(wall, cpu)]
            if rnd == 0:
                images["vtk_pt"] = first
    out["load_after"] = os.getloadavg()[0]
    out["gl_renderer"] = gl_info()["gl_renderer"]
    out["gpu_bytes"] = attr.gpu_bytes
    for name, ts in samples.items():
        if not ts:
            continue
        keys = [k for k in ("sort_ms", "filter_ms", "draw_ms", "frame_ms", "cpu_ms") if k in ts[0]]
        out[name] = {k: round(float(np.median([t[k] for t in ts])), 1) for k in keys}
        out[name]["n"] = len(ts)
    hapt_ms = out["hapt"]["frame_ms"]
    out["mtets_per_s"] = round(vol.n_tets / hapt_ms / 1e3, 3)
    out["draw_over_null"] = round(out["hapt"]["draw_ms"] / out["null"]["draw_ms"], 2)
    if vtk_proc is not None:
        out["frame_rate_ratio_hapt_over_vtk"] = round(out["vtk_pt"]["frame_ms"] / hapt_ms, 3)
        out["cpu_ratio_vtk_over_hapt"] = round(out["vtk_pt"]["cpu_ms"] / out["hapt"]["cpu_ms"], 3)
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
            _, _, img = raw.frames(cams[:1], read_first=True)
            raw.close()
            psnrs["vtk_pt_raw_alpha"] = {"footprint": psnr(img, rgb, mask), "all": psnr(img, rgb)}
        out["psnr_db"] = psnrs
    if not args.no_extras:
        rgba = tf.rgba.copy()  # early discard: a TF transparent below s = 0.3
        rgba[: int(0.3 * 255), 3] = 0.0
        sparse = TransferFunction(rgba, unit_distance=tf.unit_distance)
        for on in (True, False):
            attr.render(warm_cam, sparse, discard=on)
            ts = [attr.render(c, sparse, discard=on)[1] for c in cams[:5]]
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
