"""Reference ray caster vs VTK's ray caster with partial pre-integration (one JSON line).

VTK: vtkUnstructuredGridVolumeRayCastMapper + vtkUnstructuredGridPartialPreIntegration
(Moreland & Angel), parallel projection, ParallelScale sqrt(3) on the data normalised into
[-1, 1], azimuth 30 / elevation 20, the HAPT default transfer function as 256 colour and opacity
points on the normalised scalars, scalar opacity unit distance 0.5, black background, offscreen
through EGL. Ours: core.volume.reference.render_reference on the same camera and TF.

VTK's frame buffer holds the image composited over black, i.e. our premultiplied RGB, so the RGB
channels are compared (0-255 units; PSNR with peak 1 over all pixels and over the footprint).

    VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow python bench/reference_vs_vtk.py [--size 512]

Timings (noisy side notes, not a target): one warm-up frame each, then ``--repeats`` frames of
ours and VTK's alternately, each timed to the image in host memory (VTK: ``Render()`` +
``WaitForCompletion()`` + RGBA8 readback; ours: the CPU ray caster's float image); medians.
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
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

from core.volume.camera import Camera  # noqa: E402
from core.volume.io import load_tet_volume  # noqa: E402
from core.volume.reference import render_reference  # noqa: E402
from core.volume.transfer_function import TransferFunction  # noqa: E402
from bench_common import LoadMonitor, data_file  # noqa: E402
from vtk_scene import VtkScene, pixel_corner_camera  # noqa: E402


def vtk_render(vol, tf: TransferFunction, size: int, azimuth=30.0, elevation=20.0, repeats=3, raw_alpha=False,
               ours=None):
    """VTK's ray caster + partial pre-integration (``bench/vtk_scene.py``, mapper 'ppi': the
    opacity function is read as attenuation x unit distance, so it is handed tau x unit
    distance, i.e. the values -ln(1 - a); ``raw_alpha`` hands it the alphas instead) on our
    orbit camera, ``SetMultiSamples(0)``. One warm-up frame, then ``repeats`` frames, each timed
    from ``Render()`` to the pixels in host memory; ``ours`` (a callable) is timed alternately
    with VTK's frames, so load from other jobs hits both. Returns (RGB image, median VTK seconds,
    median seconds of ``ours`` or None, VTK version)."""
    scene = VtkScene(vol, tf, "ppi", (size, size), raw_alpha=raw_alpha)
    scene.set_camera(Camera.orbit(azimuth, elevation, size=size))
    scene.render()  # warm-up (VTK builds its ray caster's cell structures on the first frame)
    if ours is not None:
        ours()  # the same warm-up on our side
    times, ours_times = [], []
    for _ in range(repeats):
        times.append(scene.render()["frame_ms"] / 1e3)
        if ours is not None:
            t0 = time.perf_counter()
            ours()
            ours_times.append(time.perf_counter() - t0)
    img = scene.read()
    scene.close()
    return (img, float(np.median(times)), float(np.median(ours_times)) if ours_times else None,
            VtkScene.version())


def stats(ours_rgb, vtk_rgb):
    diff = np.abs(ours_rgb - vtk_rgb)
    fp = (ours_rgb.max(-1) > 0.5 / 255) | (vtk_rgb.max(-1) > 0.5 / 255)

    def psnr(d):
        mse = float(np.mean(d**2))
        return None if mse == 0 else round(10 * np.log10(1 / mse), 2)

    return {
        "psnr": psnr(diff),
        "psnr_footprint": psnr(diff[fp]),
        "mean_abs": round(float(diff[fp].mean() * 255), 3),
        "max_abs": round(float(diff.max() * 255), 2),
        "pct_over_2": round(float(np.mean((diff[fp] > 2 / 255).any(-1)) * 100), 2),
        "footprint_pixels": int(fp.sum()),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=2, help="timed frames per side after a warm-up")
    ap.add_argument("--datasets", default="spx,bluntfin")
    ap.add_argument("--save", metavar="DIR", help="write ours/vtk .npy and PNGs here")
    args = ap.parse_args()
    tf = TransferFunction.preset("hapt")
    load = LoadMonitor()
    out = {"bench": "reference_vs_vtk", "size": args.size, "machine": platform.machine(),
           "cpus": os.cpu_count(), "view": "ortho az30 el20 scale sqrt3", "tf": "hapt", "unit_distance": 0.5,
           "utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}
    files = {"spx": "spx.vtk", "bluntfin": "bluntfinxyz.bin"}  # blunt fin: density, 77 flat tets dropped
    for name in args.datasets.split(","):
        vol = load_tet_volume(str(data_file(files[name]))).normalized()
        cam = Camera.orbit(30, 20, size=args.size)
        result = {}

        def ours():
            result["image"] = render_reference(vol, cam, tf)

        theirs, t_vtk, t_ours, version = vtk_render(vol, tf, args.size, repeats=args.repeats, ours=ours)
        load.sample()
        ours_rgb = np.clip(result["image"][..., :3].astype(np.float64), 0, 1)
        d = {"tetrahedra": vol.n_tets, "degenerate_removed": vol.degenerate_removed,
             "reference_s": round(t_ours, 3), "vtk_ppi_s": round(t_vtk, 3), "pixel_centres": stats(ours_rgb, theirs)}
        # VTK's unstructured ray caster casts its rays through pixel *corners* (x = col, not
        # col + .5): the same camera shifted by half a pixel in x and y reproduces its sampling.
        cam_c = pixel_corner_camera(cam)
        ours_c = np.clip(render_reference(vol, cam_c, tf)[..., :3].astype(np.float64), 0, 1)
        d["vtk_pixel_corners"] = stats(ours_c, theirs)
        # VTK fed the raw alphas (its integrator then uses tau = a / unit_distance)
        raw, _, _, _ = vtk_render(vol, tf, args.size, repeats=1, raw_alpha=True)
        d["raw_alpha_psnr"] = stats(ours_c, raw)["psnr"]
        out[name] = d
        out["vtk"] = version
        if args.save:
            os.makedirs(args.save, exist_ok=True)
            np.save(os.path.join(args.save, f"{name}_reference.npy"), result["image"])
            np.save(os.path.join(args.save, f"{name}_vtk.npy"), theirs.astype(np.float32))
            from PIL import Image

            for tag, im in (("reference", ours_rgb), ("vtk", theirs), ("reference_corners", ours_c)):
                Image.fromarray(np.round(np.clip(im[::-1], 0, 1) * 255).astype(np.uint8)).save(
                    os.path.join(args.save, f"{name}_{tag}.png"))
    out.update(load.summary())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
