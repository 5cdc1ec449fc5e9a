"""VF-Ray-GPU's part of ``python -m core.volume render --algorithm vfray`` (thesis 3.1).

Flags: ``--max-opacity A`` (early ray termination threshold, default 0.995; 1 turns it off),
``--hash-size N`` (computedFaces slots per invocation, 0: no hash; default: the renderer's
choice for the context), ``--budget-mb`` (GPU memory budget; shared with HAPT's flag of the same
name), ``--frames N --rotate DEG`` (N frames, azimuth += DEG each; the image written is the
first frame). The JSON line gets: frames, frame_ms (median over the frames after a warm-up
render), cells_visited, rays, visible_faces, rays_terminated, lost_rays, eye_inside, gpu_bytes,
bytes_per_tet, mtets_per_s, gl_renderer.
"""
from __future__ import annotations

import numpy as np

from ..volume.model import VolumeError


def _add_shared(group, flag: str, **kw) -> None:
    """Add ``flag`` unless another renderer's group already did (``--frames``, ``--budget-mb``):
    shared, not redefined."""
    import argparse

    try:
        group.add_argument(flag, **kw)
    except argparse.ArgumentError:
        pass


def add_arguments(parser) -> None:
    g = parser.add_argument_group("vfray options")
    g.add_argument("--max-opacity", type=float, default=None,
                   help="early ray termination: stop a ray at this opacity (default 0.995; 1: off)")
    g.add_argument("--hash-size", type=int, default=None,
                   help="computedFaces hash slots per invocation (power of two; 0: none)")
    _add_shared(g, "--budget-mb", type=float, default=256.0, help="GPU memory budget (MiB)")
    _add_shared(g, "--frames", type=int, default=1)
    _add_shared(g, "--rotate", type=float, default=0.0, help="azimuth step per frame (degrees)")


def run(volume, camera, tf, args):
    """The registered renderer: returns ``(first image, extra JSON fields)``."""
    from ..gpu import gl_info
    from ..volume.camera import Camera
    from .vfray import DEFAULT_MAX_OPACITY, VFRayError, VFRayRenderer

    frames = max(1, int(getattr(args, "frames", 1)))
    max_opacity = getattr(args, "max_opacity", None)
    max_opacity = DEFAULT_MAX_OPACITY if max_opacity is None else float(max_opacity)
    kw = {}
    if getattr(args, "hash_size", None) is not None:
        kw["hash_size"] = int(args.hash_size)
    where = volume.source or volume.name
    try:
        r = VFRayRenderer(volume, budget_bytes=int(args.budget_mb * (1 << 20)),
                          max_image_pixels=max(1 << 20, camera.width * camera.height), **kw)
    except VFRayError as exc:
        raise VolumeError(f"{where}: {exc}" if where not in str(exc) else str(exc)) from exc
    try:
        if frames > 1:
            r.render(camera, tf, max_opacity=max_opacity)  # warm-up: compilation, list sizes
        images, timings = [], []
        for k in range(frames):
            cam = camera if k == 0 else Camera.orbit(
                args.azimuth + k * args.rotate, args.elevation, fov=args.perspective, size=args.size)
            img, t = r.render(cam, tf, max_opacity=max_opacity)
            if k == 0:
                images.append(img)
            timings.append(t)
    except VFRayError as exc:
        raise VolumeError(f"{where}: {exc}" if where not in str(exc) else str(exc)) from exc
    finally:
        r.release()
    frame_ms = round(float(np.median([t["frame_ms"] for t in timings])), 2)
    first = timings[0]
    extra = {"frames": frames, "frame_ms": frame_ms,
             **{k: first[k] for k in ("cells_visited", "rays", "visible_faces", "rays_terminated",
                                      "lost_rays", "eye_inside", "gpu_bytes", "bytes_per_tet")},
             "max_opacity": max_opacity, "hash_size": r.hash_size,
             "mtets_per_s": round(volume.n_tets / frame_ms / 1e3, 3),
             "gl_renderer": gl_info()["gl_renderer"]}
    return images[0], extra


def register_cli(register_renderer) -> None:
    register_renderer("vfray", run, add_arguments)
