"""The GPU renderers' part of ``python -m core.volume render --algorithm NAME`` (thesis 5).

One module for the whole ``core.render`` package: the renderers know nothing of the command
line; this module imports them (never the reverse) and registers, through
:func:`register_cli` (called by ``core.volume.cli_render``):

* ``hapt`` (thesis 3.4): ``--mode dvr|iso|dvr+iso``, ``--integration psi|average``,
  ``--sort centroid|exact``, ``--fetch attributes|ssbo``, ``--budget-mb``;
* ``pt``, ``ptint``, ``iptint`` (thesis 3.3, appendices C, D): ``--sort centroid|exact`` or
  ``--slices N`` (the bucket sort), and for IPTINT ``--mode iso`` (iso-surfaces alone, else
  DVR + ISO), ``--lighting KA,KD,KS,SHININESS``, ``--light-dir X,Y,Z``;
* ``vfray`` (thesis 3.1, appendix B): ``--max-opacity A`` (early ray termination threshold,
  default 0.995; 1 turns it off), ``--hash-size N`` (computedFaces slots per invocation, 0: no
  hash; default: the renderer's choice for the context), ``--budget-mb`` (GPU memory budget);
  its JSON adds cells_visited (cell segments walked, also as cells_drawn), rays, visible_faces,
  rays_terminated, lost_rays, eye_inside, bytes_per_tet, max_opacity, hash_size.
* ``rptint`` (thesis 3.2), a grid renderer (given the regular grid as read, never tetrahedra):
  ``--clip-box X0,Y0,Z0,X1,Y1,Z1`` (fractions of the grid's extent kept), ``--clip-plane
  NX,NY,NZ,OFFSET`` (volume coordinates, normalised into [-1, 1]; the side ``n . p > offset`` is
  removed), ``--brick-cells N`` (early-discard granularity), ``--scalar-format auto|float32``;
  it reads ``--mode``, ``--iso``, ``--integration`` and ``--budget-mb`` too, and its JSON line
  adds the effective M tets/s (the tetrahedra of the bricks drawn), bytes_per_voxel (of GPU
  texture: 4 scalars a voxel on the default brick path, 1 on the tetrahedra paths), resident.

Shared flags: ``--iso V:R,G,B,A`` (repeatable, V in data units, up to 4), ``--frames N --rotate
DEG`` (N frames, azimuth += DEG each, after one warm-up render; the image written is the first
frame). The JSON line gets the medians over the frames of the renderer's stage timings
(``frame_ms`` included), ``mtets_per_s``, ``cells_drawn``, ``gpu_bytes`` and ``gl_renderer``.
"""
from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from ..gpu import gl_info
from ..volume.camera import Camera
from ..volume.model import VolumeError
from . import hapt, ptint, rptint, vfray
from .errors import RenderError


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


def _csv_floats(n, what):
    def parse(text):
        try:
            vals = tuple(float(x) for x in text.split(","))
        except ValueError:
            vals = ()
        if len(vals) != n:
            raise argparse.ArgumentTypeError(f"{what}: expected {n} comma-separated numbers, got {text!r}")
        return vals

    return parse


def add_arguments(parser) -> None:
    """The GPU renderers' flags of ``render`` (see the module docstring)."""
    g = parser.add_argument_group("GPU renderer options (hapt, pt, ptint, iptint, rptint)")
    g.add_argument("--mode", choices=hapt.MODES, default="dvr",
                   help="hapt, iptint: volume, iso-surfaces or both (iptint: iso = surfaces alone)")
    g.add_argument("--iso", action="append", default=[], metavar="V:R,G,B,A",
                   help="iso-value (data units) and colour; up to 4")
    g.add_argument("--sort", choices=("centroid", "exact"), default="centroid",
                   help="visibility order: centroid depths or MPVONC (exact)")
    g.add_argument("--frames", type=int, default=1)
    g.add_argument("--rotate", type=float, default=0.0, help="azimuth step per frame (degrees)")
    h = parser.add_argument_group("hapt options (rptint: --integration, --budget-mb too)")
    h.add_argument("--integration", choices=hapt.INTEGRATIONS, default="psi")
    h.add_argument("--fetch", choices=hapt.FETCHES, default="attributes")
    h.add_argument("--budget-mb", type=float, default=256.0,
                   help="GPU memory budget (MiB): hapt's streaming, vfray's resident mesh and lists")
    p = parser.add_argument_group("pt / ptint / iptint options")
    p.add_argument("--slices", type=int, default=0, metavar="N",
                   help="bucket sort into N depth slices instead of --sort (thesis 3.3)")
    p.add_argument("--lighting", type=_csv_floats(4, "--lighting"), default=None,
                   metavar="KA,KD,KS,SHININESS", help="iptint: Phong coefficients (default 0.25,0.75,0.3,32)")
    p.add_argument("--light-dir", type=_csv_floats(3, "--light-dir"), default=None, metavar="X,Y,Z",
                   help="iptint: world direction towards a directional light (default: head light)")
    v = parser.add_argument_group("vfray options")
    v.add_argument("--max-opacity", type=float, default=vfray.DEFAULT_MAX_OPACITY,
                   help="early ray termination: stop a ray at this opacity (default %(default)s; 1: off)")
    v.add_argument("--hash-size", type=int, default=None,
                   help="computedFaces hash slots per invocation (power of two; 0: none)")


def add_rptint_arguments(parser) -> None:
    """RPTINT's own flags of ``render`` (see the module docstring)."""
    g = parser.add_argument_group("rptint options (regular grids)")
    g.add_argument("--clip-box", type=_csv_floats(6, "--clip-box"), default=None,
                   metavar="X0,Y0,Z0,X1,Y1,Z1", help="keep this box, as fractions of the grid's extent")
    g.add_argument("--clip-plane", type=_csv_floats(4, "--clip-plane"), default=None,
                   metavar="NX,NY,NZ,OFFSET", help="remove n . p > offset (volume scaled into [-1, 1])")
    g.add_argument("--brick-cells", type=int, default=rptint.BRICK_CELLS, metavar="N",
                   help=f"cells per brick edge for the early discard (default {rptint.BRICK_CELLS})")
    g.add_argument("--scalar-format", choices=rptint.FORMATS, default="auto",
                   help="auto: 8/16-bit integers stored exactly in 1/2 bytes per voxel, else float32")


def run_frames(volume, camera, tf, args, renderer, render_kw: dict, stage_keys: tuple,
               report=None, first_keys: tuple = ("cells_drawn", "gpu_bytes")) -> tuple:
    """Render ``args.frames`` views with one renderer (``renderer.render(camera, tf, **kw)``):
    one warm-up render (shader compilation, first upload) when there are several frames, then
    the first frame at ``camera`` and the others orbiting by ``args.rotate`` degrees. Releases
    the renderer. Returns ``(first image, JSON fields)`` with the medians of ``stage_keys``, the
    first frame's ``first_keys`` and what ``report(renderer)`` gives once the frames are drawn."""
    where = volume.source or volume.name
    frames = max(1, int(getattr(args, "frames", 1) or 1))
    try:
        if frames > 1:
            renderer.render(camera, tf, **render_kw)
        first, timings = None, []
        for k in range(frames):
            cam = camera if k == 0 else Camera.orbit(
                args.azimuth + k * args.rotate, args.elevation, fov=args.perspective, size=args.size)
            img, t = renderer.render(cam, tf, **render_kw)
            first = img if k == 0 else first
            timings.append(t)
        extra = report(renderer) if report is not None else {}
    except RenderError as exc:
        raise VolumeError(f"{where}: {exc}") from exc
    finally:
        renderer.release()
    med = {k: round(float(np.median([t[k] for t in timings])), 2) for k in stage_keys}
    return first, {"frames": frames, **med,
                   "mtets_per_s": round(volume.n_tets / med["frame_ms"] / 1e3, 3),
                   **{k: timings[0][k] for k in first_keys},
                   "gl_renderer": gl_info()["gl_renderer"], **extra}


def _new(volume, make):
    try:
        return make()
    except RenderError as exc:
        where = volume.source or volume.name
        text = str(exc)
        raise VolumeError(text if text.startswith(f"{where}:") else f"{where}: {text}") from exc


def run_hapt(volume, camera, tf, args):
    """``render --algorithm hapt``: returns ``(first image, extra JSON fields)``."""
    iso = [parse_iso_arg(s) for s in args.iso]
    r = _new(volume, lambda: hapt.HaptRenderer(
        volume, fetch=args.fetch, budget_bytes=int(args.budget_mb * (1 << 20)),
        max_image_pixels=hapt.image_reserve(camera)))
    kw = dict(mode=args.mode, iso=iso, integration=args.integration, sort=args.sort)
    return run_frames(volume, camera, tf, args, r, kw, ("sort_ms", "draw_ms", "frame_ms"))


def _ptint_runner(variant):
    def run(volume, camera, tf, args):
        """``render --algorithm pt|ptint|iptint``: returns ``(first image, extra JSON fields)``."""
        iso = [parse_iso_arg(s) for s in args.iso]
        if variant == "iptint" and not iso:
            raise VolumeError("--algorithm iptint needs at least one --iso V:R,G,B,A")
        if variant != "iptint" and iso:
            raise VolumeError(f"--iso needs --algorithm iptint, not {variant}")
        if variant != "iptint" and args.mode != "dvr":
            raise VolumeError(f"--mode {args.mode} needs --algorithm iptint, not {variant}")
        slices = int(args.slices or 0)
        sort = "slices" if slices > 0 else args.sort
        light = ptint.Light.coerce(args.lighting or ptint.Light())
        if args.light_dir is not None:
            light = dataclasses.replace(light, direction=tuple(args.light_dir))
        kw = dict(variant=variant, iso=iso, iso_units="data", iso_only=(args.mode == "iso"), sort=sort,
                  slices=slices or ptint.DEFAULT_SLICES, light=light)
        r = _new(volume, lambda: ptint.PtintRenderer(volume))
        keys = ("step1_ms", "readback_ms", "sort_ms", "arrays_ms", "draw_ms", "frame_ms")
        first, extra = run_frames(volume, camera, tf, args, r, kw, keys,
                                  lambda r: {"gpu_bytes_per_tet": round(r.bytes_per_tet(), 1)})
        return first, {"sort": sort, **extra}

    return run


def run_vfray(volume, camera, tf, args):
    """``render --algorithm vfray``: returns ``(first image, extra JSON fields)``."""
    if args.iso or args.mode != "dvr":
        raise VolumeError("--algorithm vfray renders the volume only (no --iso, --mode dvr)")
    kw = {} if args.hash_size is None else {"hash_size": int(args.hash_size)}
    r = _new(volume, lambda: vfray.VFRayRenderer(
        volume, budget_bytes=int(args.budget_mb * (1 << 20)),
        max_image_pixels=max(1 << 20, camera.width * camera.height), **kw))
    first, extra = run_frames(
        volume, camera, tf, args, r, {"max_opacity": float(args.max_opacity)}, ("frame_ms",),
        lambda r: {"max_opacity": float(args.max_opacity), "hash_size": r.hash_size},
        ("cells_visited", "rays", "visible_faces", "rays_terminated", "lost_rays", "eye_inside",
         "gpu_bytes", "bytes_per_tet"))
    return first, {"cells_drawn": extra["cells_visited"], **extra}


def run_rptint(volume, camera, tf, args):
    """``render --algorithm rptint``: returns ``(first image, extra JSON fields)``."""
    box = None if args.clip_box is None else (args.clip_box[:3], args.clip_box[3:])
    plane = None if args.clip_plane is None else (args.clip_plane[:3], args.clip_plane[3])
    iso = [parse_iso_arg(s) for s in args.iso]
    r = _new(volume, lambda: rptint.RptintRenderer(
        volume, budget_bytes=int(args.budget_mb * (1 << 20)), max_image_pixels=rptint.image_reserve(camera),
        brick_cells=args.brick_cells, scalar_format=args.scalar_format))
    kw = dict(mode=args.mode, iso=iso, integration=args.integration, clip_box=box, clip_plane=plane)
    first, extra = run_frames(volume, camera, tf, args, r, kw, ("plan_ms", "draw_ms", "frame_ms"),
                              lambda r: {"bytes_per_voxel": r.texture_bytes_per_voxel, "resident": r.resident})
    drawn = 5 * extra["cells_drawn"]
    return first, {**extra, "effective_mtets_per_s": round(drawn / extra["frame_ms"] / 1e3, 3)}


def register_cli(register_renderer) -> None:
    """Hook called by ``core.volume.cli_render``: ``render --algorithm
    hapt|pt|ptint|iptint|vfray|rptint``."""
    register_renderer("hapt", run_hapt, add_arguments)
    for variant in ptint.VARIANTS:
        register_renderer(variant, _ptint_runner(variant))
    register_renderer("vfray", run_vfray)
    register_renderer("rptint", run_rptint, add_rptint_arguments, grids=True)
