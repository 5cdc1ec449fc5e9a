"""Cameras where users put them (issue 16), before and after, in one run.

Before: the tree at ``--baseline-rev`` (``git archive``), imported as the package ``core_before``
(core uses relative imports only) with its own shaders; after: the working tree. Both sides'
renderers live in one process on ONE GL context and are interleaved view by view (the side that
goes first alternates), so load from other jobs hits both alike.

1. Speed of the orthographic fast path: HAPT (psi, resident cells, centroid sort included) on the
   blunt fin normalised into [-1, 1], 512 x 512, half-height sqrt 3, elevation 20, azimuth
   30 + 36 k, ``--frames`` views x ``--rounds`` rounds after one warm-up frame per side; medians
   of frame_ms and of the process CPU time of each frame (all threads, llvmpipe's too), and the
   PSNR of the first view against the exact reference (footprint = pixels the reference covers).
2. The issue's perspective sweep (skipped with ``--speed-only``): FOV 40, eye distances 2.5,
   1.2, 0.9, 0.3 (0.3: inside the mesh), azimuth 30, elevation 20: non-finite pixels of HAPT
   'dvr' and PTINT at ``--nan-size`` (512) before and after, and their footprint PSNR against
   the (after) reference at ``--psnr-size`` (256), with the reference's time and lost rays.

    python bench/camera_sweep.py [--baseline-rev REV] [--frames 10] [--rounds 2] [--speed-only]

Prints one JSON line.
"""
from __future__ import annotations

import argparse
import importlib
import io
import json
import os
import platform
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

DISTANCES = (2.5, 1.2, 0.9, 0.3)


def _data() -> Path:
    for folder in (ROOT.parent / "shared" / "data" / "volumes", ROOT / "sample_data"):
        if (folder / "bluntfinxyz.bin").exists():
            return folder
    raise SystemExit("bench/camera_sweep.py: bluntfinxyz.bin not found")


def baseline_package(rev: str, into: Path) -> str:
    """The tree at ``rev`` unpacked into ``into``: ``core`` renamed ``core_before`` next to that
    tree's ``gpu_shaders`` (where core's shader loader looks). Returns the package name."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "core", "gpu_shaders"],
                             check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(into)
    shutil.move(str(into / "core"), str(into / "core_before"))
    sys.path.insert(0, str(into))
    return "core_before"


def load(pkg: str):
    """(volume, modules) from package ``pkg`` (``core`` or ``core_before``)."""
    mods = {name: importlib.import_module(f"{pkg}.{name}") for name in
            ("volume.io", "volume.camera", "volume.transfer_function", "render.hapt", "render.ptint")}
    data = _data()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vol = mods["volume.io"].load_tet_volume(str(data / "bluntfinxyz.bin"), q=str(data / "bluntfinq.bin"))
    return vol.normalized(), mods


def psnr(img, ref):
    m = ref[..., 3] > 0
    if not np.isfinite(img[m]).all():
        return None
    return round(float(10 * np.log10(1.0 / np.mean((img[m] - ref[m]) ** 2))), 2)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-rev", default="HEAD", help="git revision of the 'before' tree")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--nan-size", type=int, default=512)
    ap.add_argument("--psnr-size", type=int, default=256)
    ap.add_argument("--speed-only", action="store_true", help="part 1 only")
    args = ap.parse_args(argv)

    from core.gpu import get_context, gl_info
    from core.volume.reference import render_reference

    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", args.baseline_rev], check=True,
                         capture_output=True, text=True).stdout.strip()
    out = {"bench": "camera_sweep", "baseline_rev": rev, "frames": args.frames, "rounds": args.rounds,
           "machine": f"{platform.machine()}, {os.cpu_count()} cpus", "load_before": os.getloadavg()[0]}
    ctx = get_context()
    with tempfile.TemporaryDirectory() as tmp:
        sides = {"before": load(baseline_package(rev, Path(tmp))), "after": load("core")}
        vol, mods = sides["after"]
        Camera = mods["volume.camera"].Camera
        tf = mods["volume.transfer_function"].TransferFunction.preset("hapt")
        hapt = {k: m["render.hapt"].HaptRenderer(v, ctx=ctx) for k, (v, m) in sides.items()}
        for r in hapt.values():
            r.render(Camera.orbit(12.0, 20.0, size=512), tf)  # warm-up: compilation, first upload
        ref = render_reference(vol, Camera.orbit(30.0, 20.0, size=512), tf)
        samples = {k: {"frame_ms": [], "cpu_ms": []} for k in sides}
        for rnd in range(args.rounds):
            for k in range(args.frames):
                cam = Camera.orbit(30.0 + 36.0 * k, 20.0, size=512)
                names = list(sides) if (rnd + k) % 2 == 0 else list(sides)[::-1]
                for name in names:
                    c0 = time.process_time()
                    img, t = hapt[name].render(cam, tf)
                    samples[name]["cpu_ms"].append((time.process_time() - c0) * 1e3)
                    samples[name]["frame_ms"].append(t["frame_ms"])
                    if rnd == 0 and k == 0:
                        out[name] = {"ortho_psnr": psnr(img, ref)}
        for name, s in samples.items():
            out[name].update({"ortho_frame_ms": round(float(np.median(s["frame_ms"])), 1),
                              "ortho_cpu_ms": round(float(np.median(s["cpu_ms"])), 1), "n": len(s["frame_ms"])})
        out["ortho_frame_ratio_after_over_before"] = round(out["after"]["ortho_frame_ms"] / out["before"]["ortho_frame_ms"], 3)
        out["ortho_cpu_ratio_after_over_before"] = round(out["after"]["ortho_cpu_ms"] / out["before"]["ortho_cpu_ms"], 3)

        if not args.speed_only:
            ptint = {k: m["render.ptint"].PtintRenderer(v, ctx=ctx) for k, (v, m) in sides.items()}
            for dist in DISTANCES:
                stats = {}
                t0 = time.perf_counter()
                ref = render_reference(vol, Camera.orbit(30, 20, fov=40, distance=dist, size=args.psnr_size),
                                       tf, stats=stats)
                out.setdefault("reference", {})[str(dist)] = {
                    "s": round(time.perf_counter() - t0, 1), "lost": stats["lost"],
                    "covered": int((ref[..., 3] > 0).sum())}
                for name in sides:
                    for rname, r in (("hapt", hapt[name]), ("ptint", ptint[name])):
                        big = r.render(Camera.orbit(30, 20, fov=40, distance=dist, size=args.nan_size), tf)[0]
                        small = r.render(Camera.orbit(30, 20, fov=40, distance=dist, size=args.psnr_size), tf)[0]
                        out[name].setdefault("nonfinite_pixels", {})[f"{rname}_{dist}"] = int(
                            (~np.isfinite(big)).any(axis=-1).sum())
                        out[name].setdefault("persp_psnr", {})[f"{rname}_{dist}"] = psnr(small, ref)
            for r in ptint.values():
                r.release()
        for r in hapt.values():
            r.release()
    out["gl_renderer"] = gl_info()["gl_renderer"]
    out["load_after"] = os.getloadavg()[0]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
