"""PT / PTINT / IPTINT in the shape of thesis Table 5.8, with HAPT on the same data in one run
(thesis 3.3, 3.4, 5.1; docs/benchmarks.md "PTINT / IPTINT").

Datasets: blunt fin (PLOT3D density, 5 tets per hexahedron), SPX (spx.vtk) and neghip (66^3 uint8
grid, 5 tets per cell), normalised into [-1, 1], scalars to [0, 1]. View: 512 x 512 orthographic
(half-height sqrt 3), elevation 20, azimuth 30 + 36 k for k < frames (the volume "constantly
rotating" of the thesis), HAPT's default transfer function, unit distance 0.5. Per frame
medians after one warm-up frame, everything per frame included (step 1, readback, sort, arrays,
draw, image readback; HAPT: sort + draw). Columns:

* Basic = 'pt' (PT averaging), +INT = 'ptint' (partial pre-integration), +ISO = 'iptint'
  (partial pre-integration + two gradient-lit iso-surfaces per fragment); all with the full
  centroid sort; "+INT slices" = 'ptint' with the thesis's bucket sort into 256 slices.
* HAPT: average, psi and 'dvr+iso' (the same two iso-surfaces, flat-shaded, split integral).
* Iso-values: 0.3 and 0.6 of the normalised scalar range (a rule, not tuned per dataset),
  colours (1, .85, .4, .8) and (.3, .6, 1, .5), head light.
* The columns are interleaved frame by frame (every column renders view k before any renders
  view k + 1), so load from other processes on the shared machine spreads over all of them.
* PSNR (dB, RGB over black, peak 1) of the first view against ``core.volume.reference`` (exact)
  over its footprint, for the DVR images (the reference has no iso-surfaces).
* GPU bytes per tetrahedron held by each renderer for the mesh (output image and the TF / psi
  tables left out).

    python bench/ptint_table.py [--size 512] [--frames 5] [--datasets blunt,spx,neghip]
                                [--picture docs/images/hapt_vs_iptint_iso.png]

Prints one JSON line; ``--picture`` also writes the side-by-side of HAPT's flat-shaded iso-surfaces
and IPTINT's gradient-lit ones (iso-surfaces alone, rows = datasets).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_common import data_file  # noqa: E402
ISO_FRACTIONS = (0.3, 0.6)
ISO_COLOURS = ((1.0, 0.85, 0.4, 0.8), (0.3, 0.6, 1.0, 0.5))


def load(name):
    from core.volume.io import load_tet_volume

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if name == "blunt":
            vol = load_tet_volume(str(data_file("bluntfinxyz.bin")), q=str(data_file("bluntfinq.bin")), field="density")
        elif name == "spx":
            vol = load_tet_volume(str(data_file("spx.vtk")))
        elif name == "neghip":
            vol = load_tet_volume(str(data_file("neghip.nhdr")))
        else:
            raise SystemExit(f"unknown dataset {name!r}")
    return vol.normalized()


def psnr(img, ref, mask):
    mse = float(np.mean((img[..., :3].astype(np.float64) - ref[..., :3])[mask] ** 2))
    return float("inf") if mse == 0 else round(10.0 * np.log10(1.0 / mse), 2)


def timed(columns: dict, cams) -> tuple[dict, dict]:
    """``columns``: name -> render(camera) -> (image, timings). One warm-up frame each, then the
    views in turn, every column per view (interleaved). Returns per-column medians and the first
    view's images."""
    for render in columns.values():
        render(cams[0])  # warm-up: shader compilation, first uploads
    ts = {name: [] for name in columns}
    first = {}
    for k, cam in enumerate(cams):
        for name, render in columns.items():
            img, t = render(cam)
            ts[name].append(t)
            if k == 0:
                first[name] = img
    out = {}
    for name, tl in ts.items():
        frame = float(np.median([t["frame_ms"] for t in tl]))
        out[name] = {"frame_ms": round(frame, 1), "fps": round(1e3 / frame, 3),
                     "parts_ms": {k: round(float(np.median([t[k] for t in tl])), 1)
                                  for k in tl[0] if k.endswith("_ms")}}
    return out, first


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--datasets", default="blunt,spx,neghip")
    ap.add_argument("--picture", default=None, help="PNG: HAPT flat iso | IPTINT gradient-lit iso")
    ap.add_argument("--no-reference", action="store_true")
    ap.add_argument("--picture-only", action="store_true", help="only the --picture, no timings")
    args = ap.parse_args(argv)

    from core.gpu import gl_info
    from core.render.hapt import HaptRenderer
    from core.render.ptint import PtintRenderer
    from core.volume.camera import Camera
    from core.volume.transfer_function import TransferFunction

    tf = TransferFunction.preset("hapt")
    cams = [Camera.orbit(30.0 + 36.0 * k, 20.0, size=args.size) for k in range(args.frames)]
    out = {"bench": "ptint_table", "size": args.size, "frames": args.frames,
           "gl_renderer": gl_info()["gl_renderer"], "datasets": {}}
    rows = []
    for name in args.datasets.split(","):
        vol = load(name)
        lo, hi = vol.scalar_range
        iso01 = list(ISO_FRACTIONS)
        iso = list(zip(iso01, ISO_COLOURS))
        iso_data = [(lo + v * (hi - lo), c) for v, c in iso]
        d = {"vertices": vol.n_vertices, "tetrahedra": vol.n_tets, "iso_values_normalized": iso01}
        r = PtintRenderer(vol)
        h = HaptRenderer(vol)
        columns = {
            "basic": lambda c: r.render(c, tf, variant="pt"),
            "int": lambda c: r.render(c, tf, variant="ptint"),
            "int_slices": lambda c: r.render(c, tf, variant="ptint", sort="slices"),
            "iso": lambda c: r.render(c, tf, variant="iptint", iso_units="normalized", iso=iso),
            "hapt_average": lambda c: h.render(c, tf, integration="average"),
            "hapt_psi": lambda c: h.render(c, tf),
            "hapt_iso": lambda c: h.render(c, tf, mode="dvr+iso", iso=iso_data),
        }
        if args.picture_only:
            rows.append([h.render(cams[0], tf, mode="iso", iso=iso_data)[0],
                         r.render(cams[0], tf, variant="iptint", iso_units="normalized", iso=iso, iso_only=True)[0]])
            r.release()
            h.release()
            continue
        stats, images = timed(columns, cams)
        d.update(stats)
        r2 = PtintRenderer(vol)  # a fresh one: PTINT's resources alone, then IPTINT's
        r2.render(cams[0], tf, variant="ptint")
        d["gpu_bytes_per_tet_ptint"] = round(r2.bytes_per_tet(), 1)
        r2.render(cams[0], tf, variant="iptint", iso_units="normalized", iso=iso)
        d["gpu_bytes_per_tet_iptint"] = round(r2.bytes_per_tet(), 1)
        r2.release()
        fixed = 4 * 512 * 512 + 256 * 16 + 16 * args.size * args.size  # psi, TF, output image
        d["gpu_bytes_per_tet_hapt"] = round((h.gpu_bytes - fixed) / vol.n_tets, 1)
        if args.picture:
            rows.append([h.render(cams[0], tf, mode="iso", iso=iso_data)[0],
                         r.render(cams[0], tf, variant="iptint", iso_units="normalized", iso=iso, iso_only=True)[0]])
        r.release()
        h.release()
        for col in ("basic", "int", "int_slices", "iso", "hapt_average", "hapt_psi", "hapt_iso"):
            d[col]["mtets_per_s"] = round(vol.n_tets / d[col]["frame_ms"] / 1e3, 3)
        if not args.no_reference:
            from core.volume.reference import render_reference

            t0 = time.perf_counter()
            ref = render_reference(vol, cams[0], tf)
            d["reference_s"] = round(time.perf_counter() - t0, 1)
            mask = ref[..., 3] > 0
            for col in ("basic", "int", "int_slices", "hapt_average", "hapt_psi"):
                d[col]["psnr_db"] = psnr(images[col], ref, mask)
        out["datasets"][name] = d
        print(json.dumps({name: d}), file=sys.stderr, flush=True)
    if args.picture:
        from PIL import Image

        strips = []
        for row in rows:  # crop each row to the rows/columns either image covers (+ a margin)
            cov = np.zeros(row[0].shape[:2], dtype=bool)
            for im in row:
                cov |= im[..., 3] > 1e-3
            ys, xs = np.nonzero(cov) if cov.any() else (np.array([0, cov.shape[0] - 1]), np.array([0, cov.shape[1] - 1]))
            y0, y1 = max(ys.min() - 8, 0), min(ys.max() + 9, cov.shape[0])
            x0, x1 = max(xs.min() - 8, 0), min(xs.max() + 9, cov.shape[1])
            strips.append([im[y0:y1, x0:x1][::-1] for im in row])
        width = max(sum(im.shape[1] for im in row) for row in strips)
        grid = np.concatenate([np.pad(np.concatenate(row, axis=1),
                                      ((0, 0), (0, width - sum(im.shape[1] for im in row)), (0, 0)))
                               for row in strips], axis=0)
        rgb = np.round(np.clip(grid[..., :3], 0, 1) * 255).astype(np.uint8)  # over black
        Path(args.picture).parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(rgb, "RGB").save(args.picture)
        out["picture"] = args.picture
    print(json.dumps(out))


if __name__ == "__main__":
    main()
