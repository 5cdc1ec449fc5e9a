"""Install a release zip (from `make package`) in a bare bpy and use it, as a user's Blender would.

Run with a Python that has only bpy and numpy (`make package-check` makes such a venv): the
extension's dependencies must then come from the wheels inside the zip, which Blender unpacks
into the extension's own site-packages on install. The script renders a small volume with HAPT
and builds the dual space of a small mesh through the installed extension's core, and prints one
JSON line. HOME and Blender's user folders must point at a scratch folder (the Makefile does it).
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import sys
import time

import bpy


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("zip")
    args = ap.parse_args(argv)
    for name in ("moderngl", "scipy", "trimesh", "pymeshlab", "meshio", "embreex", "xatlas"):
        if importlib.util.find_spec(name) is not None:
            raise SystemExit(f"{name} is importable before the install: run this in a bare bpy venv")
    t0 = time.perf_counter()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.extensions.package_install_files(filepath=args.zip, repo="user_default",
                                                      enable_on_install=True)
    installed_s = time.perf_counter() - t0
    mod = "bl_ext.user_default.volsample"
    if result != {"FINISHED"} or mod not in bpy.context.preferences.addons:
        raise SystemExit(f"{args.zip}: install failed ({result})")
    import numpy as np

    core = importlib.import_module(f"{mod}.core")
    for sub in ("volume.camera", "volume.model", "volume.transfer_function", "render.hapt",
                "sample.dual_space"):
        importlib.import_module(f"{mod}.core.{sub}")
    # a 4x4x4 grid volume, HAPT, 64 x 64
    grid = core.volume.model.RegularVolume((4, 4, 4), (1, 1, 1), (0, 0, 0), np.arange(64.0)).to_tets()
    image, _ = core.render.hapt.render_hapt(grid.normalized(), core.volume.camera.Camera.orbit(size=64),
                                            core.volume.transfer_function.TransferFunction.preset("hapt"))
    # a small sphere-like mesh through the SAMPLE build (embree, pymeshlab, scipy)
    u, v = np.meshgrid(np.linspace(0, np.pi, 24)[1:-1], np.linspace(0, 2 * np.pi, 48, endpoint=False))
    pts = np.stack([np.sin(u) * np.cos(v), np.sin(u) * np.sin(v), np.cos(u)], -1).reshape(-1, 3)
    pts = np.vstack([pts, [[0, 0, 1], [0, 0, -1]]])
    from scipy.spatial import ConvexHull  # from the bundled wheel

    faces = ConvexHull(pts).simplices
    space = core.sample.dual_space.DualSpace.build(pts, faces)
    print(json.dumps({
        "zip": args.zip, "install_s": round(installed_s, 1), "python": sys.version.split()[0],
        "blender": bpy.app.version_string, "hapt_alpha_max": float(image[..., 3].max()),
        "dual_space_vertices": int(space.n_vertices),
        "modules_from": {n: importlib.import_module(n).__file__ for n in ("moderngl", "scipy", "pymeshlab")},
    }))
    return 0 if image[..., 3].max() > 0 and space.n_vertices == len(pts) else 1


if __name__ == "__main__":
    raise SystemExit(main())
