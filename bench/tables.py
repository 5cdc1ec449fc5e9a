"""The Markdown rows of docs/benchmarks.md's VTK tables from the JSON lines in out/bench/
(``make bench-vtk`` writes them, then runs this), so a re-run on a quiet machine is pasted, not
retyped. Each table gets the run's time, load average (min / median / max of the 1-minute load
during the run) and the word *provisional* when the load went above the core count.

    python bench/tables.py [out/bench]
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

HAPT_ROWS = (
    ("hapt", "**HAPT psi** (default: resident cells, index buffer)"),
    ("hapt_same_view", "HAPT psi, same view again (visibility order reused)"),
    ("hapt_average", "HAPT PT-averaging"),
    ("hapt_streamed", "HAPT psi, records streamed per frame"),
    ("hapt_ssbo", "HAPT psi, `fetch='ssbo'` (resident)"),
    ("null", "null pass (same points and vertex stage, nothing emitted)"),
    ("emit_floor", "emission floor (unclassified 4-triangle strip per cell)"),
    ("fragment_floor", "fragment floor (HAPT's triangles, no shading)"),
    ("vtk_pt", "**VTK PT** (`SetMultiSamples(0)`), the view's first frame"),
    ("vtk_pt_same_view", "VTK PT, same view again"),
)


def _load(run: dict) -> str:
    load = run.get("load_1min", {})
    text = f"{run.get('utc', '?')} UTC, load {load.get('min', '?')} / {load.get('median', '?')} / {load.get('max', '?')}"
    return text + (" -- **provisional** (load above the core count)" if run.get("provisional") else "")


def _cell(row: dict, key: str) -> str:
    return "" if key not in row else f"{row[key]:g}"


def hapt_vs_vtk(run: dict) -> list[str]:
    lines = [f"#### {run['dataset']} ({run['tetrahedra']:,} tets), {run['size']}^2, "
             f"{run['frames']} views x {run['rounds']} rounds ({_load(run)})", "",
             "| configuration | frame ms | sort ms | draw ms (VTK: Render) | readback ms | CPU ms / frame |",
             "|---|---|---|---|---|---|"]
    for key, label in HAPT_ROWS:
        row = run.get(key)
        if row:
            draw = row.get("draw_ms", row.get("render_ms"))
            lines.append(f"| {label} | {row['frame_ms']:g} | {_cell(row, 'sort_ms')} | {draw:g} | "
                         f"{_cell(row, 'readback_ms')} | {row['cpu_ms']:g} |")
    if "frame_rate_ratio_hapt_over_vtk" in run:
        lines += ["", f"HAPT / VTK PT frame rate: **{run['frame_rate_ratio_hapt_over_vtk']:g}x** "
                      f"(ratio of medians; median of the per-view ratios "
                      f"{run['frame_rate_ratio_per_view_median']:g}x; without either side's readback "
                      f"{run['frame_rate_ratio_without_readback']:g}x); CPU time VTK / HAPT "
                      f"{run['cpu_ratio_vtk_over_hapt']:g}x; {run['mtets_per_s']:g} M tets/s; "
                      f"draw / null {run['draw_over_null']:g}."]
    psnr = run.get("psnr_db")
    if psnr:
        lines += ["", "PSNR vs the exact reference (footprint / all pixels, dB): " + ", ".join(
            f"{k} {v['footprint']:g} / {v['all']:g}" for k, v in psnr.items())]
    return lines


def reference_vs_vtk(run: dict) -> list[str]:
    lines = [f"#### reference vs VTK PPI, {run['size']}^2 ({_load(run)})", "",
             "| dataset | tets | ours (s) | VTK PPI (s) | PSNR all / footprint, pixel corners (dB) | "
             "mean abs | max abs | footprint px > 2/255 | pixel centres: PSNR all / footprint |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name in ("spx", "bluntfin"):
        d = run.get(name)
        if d:
            c, p = d["vtk_pixel_corners"], d["pixel_centres"]
            lines.append(f"| {name} | {d['tetrahedra']:,} | {d['reference_s']:g} | {d['vtk_ppi_s']:g} | "
                         f"{c['psnr']} / {c['psnr_footprint']} | {c['mean_abs']} | {c['max_abs']} | "
                         f"{c['pct_over_2']} % | {p['psnr']} / {p['psnr_footprint']} |")
    return lines


def load_volumes(run: dict) -> list[str]:
    lines = [f"#### readers vs VTK readers + vtkDataSetTriangleFilter, median of {run['runs']} ({_load(run)})",
             "", "| dataset | tets | ours (s) | VTK (s) | ours / VTK |", "|---|---|---|---|---|"]
    for name, r in run["results"].items():
        lines.append(f"| {name} | {r['tetrahedra']:,} | {r['seconds']:g} | "
                     f"{r.get('vtk_read_and_tetrahedralize_seconds', '')} | {r.get('ratio_vs_vtk', '')} |")
    return lines


def rptint(run: dict) -> list[str]:
    """bench/rptint_bench.py: speed and error beside HAPT and VTK's GPU ray caster, Table 5.5."""
    psnr = run.get("psnr_vs_reference", {})
    lines = [f"#### {run['dataset']} ({run['cells']:,} cells, {run['tets']:,} tets), {run['size']}^2, "
             f"{run['frames']} views ({_load(run)})", "",
             "| renderer | frame ms (median) | CPU ms / frame | frames | PSNR vs reference, footprint / all (dB) |",
             "|---|---|---|---|---|"]
    for key, label in (("rptint", "**RPTINT**"), ("hapt", "HAPT, the grid tetrahedralized"),
                       ("vtk_gpu", "VTK GPU ray caster (defaults)"),
                       ("vtk_gpu_fine", "VTK GPU ray caster (sample distance spacing / 4)")):
        row = run.get(key)
        if isinstance(row, str):
            lines.append(f"| {label} | {row} | | | |")
        elif row:
            p = psnr.get(key, {})
            lines.append(f"| {label} | {row['frame_ms']:g} | {row['cpu_ms']:g} | {row['n']} | "
                         f"{p.get('footprint', '-')} / {p.get('all', '-')} |")
    ratio = run.get("rptint_vs_hapt")
    if ratio:
        lines += ["", f"RPTINT / HAPT frame rate {ratio['fps_ratio_of_medians']}x (per view "
                  f"{ratio['fps_ratio_median_per_view']}x, CPU {ratio['cpu_ratio_of_medians']}x); RPTINT GPU "
                  f"bytes {run['rptint']['gpu_bytes']:,} ({run['rptint']['bytes_per_voxel']} B/voxel of scalars), "
                  f"HAPT {ratio['hapt_gpu_bytes']:,}"]
    lines += ["", "| Table 5.5 row | # verts | # tets | fps | M tets/s nominal (effective) | setup ms | "
              "render ms (% of total) |", "|---|---|---|---|---|---|---|"]
    for r in run.get("table55", []):
        lines.append(f"| {r['row']} | {r['verts']:,} | {r['tets']:,} | {r['fps']:g} | {r['mtets_per_s']:g} "
                     f"({r['effective_mtets_per_s']:g}) | {r['plan_ms']:g} | {r['draw_ms']:g} ({r['render_pct']:g} %) |")
    return lines


TABLES = {"hapt_vs_vtk": hapt_vs_vtk, "reference_vs_vtk": reference_vs_vtk, "load_volumes": load_volumes,
          "rptint": rptint}


def main(argv=None):
    folder = Path((argv or sys.argv[1:] or ["out/bench"])[0])
    for path in sorted(folder.glob("*.json")):
        text = path.read_text().strip().splitlines()
        if not text:
            continue
        run = json.loads(text[-1])
        table = TABLES.get(run.get("bench"))
        if table is not None:
            print(f"<!-- {path.name} -->")
            print("\n".join(table(run)))
            print()


if __name__ == "__main__":
    main()
