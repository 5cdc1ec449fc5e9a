"""GPU figures for docs/benchmarks.md (issue 12, section 2): our renderers and VTK PT on a real GPU
through headless EGL, one JSON line per (mesh, image size, renderer). Run it through
``bench/gpu_figures.sh`` on a machine with an NVIDIA GPU (it checks the GL renderer is not a
software one and records the card); here (llvmpipe) only ``--quick`` makes sense, to check that
it runs.

Meshes:
* ``bluntfin`` -- sample_data's blunt fin (PLOT3D density), 187,318 tets;
* ``bluntfin500k`` -- the same curvilinear CFD grid resampled trilinearly in index space to
  55 x 44 x 44 points, 5 tets per cell: 499,230 tets (a 500K-tet CFD mesh: the larger meshes of
  the thesis are not in the data folder);
* ``grid10m`` -- a synthetic 127^3-point regular grid (126^3 cells x 5 = 10,001,880 tets, as
  bench/hapt_stream.py), which HAPT streams through its 256 MiB budget ('attributes') or holds
  resident ('ssbo').

Renderers: HAPT psi (``attributes``, and ``ssbo``), PTINT, IPTINT (two gradient-lit iso-surfaces
at 0.3 / 0.6 of the range), VTK PT (``vtkProjectedTetrahedraMapper``, ``SetMultiSamples(0)``, in
a child process; ``bench/vtk_scene.py``); sizes 512^2 and 2048^2. The timing boundary is the one
of bench/hapt_vs_vtk.py on both sides: sort + draw + finish + readback into host memory, one
warm-up frame of a view outside the rotation, then ``--frames`` views (azimuth 30 + 36 k),
medians; process CPU time beside the wall time.

    python bench/gpu_figures.py [--quick] [--cases bluntfin,bluntfin500k,grid10m] [--sizes 512,2048]
                                [--renderers hapt,vtk_pt,hapt_ssbo,ptint,iptint] [--frames 5]
                                [--budget-s 240]

``--budget-s``: a (mesh, size, renderer) whose warm-up frame shows it cannot finish its frames
in the time left is skipped with a JSON line saying so (the 10M mesh gets 2 frames, VTK runs
right after HAPT so that the pair is measured first).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

from bench_common import LoadMonitor, data_file  # noqa: E402

ISO_FRACTIONS = (0.3, 0.6)
ISO_COLOURS = ((1.0, 0.85, 0.4, 0.8), (0.3, 0.6, 1.0, 0.5))


def bluntfin(dims=None):
    """The blunt fin, or its grid resampled to ``dims`` points (trilinear in index space)."""
    from core.volume.io import load_tet_volume
    from core.volume.io.plot3d import read_plot3d_grids
    from core.volume.model import TetVolume
    from core.volume.tetrahedralize import grid_to_tets

    xyz = data_file("bluntfinxyz.bin")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if dims is None:
            return load_tet_volume(str(xyz), field="density")
        grid_dims, positions, _iblank, scalars, _freestream = read_plot3d_grids(xyz, field="density")[0][0]
    from scipy.ndimage import map_coordinates

    ni, nj, nk = grid_dims
    fields = np.concatenate([positions, scalars[:, None]], axis=1).reshape(nk, nj, ni, 4)
    axes = [np.linspace(0, n - 1, m) for n, m in zip((nk, nj, ni), dims[::-1])]
    kk, jj, ii = np.meshgrid(*axes, indexing="ij")
    out = np.stack([map_coordinates(fields[..., c], [kk, jj, ii], order=1) for c in range(4)], axis=-1)
    out = out.reshape(-1, 4)
    return TetVolume.from_arrays(out[:, :3], grid_to_tets(dims), out[:, 3], name="bluntfin500k")


def grid10m(cells=126):
    from core.volume.model import TetVolume
    from core.volume.tetrahedralize import grid_to_tets

    n = cells + 1
    ax = np.linspace(-1.0, 1.0, n, dtype=np.float32)
    z, y, x = np.meshgrid(ax, ax, ax, indexing="ij")
    pos = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    r = np.sqrt((pos.astype(np.float64) ** 2).sum(1))
    s = (np.cos(6.0 * r) * np.exp(-r)).astype(np.float32)
    return TetVolume.from_arrays(pos, grid_to_tets((n, n, n)), s, name="grid10m")


CASES = {
    "bluntfin": lambda quick: bluntfin(),
    "bluntfin500k": lambda quick: bluntfin((30, 24, 24) if quick else (55, 44, 44)),
    "grid10m": lambda quick: grid10m(20 if quick else 126),
}


def _renderer(name, vol, tf, size, iso):
    """(render(camera) -> (image, timings ms), release) for one of our renderers."""
    from core.render.hapt import HaptRenderer
    from core.render.ptint import PtintRenderer

    if name in ("hapt", "hapt_ssbo"):
        r = HaptRenderer(vol, fetch="ssbo" if name == "hapt_ssbo" else "attributes",
                         max_image_pixels=max(1 << 20, size * size))
        return (lambda cam: r.render(cam, tf)), r
    r = PtintRenderer(vol)
    if name == "ptint":
        return (lambda cam: r.render(cam, tf, variant="ptint")), r
    return (lambda cam: r.render(cam, tf, variant="iptint", iso=iso, iso_units="normalized")), r


def measure(case, vol, size, name, frames, deadline, tf):
    from core.volume.camera import Camera

    warm = Camera.orbit(12.0, 20.0, size=size)
    cams = [Camera.orbit(30.0 + 36.0 * k, 20.0, size=size) for k in range(frames)]
    row = {"bench": "gpu_figures", "case": case, "tetrahedra": vol.n_tets, "size": size, "renderer": name}
    iso = list(zip(ISO_FRACTIONS, ISO_COLOURS))
    release = None
    try:
        if name == "vtk_pt":
            from vtk_scene import VtkProcess

            proc = VtkProcess(vol, tf, "pt", (size, size))
            row.update({"vtk_version": proc.version, "gl_renderer": proc.gl_renderer})
            render = lambda cam: (None, proc.frame(cam)[0])  # noqa: E731
            release = proc.close
        else:
            render, r = _renderer(name, vol, tf, size, iso)
            release = r.release
        t0 = time.perf_counter()
        render(warm)
        warm_s = time.perf_counter() - t0
        row["warmup_s"] = round(warm_s, 2)
        if time.perf_counter() + warm_s * frames > deadline:
            row["skipped"] = f"{frames} frames of ~{warm_s:.1f} s do not fit the time left"
            return row
        ts = []
        for cam in cams:
            c0 = time.process_time()
            _, t = render(cam)
            t["cpu_ms"] = (time.process_time() - c0) * 1e3 if name != "vtk_pt" else t["cpu_ms"]
            ts.append(t)
        for k in ts[0]:
            if k.endswith("_ms"):
                row[k] = round(float(np.median([t[k] for t in ts])), 2)
        row["frames"] = len(ts)
        row["mtets_per_s"] = round(vol.n_tets / row["frame_ms"] / 1e3, 3)
        for k in ("chunks", "gpu_bytes"):
            if k in ts[0]:
                row[k] = ts[0][k]
    except Exception as exc:  # one failing renderer must not cost the other figures
        row["error"] = f"{type(exc).__name__}: {exc}"[:500]
    finally:
        if release is not None:
            release()
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="bluntfin,bluntfin500k,grid10m")
    ap.add_argument("--sizes", default="512,2048")
    ap.add_argument("--renderers", default="hapt,vtk_pt,hapt_ssbo,ptint,iptint")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--budget-s", type=float, default=240.0)
    ap.add_argument("--quick", action="store_true", help="small meshes and images (a check that it runs)")
    ap.add_argument("--allow-software", action="store_true", help="run on llvmpipe too")
    args = ap.parse_args(argv)
    deadline = time.perf_counter() + args.budget_s

    from core.gpu import capabilities
    from core.volume.transfer_function import TransferFunction

    caps = capabilities()
    load = LoadMonitor()
    head = {"bench": "gpu_figures", "gl_renderer": caps.renderer, "gl_version": caps.version_string,
            "backend": caps.backend, "utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}
    software = any(w in caps.renderer.lower() for w in ("llvmpipe", "softpipe", "swrast"))
    if software and not (args.quick or args.allow_software):
        print(json.dumps({**head, "error": "software renderer: run on a GPU machine (or --quick)"}))
        return 2
    print(json.dumps(head), flush=True)
    tf = TransferFunction.preset("hapt")
    sizes = [int(s) for s in args.sizes.split(",")]
    if args.quick:
        sizes = [64, 128]
    for case in args.cases.split(","):
        t0 = time.perf_counter()
        vol = CASES[case](args.quick).normalized()
        build_s = time.perf_counter() - t0
        for size in sizes:
            for name in args.renderers.split(","):
                frames = 2 if args.quick or case == "grid10m" else args.frames
                row = measure(case, vol, size, name, frames, deadline, tf)
                row["mesh_build_s"] = round(build_s, 1)
                load.sample()
                print(json.dumps(row), flush=True)
    print(json.dumps({**head, "done": True, **load.summary()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
