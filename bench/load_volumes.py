"""Reader speed: seconds to load each sample volume as tetrahedra (median of N runs), with VTK's
own readers as the peer where one exists. Prints one JSON line.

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

CASES = {
    "spx": ("spx.vtk", {}),
    "hexa": ("hexa.vtk", {}),
    "bluntfin": ("bluntfinxyz.bin", {"field": "density"}),
    "neghip": ("neghip.nhdr", {}),
}


def median_time(fn, runs):
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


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

    out = {"bench": "load_volumes", "runs": args.runs, "machine": platform.machine(),
           "python": platform.python_version(), "results": {}}
    for name, (fname, opts) in CASES.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t, vol = median_time(lambda: load_tet_volume(DATA / fname, **opts), args.runs)
        row = {"seconds": round(t, 4), "tetrahedra": vol.n_tets, "vertices": vol.n_vertices}
        peer = vtk_peer(name)
        if peer is not None:
            tv, ncells = median_time(peer, args.runs)
            row.update({"vtk_read_and_tetrahedralize_seconds": round(tv, 4), "vtk_tetrahedra": ncells,
                        "ratio_vs_vtk": round(t / tv, 2) if tv else None})
        out["results"][name] = row
    print(json.dumps(out))


if __name__ == "__main__":
    main()
