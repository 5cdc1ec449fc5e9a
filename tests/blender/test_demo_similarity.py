"""tools/demo_similarity.py end to end (the `make demo` similarity part) with the installed extension.

Expectations are independent of SAMPLE: bumpy-cube has one bump per cube face (6; the tips are found
geometrically by the demo's own check, as in test_similarity.py), so Select Similar must find the 5
others; the pictures are checked for what a reader must see (blue and red in the similarity
colouring, the colour grid on the bumps), the saved .blend for the propagated UV map and material."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
Image = pytest.importorskip("PIL.Image")

ROOT = Path(__file__).resolve().parents[2]
MODULE = "bl_ext.user_default.volsample"



def _demo():
    spec = importlib.util.spec_from_file_location("demo_similarity", ROOT / "tools" / "demo_similarity.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _rgb(path):
    return np.asarray(Image.open(path).convert("RGB"), dtype=np.float64) / 255.0


def test_demo_writes_blend_and_pictures(extension, tmp_path):
    result = _demo().run(tmp_path, MODULE, docs_images=None)
    assert result["bumps_in_mesh"] == 6
    assert result["regions_found"] == 5
    assert result["centres_on_distinct_bump_tips"] == 6  # one selected centre on every bump tip
    assert result["bumps_moved"] == 6  # the exemplar's edit reached every bump
    assert np.allclose(result["bump_tip_displacements"], result["lift"], rtol=0.05)
    for name in ("similarity_demo.png", "similarity_uvs.png", "sample_similarity.png",
                 "similarity_demo.blend"):
        assert (tmp_path / name).is_file(), name

    # similarity colouring: the blue -> red ramp is visible (an unset active colour renders black)
    img = _rgb(tmp_path / "sample_similarity.png")
    assert img.shape == (720, 960, 3)
    blue = (img[..., 2] > 0.5) & (img[..., 0] < 0.3)
    red = (img[..., 0] > 0.5) & (img[..., 2] < 0.3)
    assert blue.mean() > 0.005 and red.mean() > 0.005

    # textured renders: saturated grid colours on the bumps, the rest clay grey / white background
    for name in ("similarity_uvs.png", "similarity_demo.png"):
        img = _rgb(tmp_path / name)
        saturation = img.max(axis=2) - img.min(axis=2)
        assert (saturation > 0.1).mean() > 0.02, name  # clay and background: < 0.03

    # the saved file: the propagated UV map, the grid material on exactly the UV'd faces
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "similarity_demo.blend"))
    mesh = bpy.data.objects["bumpy-cube"].data
    assert "Bumps" in mesh.uv_layers and len(mesh.materials) == 2
    mat = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("material_index", mat)
    assert int((mat == 1).sum()) == result["grid_faces"] > 0
    uv = np.empty(len(mesh.loops) * 2, dtype=np.float32)
    mesh.uv_layers["Bumps"].data.foreach_get("uv", uv)
    uv = uv.reshape(-1, 2)
    starts = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", starts)
    corner_face = np.repeat(np.arange(len(mesh.polygons)), np.diff(np.append(starts, len(mesh.loops))))
    inside = uv[mat[corner_face] == 1]
    # the exemplar's disc parameterization, mapped to [0, 1]^2: every grid corner inside the disc
    assert np.all(np.linalg.norm(inside - 0.5, axis=1) <= 0.5 + 1e-3)
