"""What the benches share: where the data is, and the machine and its load (docs/benchmarks.md).

Data: a file in ``sample_data/`` is used from there (a fresh clone has it); only what is not
there (e.g. the Armadillo) comes from the shared data folder, ``$VOLSAMPLE_SHARED_DATA`` or
``../shared/data`` beside the repository.

Load: the 1-minute load average is sampled during a run (:class:`LoadMonitor`); a run whose load
went above the number of cores is marked ``provisional`` (other jobs took CPU time from the
renderers; the coordinator re-runs such numbers on a quiet machine).
"""
from __future__ import annotations

import os
import platform
from pathlib import Path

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
