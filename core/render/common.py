"""Shared pieces of the GPU cell-projection renderers (thesis 2.1.1, 3.2-3.4).

* :func:`tf_texture` -- the transfer function as a 256 x 1 RGBA32F texture (rgb = colour,
  a = attenuation tau per unit length, the convention of ``TransferFunction.table()``).
* :func:`psi_texture` -- the partial pre-integration table psi(gamma_f, gamma_b) (Moreland &
  Angel 2004; thesis 2.1.1) as an R x R R32F texture, linear filtering, clamped. Row ``jb``,
  column ``if``; sample at ``(gamma_f + .5/R, gamma_b + .5/R)``.
* :func:`composite_background` -- premultiplied image over an opaque or premultiplied background.
* :func:`bind_tables` -- the TF and psi textures on units 0 and 1 of a program that samples them.
* :func:`set_viewport_uniform` -- ``half_viewport`` (pixels per NDC unit) for the classification.
* :func:`draw_back_to_front` -- one blended pass (ONE, ONE_MINUS_SRC_ALPHA) into a render target:
  clear, draw, finish, read back, background; with the time stamps the renderers' timings use.
* :func:`stage_timings` -- ``{stage_ms: ...}`` and ``frame_ms`` from consecutive time stamps.
* :func:`transfer_table` -- the (256, 4) float32 table from a TransferFunction (or an array).
* :func:`transparent_tets` -- the CPU early-discard test of HAPT (thesis 3.4, "Time-Varying
  Rendering"): cells whose whole scalar interval maps to zero attenuation and crosses no
  iso-value.
"""
from __future__ import annotations

import time
from typing import Any, Callable, NamedTuple

import functools

import numpy as np

TF_SIZE = 256
#: samples of the finely resampled transfer function HAPT looks up without filtering
#: (:func:`fine_tf_texture`; GL 4.1 guarantees textures this wide)
TF_FINE_SAMPLES = 16384
#: optical depth D_f + D_b of a segment up to which psi may come from its Taylor series
#: (gpu_shaders/psi_series.glsl: error below 2.2e-5 there; the nearest entry of the 1024^2 table
#: is off by up to ~2e-4) instead of the table (RPTINT, HAPT)
PSI_SERIES_MAX = 1.0


def psi_series_applies(table: np.ndarray, longest_segment: float, bound: float) -> bool:
    """Whether psi may come from its series in a frame (RPTINT, HAPT): every segment's optical
    depth D_f + D_b is at most ``bound`` when twice the TF's largest attenuation (``table[:, 3]``)
    times the longest segment a cell can hold (view-space units) is; ``bound`` <= 0: never."""
    return bound > 0 and 2.0 * float(np.max(table[:, 3])) * float(longest_segment) <= bound


def transfer_table(tf) -> np.ndarray:
    """(256, 4) float32 ``(r, g, b, tau)`` of a TransferFunction (``tf.table()``) or of an array."""
    table = tf.table() if hasattr(tf, "table") else tf
    table = np.ascontiguousarray(np.asarray(table, dtype=np.float32))
    if table.ndim != 2 or table.shape[1] != 4 or len(table) < 2:
        raise ValueError(f"transfer function table must be (N, 4) with N >= 2, got {table.shape}")
    if not np.all(np.isfinite(table)) or np.any(table[:, 3] < 0):
        raise ValueError("transfer function table has non-finite values or negative attenuation")
    return table


def tf_texture(ctx, tf, texture=None):
    """Upload the transfer function as an ``N x 1`` RGBA32F texture (linear filter, clamp).

    Reuses ``texture`` when it has the right size. Sample it at ``s * (N-1)/N + .5/N`` so that
    s = 0 and s = 1 hit the first and last entries' centres.
    """
    import moderngl

    return _row_texture(ctx, transfer_table(tf), texture, moderngl.LINEAR)


def _row_texture(ctx, rows: np.ndarray, texture, filter_mode):
    """``rows`` (M, 4) float32 written into an ``M x 1`` RGBA32F clamped texture filtered by
    ``filter_mode``: ``texture`` when it has that size and filter, else a new one (the old one
    released)."""
    if texture is None or texture.size != (len(rows), 1) or texture.filter[0] != filter_mode:
        if texture is not None:
            texture.release()
        texture = ctx.texture((len(rows), 1), 4, dtype="f4")
        texture.filter = (filter_mode, filter_mode)
        texture.repeat_x = texture.repeat_y = False
    texture.write(np.ascontiguousarray(rows, dtype=np.float32).tobytes())
    return texture


def fine_tf_texture(ctx, tf, texture=None, samples: int = TF_FINE_SAMPLES):
    """The transfer function's piecewise-linear interpolation (what :func:`tf_texture`'s linear
    filter returns) sampled at ``samples`` equally spaced scalars, as a ``samples x 1`` RGBA32F
    texture with NEAREST filtering: the same lookup, ``s * (M-1)/M + .5/M``, returns the nearest
    sample, off the filtered value by at most half a fine step (for 256 entries and 16384
    samples, 1/128 of the difference between two neighbouring entries; hardware filters weigh
    texels to 1/256). On llvmpipe an unfiltered lookup costs a quarter of the texel fetches
    and none of the weighting (docs/benchmarks.md, "Making HAPT faster"). A table of ``samples``
    entries or more, or a context whose textures are narrower, gets :func:`tf_texture`."""
    table = transfer_table(tf)
    samples = min(int(samples), int(ctx.info.get("GL_MAX_TEXTURE_SIZE", samples)))
    if len(table) >= samples:
        return tf_texture(ctx, table, texture)
    grid = np.linspace(0.0, 1.0, len(table))
    at = np.linspace(0.0, 1.0, samples)
    fine = np.stack([np.interp(at, grid, table[:, c]) for c in range(4)], axis=1)
    import moderngl

    return _row_texture(ctx, fine, texture, moderngl.NEAREST)


@functools.lru_cache(maxsize=4)
def psi_values(resolution: int = 512) -> np.ndarray:
    """The (R, R) float32 psi table of ``core.volume.psi_table`` (T[jb, if]), built once per
    resolution (read-only: every renderer uploads the same table)."""
    from ..volume.psi_table import psi_table

    table = np.ascontiguousarray(np.asarray(psi_table(resolution), dtype=np.float32))
    table.flags.writeable = False
    return table


def psi_texture(ctx, resolution: int = 512, table: np.ndarray | None = None, nearest: bool = False):
    """The psi table as an R x R R32F texture with linear filtering (``nearest``: unfiltered, the
    same lookup ``gamma + .5 / R`` then returns the entry nearest to gamma), clamped to edge."""
    import moderngl

    table = psi_values(resolution) if table is None else np.ascontiguousarray(table, dtype=np.float32)
    r = table.shape[0]
    tex = ctx.texture((r, r), 1, data=table.tobytes(), dtype="f4")
    mode = moderngl.NEAREST if nearest else moderngl.LINEAR
    tex.filter = (mode, mode)
    tex.repeat_x = tex.repeat_y = False
    return tex


def composite_background(image: np.ndarray, background=None) -> np.ndarray:
    """``image`` (premultiplied RGBA, H x W x 4) over ``background``.

    ``background``: None (returned unchanged), an RGB or RGBA colour (straight alpha; opaque if
    RGB), or a premultiplied (H, W, 4) image. Result is premultiplied RGBA.
    """
    img = np.asarray(image, dtype=np.float32)
    if background is None:
        return img
    bg = np.asarray(background, dtype=np.float32)
    if bg.ndim == 1:
        if bg.size == 3:
            bg = np.append(bg, 1.0)
        if bg.size != 4:
            raise ValueError(f"background colour must be RGB or RGBA, got {bg.size} values")
        bg = np.concatenate([bg[:3] * bg[3], bg[3:]])  # premultiply
    elif bg.shape != img.shape:
        raise ValueError(f"background image shape {bg.shape} does not match {img.shape}")
    return (img + (1.0 - img[..., 3:4]) * bg).astype(np.float32)


def bind_tables(prog, tf_tex, tf_size: int, psi_tex, psi_resolution: int) -> None:
    """Bind the transfer function (unit 0, ``tf_texture`` / ``tf_size``) and the psi table
    (unit 1, ``psi_texture`` / ``psi_size``) for the fragment stages' ray integration
    (thesis 2.1.1), each only where ``prog`` samples it."""
    if "tf_texture" in prog:
        tf_tex.use(0)
        prog["tf_texture"].value = 0
        prog["tf_size"].value = float(tf_size)
    if "psi_texture" in prog:
        psi_tex.use(1)
        prog["psi_texture"].value = 1
        prog["psi_size"].value = float(psi_resolution)


def set_viewport_uniform(prog, camera) -> None:
    """``half_viewport = (W/2, H/2)`` (NDC -> pixels) where ``prog`` classifies projections
    (``pt_classify.glsl``: the near-collinear rule is in pixels of the image)."""
    if "half_viewport" in prog:
        prog["half_viewport"].value = (camera.width / 2.0, camera.height / 2.0)


class BlendedPass(NamedTuple):
    """What :func:`draw_back_to_front` returns: the (H, W, 4) premultiplied image (over the
    background when one was asked), what ``draw()`` returned, and ``time.perf_counter()`` once
    the GL work had finished (``drawn``) and once the image was read back (``read``)."""

    image: np.ndarray
    value: Any
    drawn: float
    read: float


def sized_target(target, camera, ctx):
    """``target`` if it has the camera's image size, else a new RGBA32F RenderTarget of that size
    (the old one released)."""
    if target is not None and (target.width, target.height) == (camera.width, camera.height):
        return target
    from ..gpu import RenderTarget

    if target is not None:
        target.release()
    return RenderTarget(camera.width, camera.height, ctx=ctx)


def draw_back_to_front(ctx, target, draw: Callable[[], Any], background=None) -> BlendedPass:
    """One back-to-front compositing pass of the cell-projection renderers (thesis 2.1, 3.3,
    3.4): ``target`` (a RenderTarget) is bound and cleared to transparent black, depth test and
    culling are off, blending is (ONE, ONE_MINUS_SRC_ALPHA) with FUNC_ADD -- premultiplied
    fragments drawn back to front -- then ``draw()`` issues the draw calls, the context is
    finished (so ``drawn`` covers the GL work), the image is read back, blending is disabled
    again (also when ``draw`` raises) and the image is composited over ``background``
    (:func:`composite_background`)."""
    import moderngl

    target.use()
    target.clear()
    ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
    ctx.enable(moderngl.BLEND)
    try:
        ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        ctx.blend_equation = moderngl.FUNC_ADD
        value = draw()
        ctx.finish()
        drawn = time.perf_counter()
        image = target.read()
    finally:
        ctx.disable(moderngl.BLEND)
    read = time.perf_counter()
    return BlendedPass(composite_background(image, background), value, drawn, read)


def stage_timings(names, stamps) -> dict:
    """Milliseconds between consecutive ``time.perf_counter()`` stamps, ``names[i]`` for
    ``stamps[i + 1] - stamps[i]``, plus ``frame_ms`` from the first stamp to the last."""
    if len(stamps) != len(names) + 1:
        raise ValueError(f"{len(names)} stage names need {len(names) + 1} time stamps, got {len(stamps)}")
    out = {name: (b - a) * 1e3 for name, a, b in zip(names, stamps[:-1], stamps[1:])}
    out["frame_ms"] = (stamps[-1] - stamps[0]) * 1e3
    return out


def opaque_tau_flags(table: np.ndarray) -> np.ndarray:
    """Prefix counts of entries with non-zero attenuation (for interval queries)."""
    nz = (table[:, 3] > 0).astype(np.int64)
    return np.concatenate([[0], np.cumsum(nz)])


def transparent_tets(smin: np.ndarray, smax: np.ndarray, table: np.ndarray, iso=()) -> np.ndarray:
    """True for cells whose normalised scalar interval [smin, smax] sees zero attenuation in the
    (linearly interpolated) table and contains no iso-value: they can be skipped (thesis 3.4).

    Conservative: the interval is widened to the table entries that linear filtering touches.
    """
    n = len(table)
    prefix = opaque_tau_flags(table)
    lo = np.clip(np.floor(np.asarray(smin) * (n - 1)).astype(np.int64), 0, n - 1)
    hi = np.clip(np.ceil(np.asarray(smax) * (n - 1)).astype(np.int64), 0, n - 1)
    empty = (prefix[hi + 1] - prefix[lo]) == 0
    for v in iso:
        empty &= ~((smin <= v) & (v <= smax))
    return empty


