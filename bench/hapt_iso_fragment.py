"""HAPT 'dvr+iso' fragment stage, before and after, in one run (thesis 3.4 "Iso-surfaces
Rendering"; docs/benchmarks.md, "HAPT").

Before: the HAPT shaders (``gpu_shaders/hapt*``) as committed at ``--baseline-rev`` (read with
``git show``, the rest of ``gpu_shaders/`` as in the working tree), loaded into a second
HaptRenderer through ``load_program(directory=...)``. After: the working tree's shaders. Both
renderers live in one process on one context and are interleaved view by view (round after
round), so load from other jobs hits both alike. Also plain 'dvr' (psi, a third HaptRenderer) as
the floor that the split integral is measured against, and IPTINT's DVR + ISO
(``core.render.ptint``, variant 'iptint', the same iso-values: the fragment stage this rewrite
follows; gradient-lit, so its image differs) for the speed relation.

Setup: blunt fin (density) normalised into [-1, 1], scalars to [0, 1], 512 x 512 orthographic
(half-height sqrt 3), elevation 20, azimuth 30 + 36 k, HAPT default TF, centroid sort, two
iso-values at 0.3 and 0.6 of the scalar range with colours (1, .85, .4, .8) and (.3, .6, 1, .5)
(the same as bench/ptint_table.py). Medians of frame_ms, draw_ms and the process CPU time per
frame (all threads, llvmpipe's too) after one warm-up frame per renderer; the largest absolute
difference between the before and after images of each view (they must agree to rounding).

    python bench/hapt_iso_fragment.py [--baseline-rev REV] [--size 512] [--frames 5] [--rounds 2]

Prints one JSON line.
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

sys.path.insert(0, str(ROOT / "bench"))
from bench_common import data_file  # noqa: E402
ISO_FRACTIONS = (0.3, 0.6)
ISO_COLOURS = ((1.0, 0.85, 0.4, 0.8), (0.3, 0.6, 1.0, 0.5))


def baseline_shaders(rev: str, into: Path) -> list[str]:
    """The working tree's gpu_shaders/ with every hapt* file replaced by its version at ``rev``."""
    shutil.copytree(ROOT / "gpu_shaders", into, dirs_exist_ok=True)
    listed = subprocess.run(["git", "-C", str(ROOT), "ls-tree", "--name-only", rev, "gpu_shaders/"],
                            check=True, capture_output=True, text=True).stdout.split()
    names = [Path(p).name for p in listed if Path(p).name.startswith("hapt")]
    if not names:
        raise SystemExit(f"bench/hapt_iso_fragment.py: no gpu_shaders/hapt* at revision {rev!r}")
    for name in names:
        text = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:gpu_shaders/{name}"],
                              check=True, capture_output=True, text=True).stdout
        (into / name).write_text(text)
    return names


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-rev", default="HEAD", help="git revision of the 'before' shaders")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args(argv)

    import core.render.hapt as hapt
    from core.render.ptint import PtintRenderer
    from core.gpu import gl_info
    from core.volume.camera import Camera
    from core.volume.io import load_tet_volume
    from core.volume.transfer_function import TransferFunction

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vol = load_tet_volume(str(data_file("bluntfinxyz.bin")), q=str(data_file("bluntfinq.bin")),
                              field="density").normalized()
    lo, hi = vol.scalar_range
    iso = [(lo + f * (hi - lo), c) for f, c in zip(ISO_FRACTIONS, ISO_COLOURS)]
    tf = TransferFunction.preset("hapt")
    cams = [Camera.orbit(30.0 + 36.0 * k, 20.0, size=args.size) for k in range(args.frames)]
    warm = Camera.orbit(12.0, 20.0, size=args.size)
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", args.baseline_rev], check=True,
                         capture_output=True, text=True).stdout.strip()
    out = {"bench": "hapt_iso_fragment", "dataset": "bluntfinxyz.bin", "tetrahedra": vol.n_tets,
           "size": args.size, "frames": args.frames, "rounds": args.rounds, "baseline_rev": rev,
           "iso_values_normalized": list(ISO_FRACTIONS),
           "machine": f"{platform.machine()}, {os.cpu_count()} cpus", "load_before": os.getloadavg()[0]}

    with tempfile.TemporaryDirectory() as tmp:
        out["baseline_files"] = baseline_shaders(args.baseline_rev, Path(tmp))
        before = hapt.HaptRenderer(vol)
        after = hapt.HaptRenderer(vol)
        dvr = hapt.HaptRenderer(vol)  # its own renderer: its own sort, like the other two
        plain = functools.partial(hapt.load_program)
        hapt.load_program = functools.partial(plain, directory=Path(tmp))
        try:
            before.render(warm, tf, mode="dvr+iso", iso=iso)  # compiles the 'before' program
        finally:
            hapt.load_program = plain
        after.render(warm, tf, mode="dvr+iso", iso=iso)
        dvr.render(warm, tf, mode="dvr")
    iptint = PtintRenderer(vol)
    iptint_iso = list(zip(ISO_FRACTIONS, ISO_COLOURS))  # normalised units
    iptint.render(warm, tf, variant="iptint", iso=iptint_iso)

    configs = {"before": (before, "dvr+iso"), "after": (after, "dvr+iso"), "dvr_psi": (dvr, "dvr"),
               "iptint_dvr_iso": (iptint, "dvr+iso")}
    samples = {k: [] for k in configs}
    diffs = []
    for _ in range(args.rounds):
        for cam in cams:
            imgs = {}
            for name, (r, mode) in configs.items():
                c0 = time.process_time()
                if r is iptint:
                    img, t = r.render(cam, tf, variant="iptint", iso=iptint_iso)
                else:
                    img, t = r.render(cam, tf, mode=mode, iso=iso if mode != "dvr" else ())
                t["cpu_ms"] = (time.process_time() - c0) * 1e3
                samples[name].append(t)
                imgs[name] = img
            diffs.append(float(np.abs(imgs["before"] - imgs["after"]).max()))
    out["load_after"] = os.getloadavg()[0]
    out["gl_renderer"] = gl_info()["gl_renderer"]
    for name, ts in samples.items():
        out[name] = {k: round(float(np.median([t[k] for t in ts])), 1)
                     for k in ("sort_ms", "draw_ms", "frame_ms", "cpu_ms")}
        out[name]["n"] = len(ts)
    out["speedup_frame"] = round(out["before"]["frame_ms"] / out["after"]["frame_ms"], 2)
    out["speedup_cpu"] = round(out["before"]["cpu_ms"] / out["after"]["cpu_ms"], 2)
    out["after_over_dvr_frame"] = round(out["after"]["frame_ms"] / out["dvr_psi"]["frame_ms"], 2)
    out["before_over_dvr_frame"] = round(out["before"]["frame_ms"] / out["dvr_psi"]["frame_ms"], 2)
    out["iptint_over_after_frame"] = round(out["iptint_dvr_iso"]["frame_ms"] / out["after"]["frame_ms"], 2)
    out["max_abs_diff_before_after"] = max(diffs)
    before.release()
    after.release()
    dvr.release()
    iptint.release()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
