"""HAPT streaming (thesis 3.4: "consumes almost no GPU memory since the tetrahedra are streamed"):
a synthetic regular grid split 5 tetrahedra per cell (default 126^3 cells = 10,001,880 tets),
rendered at 512 x 512 through one fixed streaming buffer inside a GPU budget (default 256 MiB).
Reports the GPU bytes HAPT allocated (buffers, textures, target), chunks per frame, the
geometry bytes the mesh would need resident, and per-frame timings for both vertex-fetch paths.

    python bench/hapt_stream.py [--cells 126] [--budget-mb 256] [--frames 2]

Prints one JSON line.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=126)
    ap.add_argument("--budget-mb", type=float, default=256.0)
    ap.add_argument("--frames", type=int, default=2)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--fetch", default="attributes,ssbo")
    args = ap.parse_args(argv)

    from core.gpu import gl_info
    from core.render.hapt import HaptRenderer
    from core.volume.camera import Camera
    from core.volume.model import TetVolume
    from core.volume.tetrahedralize import grid_to_tets
    from core.volume.transfer_function import TransferFunction

    n = args.cells + 1
    t0 = time.perf_counter()
    ax = np.linspace(-1.0, 1.0, n, dtype=np.float32)
    z, y, x = np.meshgrid(ax, ax, ax, indexing="ij")
    pos = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    r = np.sqrt((pos.astype(np.float64) ** 2).sum(1))
    s = (np.cos(6.0 * r) * np.exp(-r)).astype(np.float32)
    vol = TetVolume.from_arrays(pos, grid_to_tets((n, n, n)), s)
    build_s = time.perf_counter() - t0
    tf = TransferFunction.preset("hapt")
    budget = int(args.budget_mb * (1 << 20))
    out = {"bench": "hapt_stream", "tetrahedra": vol.n_tets, "vertices": vol.n_vertices,
           "size": args.size, "budget_bytes": budget, "build_s": round(build_s, 1),
           "resident_geometry_bytes_attributes": vol.n_tets * 64,
           "gl_renderer": gl_info()["gl_renderer"]}
    for fetch in args.fetch.split(","):
        rr = HaptRenderer(vol, fetch=fetch, budget_bytes=budget)
        ts = []
        for k in range(args.frames):
            cam = Camera.orbit(30.0 + 36.0 * k, 20.0, size=args.size)
            img, t = rr.render(cam, tf)
            ts.append(t)
        out[fetch] = {
            "gpu_bytes": rr.gpu_bytes, "within_budget": rr.gpu_bytes <= budget,
            "chunk_cells": rr.chunk_cells, "chunks": ts[-1]["chunks"],
            "frame_ms_last": round(ts[-1]["frame_ms"], 1), "sort_ms_last": round(ts[-1]["sort_ms"], 1),
            "draw_ms_last": round(ts[-1]["draw_ms"], 1),
            "mtets_per_s": round(vol.n_tets / ts[-1]["frame_ms"] / 1e3, 3),
            "coverage": float(np.mean(img[..., 3] > 0)),
        }
        rr.release()
        del rr
    print(json.dumps(out))


if __name__ == "__main__":
    main()
