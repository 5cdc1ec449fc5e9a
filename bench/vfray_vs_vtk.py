"""VF-Ray-GPU against VTK in one run, with HAPT and PTINT beside it (thesis 3.1; 5.1, tables
5.2-5.3; docs/benchmarks.md "VF-Ray").

Datasets: the blunt fin (PLOT3D density) and SPX from ``sample_data/``, and a generated
post-sized mesh (``post``: a curvilinear grid around a cylinder, 300 degrees of an annulus, so
rays leave through the hole and enter again; about 500K tetrahedra like the LOX post of thesis
table 5.1), all normalised into [-1, 1] with scalars in [0, 1]. 512 x 512, orthographic
(half-height sqrt 3, VTK's ParallelScale), elevation 20, azimuth 30 + 36 k for a 10-view
rotation, HAPT's default transfer function, unit distance 0.5, black background.

Configurations, interleaved view by view (every configuration renders view k before any renders
view k + 1), so that load from other jobs on the shared machine hits all of them:

* ``vfray``: VF-Ray-GPU with early ray termination at 0.995 (the default); ``vfray_ert_off``:
  the same with termination off (1.0), for the saving; ``vfray_opaque`` / ``vfray_opaque_ert_off``
  the same pair with the transfer function's opacity scaled by 4 (rays that do saturate);
* ``hapt`` (psi, centroid sort included) and ``ptint`` (two steps, sort included): their frame
  times and GPU bytes, the thesis's table 5.3 in our terms;
* ``vtk_pt``: ``vtkProjectedTetrahedraMapper``; ``vtk_ppi``: ``vtkUnstructuredGridVolumeRayCastMapper``
  with ``vtkUnstructuredGridPartialPreIntegration`` -- both in a child process (VTK's EGL window
  and our context cannot share one), offscreen with ``SetMultiSamples(0)`` (the JSON records the
  window's sample count), the scene of ``bench/vtk_scene.py``.

Timing boundary, the same on both sides (``bench/vtk_scene.py``): ours, the render call from the
camera to the float image in host memory (all kernels finished, image read back); VTK,
``Render()`` + ``WaitForCompletion()`` + the readback of the window into host memory (VTK reads
RGBA8, we read RGBA32F: 4x the bytes, counted against us). Warm-up: ours one frame of each
configuration on a view of its own, then every timed view once untimed; VTK PT renders each
view once untimed before the timed frame, as ours; the VTK ray caster is timed on its first
frame of each view after the child's untimed start-up frame (it caches nothing per view and a
frame costs seconds). Medians over the views of the wall time and of the process CPU time (all
threads of the process that renders, llvmpipe's included); the 1-minute load average sampled
through the run (``bench_common.LoadMonitor``: ``provisional`` when it went above the cores).

Image error of the first view against ``core.volume.reference`` (exact), premultiplied RGB over
black, PSNR over the reference's footprint (alpha > 0); VTK's ray caster samples pixel corners,
so its error is measured with the camera shifted by half a pixel (``pixel_corner_camera``).

    python bench/vfray_vs_vtk.py [--size 512] [--frames 10] [--datasets blunt,spx,post] [--no-vtk]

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
import vtk_scene  # noqa: E402  (sets VTK's EGL window before vtk is imported)
from bench_common import LoadMonitor, data_file  # noqa: E402

#: the opacity scale of the opaque transfer function on which early ray termination is measured
OPAQUE_SCALE = 4.0


def post_mesh(n_r=41, n_theta=60, n_z=43):
    """A post-sized curvilinear grid: 300 degrees of an annulus r in [0.25, 1] around a post, z in
    [-0.8, 0.8], 5 tetrahedra per hexahedron (40 x 59 x 42 x 5 = 495,600), with a smooth
    flow-like scalar (a wake behind the post plus a vertical gradient)."""
    from core.volume.model import CurvilinearVolume

    r = 0.25 + 0.75 * np.linspace(0.0, 1.0, n_r) ** 1.5  # finer near the post
    theta = np.radians(np.linspace(30.0, 330.0, n_theta))
    z = np.linspace(-0.8, 0.8, n_z)
    Z, T, R = np.meshgrid(z, theta, r, indexing="ij")  # x (r) fastest
    x, y = R * np.cos(T), R * np.sin(T)
    wake = np.exp(-((y / (0.3 + 0.4 * np.clip(x, 0, None))) ** 2)) * (x > 0)
    s = 0.6 * wake * np.exp(-0.8 * R) + 0.25 * (Z + 0.8) / 1.6 + 0.15 * np.cos(3 * T) * (1 - R)
    grid = CurvilinearVolume(dims=(n_r, n_theta, n_z),
                             positions=np.stack([x.ravel(), y.ravel(), Z.ravel()], axis=1),
                             scalars=s.ravel(), name="post (generated)")
    return grid.to_tets()


def load(name):
    from core.volume.io import load_tet_volume

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if name == "blunt":
            vol = load_tet_volume(str(data_file("bluntfinxyz.bin")), q=str(data_file("bluntfinq.bin")),
                                  field="density")
        elif name == "spx":
            vol = load_tet_volume(str(data_file("spx.vtk")))
        elif name == "post":
            vol = post_mesh()
        else:
            raise SystemExit(f"unknown dataset {name!r}")
    return vol.normalized()


def rotation(frames: int, size: int):
    """The bench's transfer function (HAPT's default) and its views: 512 x 512 (``size``)
    orthographic, elevation 20, azimuth 30 + 36 k for k < ``frames``."""
    from core.volume.camera import Camera
    from core.volume.transfer_function import TransferFunction

    return (TransferFunction.preset("hapt"),
            [Camera.orbit(30.0 + 36.0 * k, 20.0, size=size) for k in range(frames)])


def psnr(img_rgb, ref_rgb, mask):
    d = np.asarray(img_rgb, np.float64)[mask] - np.asarray(ref_rgb, np.float64)[mask]
    mse = float(np.mean(d ** 2))
    return float("inf") if mse == 0 else round(10.0 * np.log10(1.0 / mse), 2)


def median(values):
    return round(float(np.median(values)), 1)


def bench_dataset(name, args, tf, cams, warm_cam, monitor):
    from core.render.hapt import HaptRenderer
    from core.render.ptint import PtintRenderer
    from core.render.vfray import VFRayError, VFRayRenderer

    vol = load(name)
    row = {"tetrahedra": vol.n_tets, "vertices": vol.n_vertices}
    from core.volume.transfer_function import TransferFunction

    vf = VFRayRenderer(vol, max_image_pixels=args.size * args.size)
    opaque = TransferFunction.preset("hapt", opacity_scale=OPAQUE_SCALE)
    ours = {"vfray": (vf, tf, {}), "vfray_ert_off": (vf, tf, {"max_opacity": 1.0}),
            "vfray_opaque": (vf, opaque, {}), "vfray_opaque_ert_off": (vf, opaque, {"max_opacity": 1.0})}
    if not args.no_peers:
        ours["hapt"] = (HaptRenderer(vol), tf, {})
        ours["ptint"] = (PtintRenderer(vol), tf, {"variant": "ptint"})
    vtk = {}
    if not args.no_vtk:
        vtk = {"vtk_pt": (vtk_scene.VtkProcess(vol, tf, "pt", (args.size, args.size)), 1),
               "vtk_ppi": (vtk_scene.VtkProcess(vol, tf, "ppi", (args.size, args.size)), 0)}
    samples = {k: [] for k in list(ours) + list(vtk)}
    images = {}
    for r, tf_k, kw in ours.values():
        r.render(warm_cam, tf_k, **kw)  # compilation, first uploads, list sizes
    row["load_before"] = round(os.getloadavg()[0], 2)
    for k, cam in enumerate(cams):
        monitor.sample()
        for key, (r, tf_k, kw) in ours.items():
            r.render(cam, tf_k, **kw)  # the view once untimed, as VTK PT's warm frame
            c0, w0 = time.process_time(), time.perf_counter()
            img, t = r.render(cam, tf_k, **kw)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            samples[key].append({"frame_ms": wall * 1e3, "cpu_ms": cpu * 1e3, **{
                f: t[f] for f in ("cells_visited", "rays_terminated", "gpu_bytes") if f in t}})
            if k == 0 and tf_k is tf:
                images[key] = img
        for key, (proc, warm) in vtk.items():
            for _ in range(warm):
                proc.frame(cam)
            t, first = proc.frame(cam, image=(k == 0))
            samples[key].append({"frame_ms": t["frame_ms"], "cpu_ms": t["cpu_ms"],
                                 "readback_ms": t["readback_ms"]})
            if k == 0:
                images[key] = first
    row["load_after"] = round(os.getloadavg()[0], 2)
    for key, ts in samples.items():
        row[key] = {"frame_ms": median([t["frame_ms"] for t in ts]), "cpu_ms": median([t["cpu_ms"] for t in ts])}
        if "readback_ms" in ts[0]:
            row[key]["readback_ms"] = median([t["readback_ms"] for t in ts])
        for f in ("cells_visited", "rays_terminated"):
            if f in ts[0]:
                row[key][f] = int(np.median([t[f] for t in ts]))
    for key, (r, _, _) in ours.items():
        row[key]["gpu_bytes"] = int(r.gpu_bytes)
        row[key]["gpu_kb"] = round(r.gpu_bytes / 1024)
    row["vfray_bytes_per_tet"] = round(vf.bytes_per_tet, 2)
    # past the budget: the renderer refuses the mesh and names the budget
    try:
        VFRayRenderer(vol, budget_bytes=vf.mesh_bytes // 2).release()
        row["over_budget"] = "accepted (a bug)"
    except VFRayError as exc:
        row["over_budget"] = str(exc)
    row["vfray_mesh_kb"] = round(vf.mesh_bytes / 1024)
    for tag in ("", "_opaque"):  # early ray termination: the cells and the time it saves
        on, off = row[f"vfray{tag}"], row[f"vfray{tag}_ert_off"]
        row[f"ert{tag}_cells_saved_pct"] = round(100.0 * (1 - on["cells_visited"] / off["cells_visited"]), 2)
        row[f"ert{tag}_cpu_saved_pct"] = round(100.0 * (1 - on["cpu_ms"] / off["cpu_ms"]), 2)
    if vtk:
        row["frame_rate_vfray_over_vtk_pt"] = round(row["vtk_pt"]["frame_ms"] / row["vfray"]["frame_ms"], 3)
        row["frame_rate_vfray_over_vtk_ppi"] = round(row["vtk_ppi"]["frame_ms"] / row["vfray"]["frame_ms"], 3)
        row["cpu_ratio_vtk_pt_over_vfray"] = round(row["vtk_pt"]["cpu_ms"] / row["vfray"]["cpu_ms"], 3)
        row["cpu_ratio_vtk_ppi_over_vfray"] = round(row["vtk_ppi"]["cpu_ms"] / row["vfray"]["cpu_ms"], 3)
    if not args.no_reference:
        row["psnr_db"] = image_errors(vol, tf, cams[0], images, vtk, args)
    for key, (proc, _) in vtk.items():
        row[f"{key}_multisamples"] = proc.multisamples
        row["vtk_version"] = proc.version
        proc.close()
    for r in {id(r): r for r, _, _ in ours.values()}.values():
        r.release()
    return row


def image_errors(vol, tf, cam, images, vtk, args):
    from core.volume.reference import render_reference

    t0 = time.perf_counter()
    ref = render_reference(vol, cam, tf)
    out = {"reference_s": round(time.perf_counter() - t0, 1)}
    mask = ref[..., 3] > 0
    for key, img in images.items():
        if key == "vtk_ppi":  # rays through pixel corners: compare with the shifted camera
            corner = vtk_scene.pixel_corner_camera(cam)
            ref_c = render_reference(vol, corner, tf)
            out[key] = psnr(img, ref_c[..., :3], ref_c[..., 3] > 0)
            continue
        out[key] = psnr(img if key.startswith("vtk") else img[..., :3], ref[..., :3], mask)
    out["footprint_pixels"] = int(mask.sum())
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--datasets", default="blunt,spx,post")
    ap.add_argument("--no-vtk", action="store_true")
    ap.add_argument("--no-peers", action="store_true", help="skip HAPT and PTINT")
    ap.add_argument("--no-reference", action="store_true")
    args = ap.parse_args(argv)

    from core.gpu import gl_info
    from core.volume.camera import Camera

    tf, cams = rotation(args.frames, args.size)
    warm_cam = Camera.orbit(12.0, 20.0, size=args.size)
    load = LoadMonitor()
    out = {"bench": "vfray_vs_vtk", "size": args.size, "frames": args.frames,
           "machine": f"{platform.machine()}, {os.cpu_count()} cpus",
           "lp_num_threads": os.environ.get("LP_NUM_THREADS", "default (all cpus)"),
           "gl_renderer": gl_info()["gl_renderer"]}
    for name in args.datasets.split(","):
        out[name] = bench_dataset(name, args, tf, cams, warm_cam, load)
    out.update(load.summary())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
