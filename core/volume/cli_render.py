"""``python -m core.volume render`` and ``compare`` (thesis 5: images and their errors).

Renderers are a registry: ``RENDERERS[name] = fn(volume, camera, tf, args) -> (H, W, 4)``
float32 premultiplied RGBA (row 0 bottom). The exact CPU ray caster registers itself here as
``reference``; a GPU renderer module registers with :func:`register_renderer` (optionally with an
``add_arguments(parser)`` hook for its own flags) from a function ``register_cli(register_renderer)``
that :func:`register` calls for every module named in :data:`PLUGIN_MODULES` that imports.

PNG output: the premultiplied image composited over black (which is its RGB), clamped to
[0, 1], 8-bit RGB, rows flipped to top-first; ``--png-alpha`` writes un-premultiplied RGBA
instead. ``--npy`` writes the raw float32 array (row 0 bottom).

``compare A.npy B.npy`` prints one JSON line: mean_abs and max_abs (0-255 units, over all
pixels and the 4 premultiplied channels), pct_over_2 (percentage of pixels with some channel off
by more than 2/255) and psnr (dB, peak 1.0); ``--footprint`` restricts them to pixels where
either image has alpha > 0.5/255.
"""
from __future__ import annotations

import importlib
import json
import time
from typing import Callable

import numpy as np

from .camera import Camera
from .model import VolumeError
from .transfer_function import TransferFunction, TransferFunctionError

#: name -> fn(volume, camera, tf, args) -> (H, W, 4) float32 premultiplied RGBA
RENDERERS: dict[str, Callable] = {}
#: name -> add_arguments(parser) adding that renderer's own flags to ``render``
ARGUMENT_HOOKS: dict[str, Callable] = {}
#: Modules (relative to ``core``) asked to register renderers through ``register_cli``.
PLUGIN_MODULES = ("render.cli",)
#: Renderers that draw regular grids as grids (given the loaded RegularVolume, not tetrahedra).
GRID_RENDERERS: set = set()


def register_renderer(name: str, fn: Callable, add_arguments: Callable | None = None, *,
                      grids: bool = False) -> None:
    """Make ``fn(volume, camera, tf, args)`` available as ``render --algorithm name`` (``grids``:
    ``fn`` gets the volume as read, a regular grid kept a grid, instead of tetrahedra)."""
    RENDERERS[name] = fn
    if grids:
        GRID_RENDERERS.add(name)
    if add_arguments is not None:
        ARGUMENT_HOOKS[name] = add_arguments


def _reference(volume, camera, tf, args):
    from .reference import render_reference

    return render_reference(volume, camera, tf, step=getattr(args, "step", None))


register_renderer("reference", _reference)


def _load_plugins() -> None:
    pkg = __package__.rsplit(".", 1)[0]  # "core" (or the add-on's prefix)
    for mod in PLUGIN_MODULES:
        m = importlib.import_module(f"{pkg}.{mod}")  # a broken renderer module is an error, not hidden
        hook = getattr(m, "register_cli", None)
        if callable(hook):
            hook(register_renderer)


def save_png(path, image: np.ndarray, *, alpha: bool = False) -> None:
    """Write a premultiplied float image (row 0 bottom) as 8-bit PNG (see the module docstring)."""
    from PIL import Image

    img = np.asarray(image, dtype=np.float64)[::-1]
    if alpha:
        a = img[..., 3:4]
        rgb = np.where(a > 0, img[..., :3] / np.maximum(a, 1e-12), 0.0)
        out = np.concatenate([rgb, a], axis=-1)
        mode = "RGBA"
    else:
        out = img[..., :3]
        mode = "RGB"
    Image.fromarray(np.round(np.clip(out, 0, 1) * 255).astype(np.uint8), mode).save(path)


def _render(args) -> int:
    from .io.cli import load_from_args

    name = args.algorithm
    if name not in RENDERERS:
        raise VolumeError(f"unknown --algorithm {name!r}; available: {', '.join(sorted(RENDERERS))}")
    try:
        tf = TransferFunction.from_spec(args.tf, opacity_scale=args.opacity_scale,
                                        unit_distance=args.unit_distance, brightness=args.brightness)
    except TransferFunctionError as exc:
        raise VolumeError(str(exc)) from exc
    vol = load_from_args(args, tets=name not in GRID_RENDERERS)
    vol = vol.normalized() if hasattr(vol, "normalized") else vol
    cam = Camera.orbit(args.azimuth, args.elevation, fov=args.perspective, size=args.size)
    t0 = time.perf_counter()
    img = RENDERERS[name](vol, cam, tf, args)
    ms = (time.perf_counter() - t0) * 1e3
    extra = {}
    if isinstance(img, tuple):  # a renderer may return (image, {extra JSON fields})
        img, extra = img
    img = np.asarray(img, dtype=np.float32)
    if args.out:
        save_png(args.out, img, alpha=args.png_alpha)
    if args.npy:
        np.save(args.npy, img)
    print(json.dumps({"algorithm": name, "tetrahedra": vol.n_tets, "size": args.size,
                      "render_ms": round(ms, 1), "out": args.out, "npy": args.npy, **extra}))
    return 0


def compare_images(a: np.ndarray, b: np.ndarray, footprint: bool = False) -> dict:
    """Error statistics of two premultiplied float images (see the module docstring)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise VolumeError(f"images differ in shape: {a.shape} vs {b.shape}")
    diff = np.abs(a - b)
    if footprint:
        m = (a[..., 3] > 0.5 / 255) | (b[..., 3] > 0.5 / 255)
        diff = diff[m]
    else:
        diff = diff.reshape(-1, a.shape[-1])
    if diff.size == 0:
        raise VolumeError("no pixels to compare (empty footprint)")
    mse = float(np.mean(diff**2))
    return {
        "pixels": int(diff.shape[0]),
        "mean_abs": float(diff.mean() * 255),
        "max_abs": float(diff.max() * 255),
        "pct_over_2": float(np.mean((diff > 2 / 255).any(axis=-1)) * 100),
        "psnr": None if mse == 0 else float(10 * np.log10(1.0 / mse)),
    }


def _load_npy(path):
    try:
        arr = np.load(path)
    except (OSError, ValueError) as exc:
        raise VolumeError(f"{path}: cannot read image array ({exc})") from exc
    if arr.ndim != 3 or arr.shape[-1] not in (3, 4):
        raise VolumeError(f"{path}: expected an (H, W, 4) image array, got shape {arr.shape}")
    return arr


def _compare(args) -> int:
    a, b = _load_npy(args.a), _load_npy(args.b)
    d = compare_images(a, b, footprint=args.footprint)
    d = {"a": args.a, "b": args.b, **d}
    print(json.dumps(d))
    return 0


def register(subparsers) -> None:
    """Add ``render`` and ``compare`` to the ``python -m core.volume`` subparsers."""
    from .io.cli import add_load_arguments

    _load_plugins()
    p = subparsers.add_parser("render", help="render a volume to PNG / .npy")
    add_load_arguments(p)
    g = p.add_argument_group("render options")
    g.add_argument("--algorithm", default="reference",
                   help=f"renderer ({', '.join(sorted(RENDERERS))}; default reference)")
    g.add_argument("--size", type=int, default=512, help="image width and height (default 512)")
    g.add_argument("--azimuth", type=float, default=30.0, help="degrees about +Y (default 30)")
    g.add_argument("--elevation", type=float, default=20.0, help="degrees up (default 20)")
    g.add_argument("--perspective", type=float, default=None, metavar="FOV",
                   help="vertical field of view in degrees (default: orthographic, half-height sqrt 3)")
    g.add_argument("--tf", default="hapt", help="preset (hapt, grayscale, cool-warm) or a .tf file")
    g.add_argument("--opacity-scale", type=float, default=1.0)
    g.add_argument("--unit-distance", type=float, default=0.5, help="opacity unit distance (default 0.5)")
    g.add_argument("--brightness", type=float, default=1.0)
    g.add_argument("--step", type=float, default=None,
                   help="reference: sample spacing instead of exact integration")
    g.add_argument("--out", metavar="PNG", help="PNG (composited on black)")
    g.add_argument("--png-alpha", action="store_true", help="PNG as un-premultiplied RGBA")
    g.add_argument("--npy", metavar="NPY", help="raw float32 (H, W, 4) premultiplied RGBA, row 0 bottom")
    for hook in ARGUMENT_HOOKS.values():
        hook(p)
    p.set_defaults(func=_render)

    c = subparsers.add_parser("compare", help="error statistics of two .npy renders")
    c.add_argument("a", metavar="A.npy")
    c.add_argument("b", metavar="B.npy")
    c.add_argument("--footprint", action="store_true", help="only pixels covered by either image")
    c.set_defaults(func=_compare)


__all__ = ["RENDERERS", "register_renderer", "register", "compare_images", "save_png"]
