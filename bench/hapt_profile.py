"""Where HAPT's frame goes on this machine's llvmpipe (issue 12, section 2: measurements before
any rewrite). One JSON line.

Blunt fin (density), orthographic, azimuth 30 + 36 k, elevation 20, HAPT default TF, centroid
sort, psi; medians of ``--frames`` views after a warm-up view, every variant interleaved view by
view in one process (the thread-count rows run in child processes, one per count, alternated
with a child at the default count). Per variant: frame, sort, draw, readback and process CPU ms.

* ``hapt`` -- the default renderer at 512^2 and at 64^2 (same geometry work, 64x fewer pixels:
  the difference is the per-pixel part);
* ``null`` / ``emit_floor`` / ``fragment_floor`` -- the probes of bench/hapt_vs_vtk.py;
* ``fragments`` -- the fragments HAPT's draw shades per frame (a samples-passed query over the
  draw) and the shaded fragments per second of draw time;
* ``target_rgba16f`` -- the same render into an RGBA16F target instead of RGBA32F (bench-only:
  ``RenderTarget``'s texture dtype patched; half the bytes per blend, coarser image);
* ``psi_128`` -- a 128^2 psi table instead of the default 1024^2, both looked up unfiltered
  (texture cache footprint of the psi fetch; 128^2 costs image quality);
* ``threads`` -- ``LP_NUM_THREADS`` = 1, 2, 4 (llvmpipe's rasteriser threads), children.

    python bench/hapt_profile.py [--frames 6] [--threads 1,2,4] [--no-threads]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

from bench_common import LoadMonitor, data_file, median_row, timed  # noqa: E402


def _volume():
    from core.volume.io import load_tet_volume

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_tet_volume(str(data_file("bluntfinxyz.bin")), field="density").normalized()


def _f16_renderer(vol):
    """A HaptRenderer whose render targets are RGBA16F (the RenderTarget texture dtype patched
    while it makes its target)."""
    from core.gpu import target as target_module
    from core.render.hapt import HaptRenderer

    r = HaptRenderer(vol)
    original = target_module.RenderTarget.__init__

    def half(self, width, height, *, attachments=1, depth=False, ctx=None):
        self.ctx = ctx or target_module.get_context()
        self.width, self.height = int(width), int(height)
        self.textures = [self.ctx.texture((self.width, self.height), 4, dtype="f2")
                         for _ in range(attachments)]
        self.depth = None
        self.fbo = self.ctx.framebuffer(color_attachments=self.textures)

    def render(cam, tf):
        target_module.RenderTarget.__init__ = half
        try:
            return r.render(cam, tf)
        finally:
            target_module.RenderTarget.__init__ = original

    return r, render


def fragments_per_frame(renderer, cam, tf) -> int:
    """Fragments that pass to blending in HAPT's draw (GL_SAMPLES_PASSED over one frame)."""
    query = renderer.ctx.query(samples=True)
    with query:
        renderer.render(cam, tf)
    n = int(query.samples)
    # (moderngl queries have no release(); the object goes with the context)
    return n


def in_process(frames: int) -> dict:
    from core.gpu import gl_info
    from core.render.hapt import HaptRenderer
    from core.volume.camera import Camera
    from core.volume.reference import render_reference
    from core.volume.transfer_function import TransferFunction

    vol = _volume()
    tf = TransferFunction.preset("hapt")
    base = HaptRenderer(vol)
    probe = HaptRenderer(vol)
    floor = HaptRenderer(vol)
    floor.extra_defines = {"FRAGMENT_FLOOR": 1}
    psi128 = HaptRenderer(vol, psi_resolution=128)
    f16, f16_render = _f16_renderer(vol)
    variants = {
        "hapt": (512, lambda c: base.render(c, tf)),
        "hapt_64": (64, lambda c: base.render(c, tf)),
        "null": (512, lambda c: probe.render(c, tf, null=True)),
        "emit_floor": (512, lambda c: probe.render(c, tf, null="emit")),
        "fragment_floor": (512, lambda c: floor.render(c, tf)),
        "psi_128": (512, lambda c: psi128.render(c, tf)),
        "target_rgba16f": (512, lambda c: f16_render(c, tf)),
    }
    cams = {s: [Camera.orbit(30.0 + 36.0 * k, 20.0, size=s) for k in range(frames)] for s in (64, 512)}
    for size, render in variants.values():
        render(Camera.orbit(12.0, 20.0, size=size))
    samples = {k: [] for k in variants}
    first = {}
    for k in range(frames):
        for name, (size, render) in variants.items():
            img, t = timed(render, cams[size][k])
            samples[name].append(t)
            if k == 0:
                first[name] = img
    out = {"gl_renderer": gl_info()["gl_renderer"], "tetrahedra": vol.n_tets}
    out.update({name: median_row(ts) for name, ts in samples.items()})
    n_frag = fragments_per_frame(base, cams[512][0], tf)
    out["fragments"] = {"per_frame": n_frag,
                        "per_cell": round(n_frag / vol.n_tets, 1),
                        "per_draw_second_millions": round(n_frag / out["hapt"]["draw_ms"] / 1e3, 2)}
    ref = render_reference(vol, cams[512][0], tf)
    mask = ref[..., 3] > 0
    for name in ("hapt", "psi_128", "target_rgba16f"):
        d = first[name][..., :3].astype(np.float64) - ref[..., :3]
        out[name]["psnr_footprint_db"] = round(float(10 * np.log10(1.0 / np.mean(d[mask] ** 2))), 2)
    for r in (base, probe, floor, psi128, f16):
        r.release()
    return out


def _child(frames: int, threads: int | None) -> dict:
    env = dict(os.environ)
    env.pop("LP_NUM_THREADS", None)
    if threads is not None:
        env["LP_NUM_THREADS"] = str(threads)
    code = ("import json, sys; sys.path.insert(0, %r); sys.path.insert(0, %r)\n"
            "import hapt_profile as p\nprint(json.dumps(p.child_frames(%d)))\n"
            % (str(HERE.parent), str(HERE), frames))
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900)
    if res.returncode != 0:
        return {"error": res.stderr[-500:]}
    return json.loads(res.stdout.strip().splitlines()[-1])


def child_frames(frames: int) -> dict:
    from core.render.hapt import HaptRenderer
    from core.volume.camera import Camera
    from core.volume.transfer_function import TransferFunction

    vol = _volume()
    tf = TransferFunction.preset("hapt")
    r = HaptRenderer(vol)
    r.render(Camera.orbit(12.0, 20.0, size=512), tf)
    ts = [timed(lambda c: r.render(c, tf), Camera.orbit(30.0 + 36.0 * k, 20.0, size=512))[1]
          for k in range(frames)]
    r.release()
    return median_row(ts)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--threads", default="1,2,4")
    ap.add_argument("--no-threads", action="store_true")
    args = ap.parse_args(argv)
    load = LoadMonitor()
    out = {"bench": "hapt_profile", "frames": args.frames,
           "utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}
    out.update(in_process(args.frames))
    load.sample()
    if not args.no_threads:
        rows = {}
        for n in [int(x) for x in args.threads.split(",")]:
            rows[f"LP_NUM_THREADS={n}"] = _child(args.frames, n)
            rows.setdefault("default", [])
            rows["default"].append(_child(args.frames, None))  # alternated with each count
            load.sample()
        defaults = rows.pop("default")
        rows["default"] = {k: round(float(np.median([d[k] for d in defaults if k in d])), 1)
                           for k in defaults[0] if not k.startswith("error")}
        out["threads"] = rows
    out.update(load.summary())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
