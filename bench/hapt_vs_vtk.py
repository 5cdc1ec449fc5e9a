"""HAPT against VTK's vtkProjectedTetrahedraMapper in one run (thesis 3.4, 5; docs/benchmarks.md).

Same dataset (normalised into [-1, 1], scalars normalised to [0, 1]), same view (parallel,
ParallelScale sqrt 3, azimuth 30 elevation 20, 10-frame rotation azimuth += 36), 512 x 512,
HAPT's default transfer function, unit distance 0.5, black background. Per frame medians:
HAPT (sorting included, psi integration, both vertex-fetch paths), the null pass (same points and
vertex stage, a geometry stage that emits nothing), the emission floor (unclassified 4-triangle
strips per cell through the same fragment stage), HAPT with PT averaging, VTK PT (a warm
frame). PSNR of each against ``core.volume.reference`` (exact ray caster) on the first view, over
the volume's footprint (reference alpha > 0), RGB over black.

    python bench/hapt_vs_vtk.py [PATH] [--q Q] [--field F] [--size 512] [--frames 10]

Prints one JSON line.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

DATA = Path("/work/shared/data/volumes")


def psnr(img_rgb, ref_rgb, mask):
    mse = float(np.mean((np.asarray(img_rgb, np.float64)[mask] - np.asarray(ref_rgb, np.float64)[mask]) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(1.0 / mse)


def vtk_frames(vol, tf, cams, size):
    import vtk
    from vtk.util import numpy_support as ns

    pts = vtk.vtkPoints()
    pts.SetData(ns.numpy_to_vtk(vol.positions.astype(np.float64), deep=True))
    grid = vtk.vtkUnstructuredGrid()
    grid.SetPoints(pts)
    m = vol.n_tets
    cells = np.hstack([np.full((m, 1), 4, dtype=np.int64), vol.tets.astype(np.int64)]).ravel()
    ca = vtk.vtkCellArray()
    ca.SetCells(m, ns.numpy_to_vtkIdTypeArray(cells, deep=True))
    grid.SetCells(vtk.VTK_TETRA, ca)
    sc = ns.numpy_to_vtk(vol.normalized_scalars.astype(np.float64), deep=True)
    sc.SetName("s")
    grid.GetPointData().SetScalars(sc)

    colour = vtk.vtkColorTransferFunction()
    opacity = vtk.vtkPiecewiseFunction()
    for i, (r, g, b, a) in enumerate(tf.rgba):
        colour.AddRGBPoint(i / 255.0, float(r), float(g), float(b))
        opacity.AddPoint(i / 255.0, float(a) * tf.opacity_scale)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(colour)
    prop.SetScalarOpacity(opacity)
    prop.SetScalarOpacityUnitDistance(tf.unit_distance)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()
    mapper = vtk.vtkProjectedTetrahedraMapper()
    mapper.SetInputData(grid)
    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    ren = vtk.vtkRenderer()
    ren.SetBackground(0, 0, 0)
    ren.AddVolume(volume)
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(size, size)
    win.AddRenderer(ren)

    def set_camera(cam):
        c = ren.GetActiveCamera()
        c.ParallelProjectionOn()
        c.SetParallelScale(float(1.0 / cam.projection[1, 1]))
        eye = cam.eye
        c.SetPosition(*eye)
        c.SetFocalPoint(*(eye + cam.view_direction))
        c.SetViewUp(*cam.view[1, :3])
        p22, p23 = cam.projection[2, 2], cam.projection[2, 3]
        n, f = (p23 + 1) / p22, (p23 - 1) / p22  # glOrtho: p22 = -2/(f-n), p23 = -(f+n)/(f-n)
        c.SetClippingRange(float(min(n, f)), float(max(n, f)))

    def grab():
        w2i = vtk.vtkWindowToImageFilter()
        w2i.SetInput(win)
        w2i.SetInputBufferTypeToRGB()
        w2i.ReadFrontBufferOff()
        w2i.Update()
        arr = ns.vtk_to_numpy(w2i.GetOutput().GetPointData().GetScalars())
        return arr.reshape(size, size, 3).astype(np.float64) / 255.0  # row 0 bottom

    times = []
    first_image = None
    for k, cam in enumerate(cams):
        set_camera(cam)
        win.Render(); win.Render()  # warm this view (VTK PT drops the farthest batch on a view's first frame)
        t0 = time.perf_counter()
        win.Render()
        times.append(time.perf_counter() - t0)
        if k == 0:
            first_image = grab()
    info = win.ReportCapabilities().splitlines()
    renderer = next((ln.split(":", 1)[1].strip() for ln in info if "OpenGL renderer" in ln), "")
    return times, first_image, renderer, vtk.vtkVersion.GetVTKVersion()


def cube_check(size=128, stage="hapt", state=None):
    """Constant scalar, constant TF alpha 0.3 on a 5-tet cube [-0.8, 0.8]^3: alpha at the image
    centre, exact 1 - exp(-tau d) vs HAPT vs VTK PT (shows PT's linear opacity interpolation)."""
    from core.render.hapt import render_hapt
    from core.volume.camera import Camera
    from core.volume.model import RegularVolume
    from core.volume.transfer_function import TransferFunction

    cube = RegularVolume(dims=(2, 2, 2), spacing=(1.6,) * 3, origin=(-0.8,) * 3,
                         scalars=np.full(8, 0.5), scalar_range=(0.0, 1.0)).to_tets()
    rgba = np.zeros((256, 4), np.float32)
    rgba[:, :3] = 1.0
    rgba[:, 3] = 0.3
    tf = TransferFunction(rgba)
    cam = Camera.orbit(30, 20, size=size)
    o, d = cam.pixel_rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (-0.8 - o) / d, (0.8 - o) / d
    depth = np.clip(np.maximum(ta, tb).min(-1) - np.minimum(ta, tb).max(-1), 0, None)
    exact = 1 - np.exp(-tf.attenuation()[0] * depth)
    c = size // 2
    if stage == "hapt":  # GL work of ours first: VTK's EGL context is current afterwards
        hapt, _ = render_hapt(cube, cam, tf)
        return {"exact": round(float(exact[c, c]), 4), "hapt": round(float(hapt[c, c, 3]), 4)}
    _, vimg, _, _ = vtk_frames(cube, tf, [cam], size)
    return {**state, "vtk_pt": round(float(vimg[c, c, 0]), 4)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("path", nargs="?", default=str(DATA / "bluntfinxyz.bin"))
    ap.add_argument("--q", default=None, help="PLOT3D q file (default: bluntfinq.bin for the blunt fin)")
    ap.add_argument("--field", default=None)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--no-vtk", action="store_true")
    ap.add_argument("--no-reference", action="store_true")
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
    out = {"bench": "hapt_vs_vtk", "dataset": Path(args.path).name, "tetrahedra": vol.n_tets,
           "size": args.size, "frames": args.frames}

    def run(renderer, **kw):
        renderer.render(cams[0], tf, **kw)  # warm: shader compile, first upload
        ts, first = [], None
        for k, cam in enumerate(cams):
            img, t = renderer.render(cam, tf, **kw)
            ts.append(t)
            if k == 0:
                first = img
        med = {k: float(np.median([t[k] for t in ts])) for k in ("sort_ms", "filter_ms", "draw_ms", "frame_ms")}
        return med, first

    results = {}
    images = {}
    for fetch in ("attributes", "ssbo"):
        r = HaptRenderer(vol, fetch=fetch)
        results[f"hapt_{fetch}"], images[f"hapt_{fetch}"] = run(r)
        results[f"null_{fetch}"], _ = run(r, null=True)
        results[f"emit_floor_{fetch}"], _ = run(r, null="emit")
        if fetch == "attributes":
            results["hapt_average"], images["hapt_average"] = run(r, integration="average")
            out["gpu_bytes"] = r.gpu_bytes
        if fetch == "attributes":  # early discard: a TF transparent below s = 0.3
            rgba = tf.rgba.copy()
            rgba[: int(0.3 * 255), 3] = 0.0
            sparse = TransferFunction(rgba, unit_distance=tf.unit_distance)
            for on in (True, False):
                r.render(cams[0], sparse, discard=on)
                ts = [r.render(c, sparse, discard=on)[1] for c in cams[:4]]
                out[f"discard_{'on' if on else 'off'}"] = {
                    "frame_ms": round(float(np.median([t["frame_ms"] for t in ts])), 2),
                    "filter_ms": round(float(np.median([t["filter_ms"] for t in ts])), 2),
                    "cells_drawn": ts[0]["cells_drawn"]}
        r.release()
    out["gl_renderer"] = gl_info()["gl_renderer"]
    for k, v in results.items():
        out[k] = {kk: round(vv, 2) for kk, vv in v.items()}
    best = min(("attributes", "ssbo"), key=lambda f: results[f"hapt_{f}"]["frame_ms"])
    out["fastest_fetch"] = best
    hapt_ms = results[f"hapt_{best}"]["frame_ms"]
    out["draw_over_null"] = round(results[f"hapt_{best}"]["draw_ms"] / results[f"null_{best}"]["draw_ms"], 2)
    out["mtets_per_s"] = round(vol.n_tets / hapt_ms / 1e3, 3)

    ref = None
    if not args.no_reference:
        from core.volume.reference import render_reference

        t0 = time.perf_counter()
        ref = render_reference(vol, cams[0], tf)
        out["reference_s"] = round(time.perf_counter() - t0, 1)
        mask = ref[..., 3] > 0
        out["psnr_hapt_psi"] = round(psnr(images[f"hapt_{best}"][..., :3], ref[..., :3], mask), 2)
        out["psnr_hapt_average"] = round(psnr(images["hapt_average"][..., :3], ref[..., :3], mask), 2)
    if not args.no_vtk:
        cube = cube_check(stage="hapt")
        times, vimg, vren, vver = vtk_frames(vol, tf, cams, args.size)
        out["vtk_version"] = vver
        out["vtk_gl_renderer"] = vren
        out["vtk_pt_frame_ms"] = round(float(np.median(times)) * 1e3, 2)
        out["frame_rate_ratio_hapt_over_vtk"] = round(out["vtk_pt_frame_ms"] / hapt_ms, 3)
        if ref is not None:
            out["psnr_vtk_pt"] = round(psnr(vimg, ref[..., :3], ref[..., 3] > 0), 2)
        out["cube_centre_alpha"] = cube_check(stage="vtk", state=cube)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
