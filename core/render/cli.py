"""HAPT's part of ``python -m core.volume render --algorithm hapt`` (thesis 3.4).

Flags: ``--mode dvr|iso|dvr+iso``, ``--iso V:R,G,B,A`` (repeatable, V in data units, up to 4),
``--integration psi|average``, ``--sort centroid|exact``, ``--fetch attributes|ssbo``,
``--budget-mb``, ``--frames N --rotate DEG`` (N frames, azimuth += DEG each; the image written is
the first frame). The JSON line gets: frames, sort_ms, draw_ms, frame_ms (medians over the
frames after a warm-up render), mtets_per_s, gl_renderer, gpu_bytes, cells_drawn.
"""
from __future__ import annotations

import numpy as np

from ..volume.model import VolumeError


def parse_iso_arg(text: str):
    """``V:R,G,B,A`` (or ``V`` alone: opaque white) -> (value, (r, g, b, a))."""
    try:
        if ":" in text:
            v, c = text.split(":", 1)
            rgba = tuple(float(x) for x in c.split(","))
            if len(rgba) not in (3, 4):
                raise ValueError
            return float(v), rgba
        return float(text), (1.0, 1.0, 1.0, 1.0)
    except ValueError:
        raise VolumeError(f"--iso expects V:R,G,B[,A] (numbers), got {text!r}") from None


def add_arguments(parser) -> None:
    g = parser.add_argument_group("hapt options")
    g.add_argument("--mode", choices=("dvr", "iso", "dvr+iso"), default="dvr")
    g.add_argument("--iso", action="append", default=[], metavar="V:R,G,B,A",
                   help="iso-value (data units) and colour; up to 4")
    g.add_argument("--integration", choices=("psi", "average"), default="psi")
    g.add_argument("--sort", choices=("centroid", "exact"), default="centroid")
    g.add_argument("--fetch", choices=("attributes", "ssbo"), default="attributes")
    g.add_argument("--budget-mb", type=float, default=256.0, help="GPU streaming budget (MiB)")
    g.add_argument("--frames", type=int, default=1)
    g.add_argument("--rotate", type=float, default=0.0, help="azimuth step per frame (degrees)")


def run(volume, camera, tf, args):
    """The registered renderer: returns ``(first image, extra JSON fields)``."""
    from ..gpu import gl_info
    from ..volume.camera import Camera
    from .hapt import HaptError, HaptRenderer, image_reserve

    iso = [parse_iso_arg(s) for s in getattr(args, "iso", [])]
    frames = max(1, int(getattr(args, "frames", 1)))
    try:
        r = HaptRenderer(volume, fetch=args.fetch, budget_bytes=int(args.budget_mb * (1 << 20)),
                         max_image_pixels=image_reserve(camera))
    except HaptError as exc:
        raise VolumeError(f"{volume.source or volume.name}: {exc}") from exc
    kw = dict(mode=args.mode, iso=iso, integration=args.integration, sort=args.sort)
    try:
        if frames > 1:
            r.render(camera, tf, **kw)  # warm-up: shader compilation and first upload
        images, timings = [], []
        for k in range(frames):
            cam = camera if k == 0 else Camera.orbit(
                args.azimuth + k * args.rotate, args.elevation, fov=args.perspective, size=args.size)
            img, t = r.render(cam, tf, **kw)
            if k == 0:
                images.append(img)
            timings.append(t)
    except HaptError as exc:
        raise VolumeError(f"{volume.source or volume.name}: {exc}") from exc
    finally:
        r.release()
    med = {k: round(float(np.median([t[k] for t in timings])), 2) for k in ("sort_ms", "draw_ms", "frame_ms")}
    extra = {"frames": frames, **med,
             "mtets_per_s": round(volume.n_tets / med["frame_ms"] / 1e3, 3),
             "cells_drawn": timings[0]["cells_drawn"], "gpu_bytes": timings[0]["gpu_bytes"],
             "gl_renderer": gl_info()["gl_renderer"]}
    return images[0], extra


def register_cli(register_renderer) -> None:
    register_renderer("hapt", run, add_arguments)
