"""Reference ray caster vs VTK's ray caster with partial pre-integration (one JSON line).

VTK: vtkUnstructuredGridVolumeRayCastMapper + vtkUnstructuredGridPartialPreIntegration
(Moreland & Angel), parallel projection, ParallelScale sqrt(3) on the data normalised into
[-1, 1], azimuth 30 / elevation 20, the HAPT default transfer function as 256 colour and opacity
points on the normalised scalars, scalar opacity unit distance 0.5, black background, offscreen
through EGL. Ours: core.volume.reference.render_reference on the same camera and TF.

VTK's frame buffer holds the image composited over black, i.e. our premultiplied RGB, so the RGB
channels are compared (0-255 units; PSNR with peak 1 over all pixels and over the footprint).

    VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow python bench/reference_vs_vtk.py [--size 256]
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
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

from core.volume.camera import Camera  # noqa: E402
from core.volume.io import load_tet_volume  # noqa: E402
from core.volume.reference import render_reference  # noqa: E402
from core.volume.transfer_function import TransferFunction  # noqa: E402


def vtk_render(vol, tf: TransferFunction, size: int, azimuth=30.0, elevation=20.0, repeats=3, raw_alpha=False):
    import vtk
    from vtk.util import numpy_support as ns

    pts = vtk.vtkPoints()
    pts.SetData(ns.numpy_to_vtk(vol.positions.astype(np.float64), deep=True))
    ug = vtk.vtkUnstructuredGrid()
    ug.SetPoints(pts)
    m = vol.n_tets
    cells = vtk.vtkCellArray()
    offsets = ns.numpy_to_vtkIdTypeArray(np.arange(0, 4 * m + 1, 4, dtype=np.int64), deep=True)
    cells.SetData(offsets, ns.numpy_to_vtkIdTypeArray(vol.tets.astype(np.int64).ravel(), deep=True))
    ug.SetCells(vtk.VTK_TETRA, cells)
    sc = ns.numpy_to_vtk(vol.normalized_scalars.astype(np.float64), deep=True)
    sc.SetName("s")
    ug.GetPointData().SetScalars(sc)

    ctf = vtk.vtkColorTransferFunction()
    ctf.SetColorSpaceToRGB()
    otf = vtk.vtkPiecewiseFunction()
    col = tf.colour()
    # vtkUnstructuredGridPartialPreIntegration reads the opacity function as attenuation times
    # unit distance (tau = value / unit_distance, see its GetTransferFunction), whereas our (and
    # VTK's sampling mappers') convention is tau = -ln(1 - a) / unit_distance: hand VTK the
    # values -ln(1 - a), so both integrate the same tau. (With the raw alphas VTK renders a
    # different, more transparent volume: PSNR 29 dB on SPX.)
    vtk_opacity = tf.attenuation().astype(np.float64) * (tf.unit_distance / tf.opacity_scale) if raw_alpha is False \
        else np.minimum(tf.rgba[:, 3], 0.9999).astype(np.float64)
    for i in range(256):
        x = i / 255.0
        ctf.AddRGBPoint(x, *map(float, col[i]))
        otf.AddPoint(x, float(vtk_opacity[i]))
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(ctf)
    prop.SetScalarOpacity(otf)
    prop.SetScalarOpacityUnitDistance(tf.unit_distance / tf.opacity_scale)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()

    mapper = vtk.vtkUnstructuredGridVolumeRayCastMapper()
    mapper.SetInputData(ug)
    mapper.SetRayIntegrator(vtk.vtkUnstructuredGridPartialPreIntegration())
    mapper.AutoAdjustSampleDistancesOff()
    mapper.SetImageSampleDistance(1.0)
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
    cam = ren.GetActiveCamera()
    d = 3.0 * np.sqrt(3.0)
    cam.ParallelProjectionOn()
    cam.SetFocalPoint(0, 0, 0)
    cam.SetPosition(0, 0, d)
    cam.SetViewUp(0, 1, 0)
    cam.Azimuth(azimuth)
    cam.Elevation(elevation)
    cam.OrthogonalizeViewUp()
    cam.SetParallelScale(np.sqrt(3.0))
    cam.SetClippingRange(d - 1.01 * np.sqrt(3.0), d + 1.01 * np.sqrt(3.0))

    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        win.Render()
        times.append(time.perf_counter() - t0)
    w2i = vtk.vtkWindowToImageFilter()
    w2i.SetInput(win)
    w2i.SetInputBufferTypeToRGB()
    w2i.ReadFrontBufferOff()
    w2i.Update()
    img = w2i.GetOutput()
    wx, wy, _ = img.GetDimensions()
    arr = ns.vtk_to_numpy(img.GetPointData().GetScalars()).reshape(wy, wx, -1)  # row 0 bottom
    return arr[..., :3].astype(np.float64) / 255.0, float(np.median(times)), vtk.vtkVersion.GetVTKVersion()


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
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--datasets", default="spx,bluntfin")
    ap.add_argument("--save", metavar="DIR", help="write ours/vtk .npy and PNGs here")
    args = ap.parse_args()
    tf = TransferFunction.preset("hapt")
    out = {"bench": "reference_vs_vtk", "size": args.size, "machine": platform.machine(),
           "cpus": os.cpu_count(), "view": "ortho az30 el20 scale sqrt3", "tf": "hapt", "unit_distance": 0.5}
    data = os.environ.get("VOLSAMPLE_DATA", os.path.join(HERE, "..", "..", "shared", "data", "volumes"))
    files = {"spx": "spx.vtk", "bluntfin": "bluntfinxyz.bin"}  # blunt fin: density, 77 flat tets dropped
    for name in args.datasets.split(","):
        vol = load_tet_volume(os.path.join(data, files[name])).normalized()
        cam = Camera.orbit(30, 20, size=args.size)
        t0 = time.perf_counter()
        ours = render_reference(vol, cam, tf)
        t_ours = time.perf_counter() - t0
        theirs, t_vtk, version = vtk_render(vol, tf, args.size)
        ours_rgb = np.clip(ours[..., :3].astype(np.float64), 0, 1)
        d = {"tetrahedra": vol.n_tets, "degenerate_removed": vol.degenerate_removed,
             "reference_s": round(t_ours, 3), "vtk_ppi_s": round(t_vtk, 3), "pixel_centres": stats(ours_rgb, theirs)}
        # VTK's unstructured ray caster casts its rays through pixel *corners* (x = col, not
        # col + .5): the same camera shifted by half a pixel in x and y reproduces its sampling.
        shift = np.eye(4)
        shift[0, 3] = 1.0 / cam.width
        shift[1, 3] = 1.0 / cam.height
        cam_c = Camera(cam.view, shift @ cam.projection, cam.width, cam.height)
        ours_c = np.clip(render_reference(vol, cam_c, tf)[..., :3].astype(np.float64), 0, 1)
        d["vtk_pixel_corners"] = stats(ours_c, theirs)
        # VTK fed the raw alphas (its integrator then uses tau = a / unit_distance)
        raw, _, _ = vtk_render(vol, tf, args.size, repeats=1, raw_alpha=True)
        d["raw_alpha_psnr"] = stats(ours_c, raw)["psnr"]
        out[name] = d
        out["vtk"] = version
        if args.save:
            os.makedirs(args.save, exist_ok=True)
            np.save(os.path.join(args.save, f"{name}_reference.npy"), ours)
            np.save(os.path.join(args.save, f"{name}_vtk.npy"), theirs.astype(np.float32))
            from PIL import Image

            for tag, im in (("reference", ours_rgb), ("vtk", theirs), ("reference_corners", ours_c)):
                Image.fromarray(np.round(np.clip(im[::-1], 0, 1) * 255).astype(np.uint8)).save(
                    os.path.join(args.save, f"{name}_{tag}.png"))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
