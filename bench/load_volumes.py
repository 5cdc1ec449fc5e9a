"""Reader speed: seconds to load each sample volume as tetrahedra (median of N runs), with VTK's
own readers (+ vtkDataSetTriangleFilter) as the peer, the two alternated run by run so that
load from other jobs hits both. Prints one JSON line (with the load average over the run).

    python bench/load_volumes.py [--runs 3]
"""
from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DATA = ROOT / "sample_data"
sys.path.insert(0, str(ROOT / "bench"))
from bench_common import LoadMonitor  # noqa: E402

CASES = {
    "spx": ("spx.vtk", {}),
    "hexa": ("hexa.vtk", {}),
    "bluntfin": ("bluntfinxyz.bin", {"field": "density"}),
    "neghip": ("neghip.nhdr", {}),
}


def alternate(fns, runs):
    """Median seconds of each callable over ``runs`` rounds (each round calls each once, in
    turn), and the last result of each."""
    times = [[] for _ in fns]
    outs = [None] * len(fns)
    for _ in range(runs):
        for i, fn in enumerate(fns):
            t = time.perf_counter()
            outs[i] = fn()
            times[i].append(time.perf_counter() - t)
    return [statistics.median(ts) for ts in times], outs


def vtk_peer(name):
    try:
        import vtk
    except ImportError:
        return None
    if name == "bluntfin":
        def run():
            r = vtk.vtkMultiBlockPLOT3DReader()
            r.SetXYZFileName(str(DATA / "bluntfinxyz.bin"))
            r.SetQFileName(str(DATA / "bluntfinq.bin"))
            t = vtk.vtkDataSetTriangleFilter()
            r.Update()
            t.SetInputData(r.GetOutput().GetBlock(0))
            t.Update()
            return t.GetOutput().GetNumberOfCells()
    elif name in ("spx", "hexa"):
        def run():
            r = vtk.vtkUnstructuredGridReader()
            r.SetFileName(str(DATA / CASES[name][0]))
            t = vtk.vtkDataSetTriangleFilter()
            t.SetInputConnection(r.GetOutputPort())
            t.Update()
            return t.GetOutput().GetNumberOfCells()
    else:
        def run():
            r = vtk.vtkNrrdReader()
            r.SetFileName(str(DATA / "neghip.nhdr"))
            t = vtk.vtkDataSetTriangleFilter()
            t.SetInputConnection(r.GetOutputPort())
            t.Update()
            return t.GetOutput().GetNumberOfCells()
    return run


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args(argv)
    from core.volume.io import load_tet_volume

    load = LoadMonitor()
    out = {"bench": "load_volumes", "runs": args.runs, "machine": platform.machine(),
           "python": platform.python_version(), "utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
           "results": {}}
    for name, (fname, opts) in CASES.items():
        peer = vtk_peer(name)

        def ours(fname=fname, opts=opts):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return load_tet_volume(DATA / fname, **opts)

        (t, *tv), (vol, *ncells) = alternate([ours] + ([peer] if peer else []), args.runs)
        row = {"seconds": round(t, 4), "tetrahedra": vol.n_tets, "vertices": vol.n_vertices}
        if peer is not None:
            row.update({"vtk_read_and_tetrahedralize_seconds": round(tv[0], 4), "vtk_tetrahedra": ncells[0],
                        "ratio_vs_vtk": round(t / tv[0], 2) if tv[0] else None})
        out["results"][name] = row
        load.sample()
    out.update(load.summary())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
