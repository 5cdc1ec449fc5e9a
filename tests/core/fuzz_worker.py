"""Run fuzz cases (``tests/core/fuzz_corpus.py``) in this process: one JSON line per case.

    python tests/core/fuzz_worker.py < cases.jsonl

Environment: ``FUZZ_MEMORY_BYTES`` (address space allowed beyond what the interpreter holds after
its imports, set with ``resource.setrlimit(RLIMIT_AS)``) and ``FUZZ_CASE_SECONDS`` (``alarm`` per
case, default action: the process dies with SIGALRM and the parent counts a hang).

For each case it prints ``{"start": id}`` before and ``{"id", "outcome", ...}`` after, flushed,
so that the parent knows which case a dead worker was running. Each case does what ``info`` and
``render`` do with a volume, without the GPU: load, the grid summary (or the tetrahedra, their
boundary and adjacency), the normalised copy, the visibility order, and for small meshes the
exact MPVONC order and an 8x8 reference image. Outcomes:

* ``loaded``: a valid volume (finite float32 positions and scalars, positive tetrahedra, finite
  normalised copy and pixels);
* ``error``: a :class:`VolumeError` that names one of the case's files and says what is wrong;
* ``unclear``: an error that does not name the file, a bare library message, another exception
  type, or a warning that does not name the file (numpy's overflow warnings included);
* ``invalid``: loaded, but an invariant above is broken;
* ``blowup``: MemoryError (something allocated before checking the sizes).
"""
from __future__ import annotations

import json
import math
import os
import resource
import signal
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from core.volume.camera import Camera  # noqa: E402
from core.volume.io import as_tet_volume, load_volume  # noqa: E402
from core.volume.model import RegularVolume, TetVolume, VolumeError, signed_volumes  # noqa: E402
from core.volume.reference import render_reference  # noqa: E402
from core.volume.transfer_function import TransferFunction  # noqa: E402
from core.volume.visibility import centroid_order, mpvonc_order  # noqa: E402

#: Meshes up to this many tetrahedra also get the exact order and a reference image.
SMALL = 20_000
#: Messages that come from a library, not from a reader that checked its input.
BARE = ("Singular matrix", "need at least one array", "out of bounds for axis", "has no attribute",
        "unsupported operand", "invalid literal", "could not convert", "Traceback", "NoneType",
        "list index", "tuple index", "(ValueError", "(TypeError", "(IndexError", "(KeyError",
        "(AttributeError", "(ReadError", "(OverflowError", "(ZeroDivisionError", "cannot reshape",
        "broadcast", "buffer is smaller", "Unable to allocate")


def _vm_bytes() -> int:
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return 0


def clear_message(msg: str, files) -> bool:
    """Names one of ``files`` and gives a cause (a few words after the name), no bare library text."""
    named = [f for f in files if f in msg]
    if not named:
        return False
    cause = msg.split(max(named, key=len), 1)[1]
    return len(cause.split()) >= 3 and not any(b in msg for b in BARE)


def _check(cond, what, problems):
    if not cond:
        problems.append(what)


def _tets(tv: TetVolume, problems, small: bool) -> None:
    _check(tv.n_tets > 0 and tv.tets.min() >= 0 and tv.tets.max() < tv.n_vertices, "tet indices", problems)
    _check(np.all(np.isfinite(tv.positions)) and np.all(np.isfinite(tv.scalars)), "finite arrays", problems)
    _check(np.all(signed_volumes(tv.positions, tv.tets) > 0), "positive tetrahedra", problems)
    len(tv.boundary_faces), tv.face_adjacency
    n = tv.normalized()
    _check(np.all(np.isfinite(n.positions)) and np.abs(n.positions).max() <= 1.0 + 1e-5, "normalised positions", problems)
    _check(np.all(np.isfinite(n.normalized_scalars)), "normalised scalars", problems)
    cam = Camera.orbit(30.0, 20.0, size=8)
    order = centroid_order(n, cam)
    _check(len(order) == n.n_tets, "centroid order", problems)
    json.dumps(tv.info())
    if small:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # cycles are reported by MPVONC as warnings
            mpvonc_order(n, cam)
        img = render_reference(n, cam, TransferFunction.preset("hapt"))
        _check(np.all(np.isfinite(img)), "finite reference pixels", problems)


def downstream(vol, path: str) -> dict:
    problems: list[str] = []
    if isinstance(vol, RegularVolume):
        d = vol.info()
        json.dumps(d)
        verts, quads = vol.boundary_surface()
        _check(np.all(np.isfinite(verts)) and quads.shape == (6, 4), "box", problems)
        g = vol.normalized()
        _check(np.all(np.isfinite(g.normalized_scalars)), "normalised scalars", problems)
        _check(np.all(np.isfinite(g.bbox)) and np.abs(g.bbox).max() <= 1.0 + 1e-5, "normalised box", problems)
        if vol.n_tets <= 10 * SMALL:
            _tets(vol.to_tets(), problems, vol.n_tets <= SMALL)
        return {"kind": "regular", "dims": list(vol.dims), "problems": problems}
    tv = as_tet_volume(vol, source=path)
    _tets(tv, problems, tv.n_tets <= SMALL)
    return {"kind": type(vol).__name__, "tets": tv.n_tets, "problems": problems}


def run_case(case: dict) -> dict:
    files = list(case["files"].values())
    t0 = time.perf_counter()
    out = {"id": case["id"]}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            vol = load_volume(case["load"], **case["options"])
            summary = downstream(vol, case["load"])
            out.update(summary)
            out["outcome"] = "invalid" if summary["problems"] else "loaded"
        except VolumeError as exc:
            out["message"] = str(exc)
            out["outcome"] = "error" if clear_message(str(exc), files) else "unclear"
        except MemoryError as exc:
            out["message"] = f"MemoryError: {exc}"
            out["outcome"] = "blowup"
        except Exception as exc:  # a reader that did not check its input
            out["message"] = f"{type(exc).__name__}: {exc}"
            out["outcome"] = "unclear"
    bad_warnings = [str(w.message) for w in caught if not any(f in str(w.message) for f in files)
                    and not str(w.message).startswith("reference renderer")]
    out["warnings"] = [str(w.message)[:300] for w in caught][:5]
    if bad_warnings and out["outcome"] in ("loaded", "error"):
        out["outcome"] = "unclear"
        out["message"] = "warning without the file: " + bad_warnings[0][:300]
    out["seconds"] = round(time.perf_counter() - t0, 3)
    out["peak_rss_kb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return out


def serve(run, *, memory_default: int, seconds_default: float) -> None:
    """The worker loop (also the Blender worker's): limit the address space to what the process
    holds now plus ``FUZZ_MEMORY_BYTES``, then for each JSON case on stdin print ``{"start": id}``,
    run it under an alarm of ``FUZZ_CASE_SECONDS`` (default action: the process dies with SIGALRM),
    print its result."""
    budget = int(os.environ.get("FUZZ_MEMORY_BYTES", str(memory_default)))
    per_case = float(os.environ.get("FUZZ_CASE_SECONDS", str(seconds_default)))
    vm = _vm_bytes()
    if vm:
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        limit = vm + budget if hard == resource.RLIM_INFINITY else min(vm + budget, hard)
        resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    for line in sys.stdin:
        if not line.strip():
            continue
        case = json.loads(line)
        print(json.dumps({"start": case["id"]}), flush=True)
        signal.alarm(max(1, math.ceil(per_case)))
        result = run(case)
        signal.alarm(0)
        print(json.dumps(result), flush=True)


def main() -> int:
    serve(run_case, memory_default=768 << 20, seconds_default=20)
    return 0


if __name__ == "__main__":
    sys.exit(main())
