"""`make demo`: the main job on sample_data/, results in out/.

Runs in one Python process with bpy (background Blender):
1. installs the extension zip built by Blender's tool and enables it, as a user would;
2. volume data: the summary of every sample volume (out/volume_info.json);
3. volume preview: HAPT of the blunt fin, IPTINT iso-surfaces of neghip (out/volume_*.png);
4. SAMPLE: the bumpy cube's dual space and a UV map propagated to every bump
   (out/sample_bumpy_uv.obj);
5. Blender scenes made through the installed extension's operators (out/*.blend + pictures).
Prints where each result is. HOME and Blender's user folders are sandboxed by the Makefile.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import time
from pathlib import Path

import bpy  # noqa: F401  (first: bpy before pymeshlab)

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))
SAMPLE = ROOT / "sample_data"
EXT_MODULE = "bl_ext.user_default.volsample"

#: (label, file, load options) of the sample volumes.
VOLUMES = [
    ("blunt fin (PLOT3D)", "bluntfinxyz.bin", {}),
    ("SPX (legacy VTK)", "spx.vtk", {}),
    ("tetraMesh (legacy VTK)", "tetraMesh.vtk", {}),
    ("hexa (legacy VTK hexahedra)", "hexa.vtk", {}),
    ("neghip (NRRD)", "neghip.nhdr", {}),
]


def install_extension(zip_path: Path) -> str:
    for repo_index, repo in enumerate(bpy.context.preferences.extensions.repos):
        if repo.module == "user_default" and EXT_MODULE in bpy.context.preferences.addons:
            bpy.ops.preferences.addon_disable(module=EXT_MODULE)
            bpy.ops.extensions.package_uninstall(repo_index=repo_index, pkg_id="volsample")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.extensions.package_install_files(
        filepath=str(zip_path), repo="user_default", enable_on_install=True)
    if result != {"FINISHED"} or EXT_MODULE not in bpy.context.preferences.addons:
        raise SystemExit(f"could not install {zip_path}: {result}")
    importlib.import_module(EXT_MODULE)
    return EXT_MODULE


def volume_info(out: Path) -> dict:
    from core.volume.io import load_volume

    infos = {}
    for label, name, opts in VOLUMES:
        vol = load_volume(SAMPLE / name, **opts)
        tets = vol if hasattr(vol, "tets") else vol.to_tets()
        info = tets.info()
        info["kind"] = type(vol).__name__
        infos[label] = info
        print(f"  {label}: {info['vertices']:,} vertices, {info['tetrahedra']:,} tetrahedra "
              f"({info['degenerate_removed']} degenerate removed), scalars {info['scalar_range']}")
    (out / "volume_info.json").write_text(json.dumps(infos, indent=1))
    return {"volume_info": str(out / "volume_info.json")}


def volume_previews(out: Path) -> dict:
    from core.render.hapt import render_hapt
    from core.render.ptint import render_ptint
    from core.volume.camera import Camera
    from core.volume.cli_render import save_png
    from core.volume.io import load_tet_volume
    from core.volume.transfer_function import TransferFunction

    vol = load_tet_volume(SAMPLE / "bluntfinxyz.bin").normalized()
    cam = Camera.orbit(30, 20, size=512)
    tf = TransferFunction.preset("hapt")
    written = {}
    img, t = render_hapt(vol, cam, tf)
    save_png(out / "volume_hapt.png", img)
    written["volume_hapt"] = str(out / "volume_hapt.png")
    print(f"  HAPT blunt fin 512x512: {t.get('frame_ms', float('nan')):.0f} ms")
    # IPTINT: two gradient-lit iso-surfaces of neghip (thesis 3.3)
    neghip = load_tet_volume(SAMPLE / "neghip.nhdr").normalized()
    iso = [(60.0, (1.0, 0.85, 0.4, 0.35)), (140.0, (0.3, 0.6, 1.0, 1.0))]
    img, t = render_ptint(neghip, cam, tf, variant="iptint", iso=iso, iso_units="data", iso_only=True)
    save_png(out / "volume_iptint.png", img)
    written["volume_iptint"] = str(out / "volume_iptint.png")
    print(f"  IPTINT neghip iso-surfaces 60 and 140 ({neghip.n_tets:,} tets): "
          f"{t.get('frame_ms', float('nan')):.0f} ms")
    return written


def sample_uv(out: Path) -> dict:
    from core.sample.__main__ import main as sample_main

    mesh = SAMPLE / "bumpy-cube.obj"
    space = out / "bumpy-cube.space.npz"
    rc = sample_main(["build", str(mesh), "--out", str(space)])
    if rc:
        raise SystemExit(f"core.sample build failed ({rc})")
    import trimesh
    import numpy as np

    m = trimesh.load(mesh, force="mesh", process=False)
    # Exemplar: the vertex farthest out along +z (a bump's tip on the +z face).
    tip = int(np.argmax(m.vertices[:, 2]))
    # Region of 10% of the diagonal: the whole bump around the tip (eps, the descriptor's disc,
    # is 2.5%).
    rc = sample_main(["propagate", str(mesh), str(space), "--vertex", str(tip), "--apply", "uv",
                      "--region-radius", "0.1", "--out", str(out / "sample_bumpy_uv.obj")])
    if rc:
        raise SystemExit(f"core.sample propagate failed ({rc})")
    return {"sample_bumpy_uv": str(out / "sample_bumpy_uv.obj")}


def blender_scenes(out: Path, ext: str) -> dict:
    written = {}
    for name in ("demo_similarity", "demo_volume"):
        mod = importlib.import_module(name)
        bpy.ops.wm.read_homefile(use_empty=True)  # a fresh scene each; preferences (the extension) stay
        if ext not in bpy.context.preferences.addons:
            raise SystemExit(f"{ext} was disabled by resetting the scene")
        written.update(mod.run(out, ext))
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--zip", required=True, type=Path)
    ap.add_argument("--out", default="out", type=Path)
    args = ap.parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    written = {}
    print(f"VolSample demo: installing {args.zip.name} into background Blender {bpy.app.version_string}")
    ext = install_extension(args.zip.resolve())
    print("1/4 sample volumes")
    written.update(volume_info(out))
    print("2/4 volume previews")
    written.update(volume_previews(out))
    print("3/4 SAMPLE on the bumpy cube")
    written.update(sample_uv(out))
    print("4/4 Blender scenes through the extension's operators")
    written.update(blender_scenes(out, ext))
    print(f"done in {time.perf_counter() - t0:.0f} s; results in {out}:")
    for key, value in written.items():
        is_path = isinstance(value, (str, Path)) and os.path.exists(value)
        print(f"  {key}: {os.path.relpath(value) if is_path else value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
