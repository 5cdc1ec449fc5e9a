"""What the benches share: where the data is, and the machine and its load (docs/benchmarks.md).

Data: a file in ``sample_data/`` is used from there (a fresh clone has it); only what is not
there (e.g. the Armadillo) comes from the shared data folder, ``$VOLSAMPLE_SHARED_DATA`` or
``../shared/data`` beside the repository.

Load: the 1-minute load average is sampled during a run (:class:`LoadMonitor`); a run whose load
went above the number of cores is marked ``provisional`` (other jobs took CPU time from the
renderers; the coordinator re-runs such numbers on a quiet machine).

Timing against VTK: :func:`interleaved` is the timed loop every bench against VTK PT shares
(warm-up, then all configurations and VTK view by view), :func:`timed` one frame with its CPU
time, :func:`median_row` the medians of a configuration, :func:`vtk_ratios` its ratios to VTK.
"""
from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_DATA = ROOT / "sample_data"
SHARED_DATA = Path(os.environ.get("VOLSAMPLE_SHARED_DATA") or ROOT.parent / "shared" / "data")


def data_file(name: str, kind: str = "volumes") -> Path:
    """``sample_data/<name>`` if it exists, else ``<shared data>/<kind>/<name>``."""
    for path in (SAMPLE_DATA / name, SHARED_DATA / kind / name):
        if path.is_file():
            return path
    raise SystemExit(f"{name}: not in {SAMPLE_DATA} nor in {SHARED_DATA / kind} "
                     "(set VOLSAMPLE_SHARED_DATA to the shared data folder)")


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


class LoadMonitor:
    """1-minute load averages sampled with :meth:`sample`; :meth:`summary` for the JSON line."""

    def __init__(self):
        self.samples = [os.getloadavg()[0]]

    def sample(self) -> None:
        self.samples.append(os.getloadavg()[0])

    def summary(self) -> dict:
        self.sample()
        s = sorted(self.samples)
        cores = os.cpu_count() or 1
        return {"load_1min": {"min": round(s[0], 2), "median": round(s[len(s) // 2], 2),
                              "max": round(s[-1], 2), "samples": len(s)},
                "cores": cores, "cpu": cpu_model(),
                "provisional": s[-1] > cores}


def timed(render, cam):
    """``render(cam)`` -> ``(image, timings)``, timings with ``cpu_ms`` added: the process's CPU
    time over the call (all its threads, llvmpipe's included)."""
    c0 = time.process_time()
    img, t = render(cam)
    t["cpu_ms"] = (time.process_time() - c0) * 1e3
    return img, t


def median_row(ts: list) -> dict:
    """Medians (ms) of the stage times and CPU time of timing dicts ``ts``, and their count."""
    keys = [k for k in ("sort_ms", "filter_ms", "draw_ms", "render_ms", "finish_ms", "readback_ms",
                        "frame_ms", "cpu_ms") if k in ts[0]]
    row = {k: round(float(np.median([t[k] for t in ts])), 1) for k in keys}
    row["n"] = len(ts)
    return row


def interleaved(renders: dict, cams, warm_cam, vtk_proc=None, *, rounds: int = 1, load=None,
                again=(), vtk_again: bool = False):
    """The timed loop of the benches against VTK (protocol: ``bench/hapt_vs_vtk.py``'s docstring).

    ``renders``: name -> ``render(cam) -> (image, timings)``. One untimed warm-up frame of
    ``warm_cam`` for each and for ``vtk_proc`` (a ``vtk_scene.VtkProcess`` or None); then, per
    round, every view of ``cams``: all of ``renders`` in turn, then VTK, on view k before any
    renders view k + 1, so that other jobs' load falls on all alike. Each view's first frame is
    timed (:func:`timed`); the names in ``again`` render their view a second time right after
    (``NAME_same_view``), and ``vtk_again`` does the same for VTK (``vtk_pt_same_view``).
    ``load`` (a :class:`LoadMonitor`) is sampled after every view.

    Returns ``(samples, per_view, images)``: name -> list of timing dicts (VTK: ``vtk_pt``);
    name -> the per-view frame-rate ratios name / VTK (VTK's frame ms over name's); name -> the
    first view's image (VTK's first and second frames too, as ``vtk_pt`` and ``vtk_pt_same_view``).
    """
    for render in renders.values():  # warm-up: compile, upload; a view of its own
        render(warm_cam)
    if vtk_proc is not None:
        vtk_proc.frame(warm_cam)
    names = list(renders) + [f"{n}_same_view" for n in again]
    if vtk_proc is not None:
        names += ["vtk_pt"] + (["vtk_pt_same_view"] if vtk_again else [])
    samples = {k: [] for k in names}
    per_view = {k: [] for k in renders}
    images = {}
    for rnd in range(rounds):
        for k, cam in enumerate(cams):
            first = rnd == 0 and k == 0
            for name, render in renders.items():
                img, t = timed(render, cam)
                samples[name].append(t)
                if first:
                    images[name] = img
                if name in again:  # the same view again (HAPT reuses its visibility order)
                    samples[f"{name}_same_view"].append(timed(render, cam)[1])
            if vtk_proc is not None:
                t, img = vtk_proc.frame(cam, image=first)
                samples["vtk_pt"].append(t)
                for name in renders:
                    per_view[name].append(t["frame_ms"] / samples[name][-1]["frame_ms"])
                if first:
                    images["vtk_pt"] = img
                if vtk_again:
                    t2, img2 = vtk_proc.frame(cam, image=first)
                    samples["vtk_pt_same_view"].append(t2)
                    if first:
                        images["vtk_pt_same_view"] = img2
            if load is not None:
                load.sample()
    return samples, per_view, images


def vtk_ratios(row: dict, vtk_row: dict, per_view: list) -> dict:
    """The frame-rate ratio of a configuration's median ``row`` over VTK PT's ``vtk_row`` (ratio of
    the medians), the median of its ``per_view`` ratios, the same without either side's readback,
    and VTK's CPU time per frame over the configuration's."""
    return {"ratio_over_vtk": round(vtk_row["frame_ms"] / row["frame_ms"], 3),
            "ratio_per_view_median": round(float(np.median(per_view)), 3),
            "ratio_without_readback": round((vtk_row["frame_ms"] - vtk_row["readback_ms"])
                                            / (row["frame_ms"] - row["readback_ms"]), 3),
            "cpu_ratio_vtk_over": round(vtk_row["cpu_ms"] / row["cpu_ms"], 3)}
