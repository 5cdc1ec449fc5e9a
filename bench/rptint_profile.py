"""Where RPTINT's frame goes on llvmpipe (docs/benchmarks.md, "RPTINT"): measurements only.

neghip (sample_data/neghip.nhdr), HAPT's default TF, orthographic views azimuth 30 + 36 k,
elevation 20, interleaved view by view, CPU time of the process per frame (llvmpipe's threads
included; wall time beside it):

* ``brick_512`` -- RPTINT's default DVR path (brick casting, core/render/rptint_cast.py);
* ``full_512`` / ``full_64`` -- the cell path (one triangle per cell) at 512^2 and 64^2: the
  same geometry, 64x fewer pixels;
* ``floor_512`` -- the cell path's triangles through a fragment stage that does no shading
  (``FRAGMENT_FLOOR``): rasterisation and blending without the ray integral;
* ``fragments`` -- fragments blended per frame (GL_SAMPLES_PASSED), RPTINT and HAPT on the grid
  tetrahedralized (the same mesh: they should agree), and the triangles per cell of the basis fans.

    python bench/rptint_profile.py [--frames 3]

Prints one JSON line.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

from bench_common import LoadMonitor, data_file  # noqa: E402
from hapt_profile import fragments_per_frame  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3)
    args = ap.parse_args(argv)

    from core.render.hapt import HaptRenderer
    from core.render.rptint import RptintRenderer
    from core.volume.camera import Camera
    from core.volume.io import load_volume
    from core.volume.transfer_function import TransferFunction

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        grid = load_volume(data_file("neghip.nhdr")).normalized()
    tf = TransferFunction.preset("hapt")
    load = LoadMonitor()
    brick, full, floor = RptintRenderer(grid), RptintRenderer(grid), RptintRenderer(grid)
    full.ortho_dvr = floor.ortho_dvr = "cell"
    floor.extra_defines = {"FRAGMENT_FLOOR": 1}
    variants = {"brick_512": (brick, 512), "full_512": (full, 512), "floor_512": (floor, 512), "full_64": (full, 64)}
    for r, size in variants.values():
        r.render(Camera.orbit(12, 20, size=size), tf)
    samples = {k: [] for k in variants}
    for k in range(args.frames):
        for name, (r, size) in variants.items():
            c0, t0 = time.process_time(), time.perf_counter()
            r.render(Camera.orbit(30 + 36 * k, 20, size=size), tf)
            samples[name].append(((time.process_time() - c0) * 1e3, (time.perf_counter() - t0) * 1e3))
        load.sample()
    out = {"bench": "rptint_profile", "dataset": "neghip", "cells": grid.n_cells, "tets": grid.n_tets,
           "frames": args.frames}
    for name, ts in samples.items():
        out[name] = {"cpu_ms": round(float(np.median([c for c, _ in ts])), 1),
                     "wall_ms": round(float(np.median([w for _, w in ts])), 1)}
    cam = Camera.orbit(30, 20, size=512)
    hapt = HaptRenderer(grid.to_tets())
    out["fragments"] = {"rptint": fragments_per_frame(full, cam, tf), "hapt": fragments_per_frame(hapt, cam, tf)}
    out["triangles_per_cell"] = full.render(cam, tf)[1]["triangles_per_cell"]
    f, g, s = out["full_512"]["cpu_ms"], out["floor_512"]["cpu_ms"], out["full_64"]["cpu_ms"]
    out["split_cpu_ms"] = {"geometry (64^2 frame)": s, "raster + blend (floor - 64^2)": round(g - s, 1),
                           "shading (full - floor)": round(f - g, 1)}
    for r in (brick, full, floor, hapt):
        r.release()
    out.update(load.summary())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
