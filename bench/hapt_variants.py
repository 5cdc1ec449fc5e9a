"""HAPT variants against VTK PT in one run: what each change buys (issue 12 section 2; docs/benchmarks.md).

The protocol of ``bench/hapt_vs_vtk.py`` (same data, TF, views, warm-up, timing boundary, VTK
child with ``SetMultiSamples(0)``), with several HAPT configurations interleaved view by view
with VTK PT, so that each one's ratio to VTK is measured under the same load:

    python bench/hapt_variants.py [PATH] --variant NAME[:KEY=VALUE,...] ... [--frames 10]

A variant's KEY=VALUE pairs are GLSL defines handed to the renderer's ``extra_defines`` (bench
probes and switches of the shaders), except ``integration`` / ``null`` (render arguments) and
``silhouette=0|1`` (the renderer's attribute: orthographic DVR by silhouette or by the fan),
``silhouette_stage=vertex|geometry`` (where the silhouette triangles come from),
``psi_resolution=N`` (a constructor argument), ``blas_products=1`` (the per-frame dot products
of the sort and the near plane as numpy matrix products, as before ``core.volume.camera.dot_rows``:
OpenBLAS's worker thread then spins after each frame's sort; docs/benchmarks.md),
``draw_calls=K`` (the renderer's attribute: a vertex-stage frame in K flushed draw calls over
consecutive ranges of the sorted cells; 1: one draw), ``no_flush=1`` (those calls without the
``glFlush`` after each) and ``shaders=REV`` (the variant's programs compiled from the
``gpu_shaders/hapt*`` files of git revision REV, the other files as in the working tree: a
before/after of a shader change in one process).
Environment variables (``LP_NUM_THREADS``) are per process: run the bench once per setting.
``--variant hapt`` (no pairs) is the renderer as shipped. Image error of each variant against
``core.volume.reference`` on the first view (footprint PSNR, RGB over black); ``--reference-cache
FILE.npy`` keeps the reference image between runs (it depends on the data, view and TF only).
Prints one JSON line: per variant the medians of frame / draw / sort / CPU ms, the frame-rate
ratio variant / VTK PT (ratio of medians and median of per-view ratios) and the PSNR.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

from bench_common import LoadMonitor, interleaved, median_row, vtk_ratios  # noqa: E402
from hapt_vs_vtk import psnr, scene  # noqa: E402

RENDER_KEYS = ("integration", "null")
#: bench switches handled here
SWITCHES = ("blas_products", "no_flush")
#: bench switches that take a word
WORD_SWITCHES = ("shaders",)
#: renderer attributes a variant may set (0 / 1)
ATTRIBUTES = ("silhouette",)
#: renderer attributes a variant may set to a word
WORD_ATTRIBUTES = ("silhouette_stage",)
#: renderer attributes a variant may set to an integer
INT_ATTRIBUTES = ("draw_calls",)
#: HaptRenderer constructor arguments a variant may set (integers)
CONSTRUCTOR = ("psi_resolution",)


def parse_variant(text: str):
    name, _, rest = text.partition(":")
    defines, render_kw, attributes, constructor = {}, {}, {}, {}
    for pair in filter(None, rest.split(",")):
        key, _, value = pair.partition("=")
        if key in SWITCHES:
            render_kw[key] = bool(int(value))
        elif key in WORD_SWITCHES:
            render_kw[key] = value
        elif key in RENDER_KEYS:
            render_kw[key] = value
        elif key in ATTRIBUTES:
            attributes[key] = bool(int(value))
        elif key in WORD_ATTRIBUTES:
            attributes[key] = value
        elif key in INT_ATTRIBUTES:
            attributes[key] = int(value)
        elif key in CONSTRUCTOR:
            constructor[key] = int(value)
        else:
            defines[key] = value or 1
    return name, defines, render_kw, attributes, constructor


def _blas_products():
    """The matrix-product versions of the per-frame dot products (before ``dot_rows``), to be
    patched in around one render: (module, name, function) triples."""
    import core.render.hapt as hapt
    from core.render.hapt_sort import depth_order
    from core.volume.camera import Camera

    def centroid_order_fast(centroids, camera):
        c = np.asarray(centroids, dtype=np.float32)
        if camera.is_perspective:
            d = c - camera.eye.astype(np.float32)
            return depth_order(-np.einsum("ij,ij->i", d, d))
        return depth_order(c @ (-camera.view_direction).astype(np.float32))

    def near_distances(self, points):
        plane = self.near_plane()
        return np.asarray(points, dtype=np.float64) @ plane[:3] + plane[3]

    return [(hapt, "centroid_order_fast", centroid_order_fast), (Camera, "near_distances", near_distances)]


def _shaders_at(rev: str, into: Path):
    """``core.render.hapt.load_program`` reading the HAPT shaders of git revision ``rev`` (written
    into the folder ``into``): a (module, name, function) patch."""
    import functools

    import core.render.hapt as hapt
    from hapt_iso_fragment import baseline_shaders

    baseline_shaders(rev, into)
    return [(hapt, "load_program", functools.partial(hapt.load_program, directory=into))]


def _render(r, tf, kw, scratch: Path):
    """``render(cam)`` of one variant: ``r.render`` with the variant's render arguments, and the
    ``blas_products`` and ``shaders`` switches patched in for the call."""
    kw = dict(kw)
    patches = _blas_products() if kw.pop("blas_products", False) else []
    if kw.pop("no_flush", False):  # the draw calls of a frame without the flush after each
        import core.gpu

        patches.append((core.gpu, "gl_flush", lambda: None))
    if "shaders" in kw:
        rev = kw.pop("shaders")
        patches += _shaders_at(rev, scratch / f"shaders-{len(list(scratch.iterdir()))}")

    def render(cam):
        saved = [(obj, name, getattr(obj, name)) for obj, name, _ in patches]
        for obj, name, fn in patches:
            setattr(obj, name, fn)
        try:
            return r.render(cam, tf, **kw)
        finally:
            for obj, name, fn in saved:
                setattr(obj, name, fn)
    return render


def build_variants(vol, tf, texts, scratch: Path):
    """The renderers of the ``--variant`` texts: ``(variants, renders)``, name -> (HaptRenderer,
    render arguments) and name -> ``render(cam)``; ``scratch``: a folder for ``shaders=REV``."""
    from core.render.hapt import HaptRenderer

    variants = {}
    for text in texts:
        name, defines, render_kw, attributes, constructor = parse_variant(text)
        r = HaptRenderer(vol, **constructor)
        r.extra_defines = defines
        for key, value in attributes.items():
            setattr(r, key, value)
        variants[name] = (r, render_kw)
    return variants, {name: _render(r, tf, kw, scratch) for name, (r, kw) in variants.items()}


def release_variants(variants: dict, scratch: Path) -> None:
    """Release the renderers of :func:`build_variants` and remove its scratch folder."""
    for r, _ in variants.values():
        r.release()
    shutil.rmtree(scratch, ignore_errors=True)


def variant_parser(description: str, rounds: int) -> argparse.ArgumentParser:
    """The command line the variant benches share: PATH, --q, --field, --size, --frames,
    --rounds (default ``rounds``), --variant (repeated)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("path", nargs="?", default=None)
    ap.add_argument("--q", default=None)
    ap.add_argument("--field", default=None)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=rounds)
    ap.add_argument("--variant", action="append", default=None)
    return ap


def main(argv=None):
    ap = variant_parser(__doc__.splitlines()[0], rounds=1)
    ap.add_argument("--reference-cache", default=None)
    ap.add_argument("--no-vtk", action="store_true")
    args = ap.parse_args(argv)

    from core.gpu import gl_info

    vol, tf, cams, warm_cam, out, vtk_proc = scene("hapt_variants", args)
    load = LoadMonitor()
    scratch = Path(tempfile.mkdtemp(prefix="hapt_variants_"))
    variants, renders = build_variants(vol, tf, args.variant or ["hapt"], scratch)
    samples, per_view, images = interleaved(renders, cams, warm_cam, vtk_proc, rounds=args.rounds, load=load)
    images.pop("vtk_pt", None)
    out.update(load.summary())
    out["gl_renderer"] = gl_info()["gl_renderer"]
    for name, ts in samples.items():
        if ts:
            out[name] = median_row(ts)
    if vtk_proc is not None:
        vtk_proc.close()
        for name in renders:
            out[name].update(vtk_ratios(out[name], out["vtk_pt"], per_view[name]))
    cache = Path(args.reference_cache) if args.reference_cache else None
    if cache is not None and cache.is_file():
        ref = np.load(cache)
    else:
        from core.volume.reference import render_reference

        ref = render_reference(vol, cams[0], tf)
        if cache is not None:
            np.save(cache, ref)
    mask = ref[..., 3] > 0
    for name, img in images.items():
        if "null" in variants[name][1] or "FRAGMENT_FLOOR" in variants[name][0].extra_defines:
            continue
        out[name]["psnr_footprint_db"] = psnr(img[..., :3], ref[..., :3], mask)
    release_variants(variants, scratch)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
