"""RPTINT's part of ``python -m core.volume render --algorithm rptint`` (thesis 3.2).

Self-contained: :func:`add_rptint_arguments` (its own flags) and :func:`run_rptint` (the runner),
registered by :func:`register_cli` as a grid renderer (it is given the regular grid as read,
never tetrahedra). Its own flags: ``--clip-box X0,Y0,Z0,X1,Y1,Z1`` (fractions of the grid's extent
kept), ``--clip-plane NX,NY,NZ,OFFSET`` (volume coordinates, normalised into [-1, 1]; the side
``n . p > offset`` is removed), ``--brick-cells N`` (early-discard granularity),
``--scalar-format auto|float32``. It reads the GPU renderers' shared flags when they are there:
``--mode``, ``--iso`` (repeatable, data units), ``--integration psi|average``, ``--budget-mb``,
``--frames N --rotate DEG`` (N frames, azimuth += DEG each, after one warm-up render; the image
written is the first frame). The JSON line gets the medians over the frames of plan_ms, draw_ms
and frame_ms, the nominal and effective M tets/s (all tetrahedra of the grid / those of the
bricks drawn), cells_drawn, gpu_bytes, bytes_per_voxel and gl_renderer.
"""
from __future__ import annotations

import argparse

import numpy as np

from ..volume.model import VolumeError


def _floats(n: int, flag: str):
    def parse(text):
        try:
            vals = tuple(float(x) for x in str(text).split(","))
        except ValueError:
            vals = ()
        if len(vals) != n or not all(np.isfinite(vals)):
            raise argparse.ArgumentTypeError(f"{flag} expects {n} comma-separated numbers, got {text!r}")
        return vals

    return parse


def add_rptint_arguments(parser) -> None:
    g = parser.add_argument_group("rptint options (regular grids)")
    g.add_argument("--clip-box", type=_floats(6, "--clip-box"), default=None,
                   metavar="X0,Y0,Z0,X1,Y1,Z1", help="keep this box, as fractions of the grid's extent")
    g.add_argument("--clip-plane", type=_floats(4, "--clip-plane"), default=None,
                   metavar="NX,NY,NZ,OFFSET", help="remove n . p > offset (volume scaled into [-1, 1])")
    g.add_argument("--brick-cells", type=int, default=8, metavar="N",
                   help="cells per brick edge for the early discard (default 8)")
    g.add_argument("--scalar-format", choices=("auto", "float32"), default="auto",
                   help="auto: 8/16-bit integers stored exactly in 1/2 bytes per voxel, else float32")


def _iso_values(args) -> list:
    from .cli import parse_iso_arg

    return [parse_iso_arg(s) for s in getattr(args, "iso", None) or []]


def run_rptint(volume, camera, tf, args):
    """The ``rptint`` renderer of ``render``: ``(first image, extra JSON fields)``."""
    from ..gpu import gl_info
    from ..volume.camera import Camera
    from .rptint import RptintError, RptintRenderer, image_reserve

    where = getattr(volume, "source", None) or getattr(volume, "name", "volume")
    box = None if args.clip_box is None else (args.clip_box[:3], args.clip_box[3:])
    plane = None if args.clip_plane is None else (args.clip_plane[:3], args.clip_plane[3])
    kw = dict(mode=getattr(args, "mode", "dvr"), iso=_iso_values(args),
              integration=getattr(args, "integration", "psi"), clip_box=box, clip_plane=plane)
    frames = max(1, int(getattr(args, "frames", 1) or 1))
    try:
        r = RptintRenderer(volume, budget_bytes=int(getattr(args, "budget_mb", 256.0) * (1 << 20)),
                           max_image_pixels=image_reserve(camera), brick_cells=args.brick_cells,
                           scalar_format=args.scalar_format)
    except RptintError as exc:
        raise VolumeError(str(exc) if str(exc).startswith(str(where)) else f"{where}: {exc}") from exc
    try:
        views = [camera] + [Camera.orbit(args.azimuth + k * args.rotate, args.elevation,
                                         fov=args.perspective, size=args.size) for k in range(1, frames)]
        if frames > 1:
            r.render(camera, tf, **kw)  # warm-up: shader compilation, first upload
        results = [r.render(view, tf, **kw) for view in views]
    except RptintError as exc:
        raise VolumeError(f"{where}: {exc}") from exc
    finally:
        r.release()
    timings = [t for _, t in results]
    med = {k: round(float(np.median([t[k] for t in timings])), 2) for k in ("plan_ms", "draw_ms", "frame_ms")}
    first = timings[0]
    return results[0][0], {
        "frames": frames, **med,
        "mtets_per_s": round(volume.n_tets / med["frame_ms"] / 1e3, 3),
        "effective_mtets_per_s": round(first["tets_drawn"] / med["frame_ms"] / 1e3, 3),
        "cells_drawn": first["cells_drawn"], "gpu_bytes": first["gpu_bytes"],
        "bytes_per_voxel": first["bytes_per_voxel"], "resident": first["resident"],
        "gl_renderer": gl_info()["gl_renderer"]}


def register_cli(register_renderer) -> None:
    """Hook called by ``core.volume.cli_render``: ``render --algorithm rptint``."""
    register_renderer("rptint", run_rptint, add_rptint_arguments, grids=True)
