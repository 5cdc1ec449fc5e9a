"""Blender test harness: the extension is built with Blender's own tool, validated, and installed
from its zip into the scratch user folder with ``package_install_files`` -- exactly as a user
installs it -- then enabled. Torn down (disabled and removed) at the end of the session."""
from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")

ROOT = Path(__file__).resolve().parents[2]
EXT_ID = "volsample"
MODULE = f"bl_ext.user_default.{EXT_ID}"


def _blender_ext(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "tools" / "blender_ext.py"), *args],
                          capture_output=True, text=True, check=False)


@pytest.fixture(scope="session")
def extension_zip(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ext-build")
    res = _blender_ext("build", "--source-dir", str(ROOT), "--output-dir", str(out))
    assert res.returncode == 0, res.stdout + res.stderr
    zips = list(out.glob("*.zip"))
    assert len(zips) == 1, res.stdout
    res = _blender_ext("validate", str(zips[0]))
    assert res.returncode == 0 and "Success" in res.stdout, res.stdout + res.stderr
    return zips[0]


@pytest.fixture(scope="session")
def extension(extension_zip):
    """The installed and enabled extension module (``bl_ext.user_default.volsample``)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.extensions.package_install_files(
        filepath=str(extension_zip), repo="user_default", enable_on_install=True)
    assert result == {"FINISHED"}, result
    assert MODULE in bpy.context.preferences.addons.keys(), list(bpy.context.preferences.addons.keys())
    module = importlib.import_module(MODULE)
    yield module
    bpy.ops.preferences.addon_disable(module=MODULE)
    bpy.ops.extensions.package_uninstall(repo_index=_user_repo_index(), pkg_id=EXT_ID)


def _user_repo_index() -> int:
    repos = bpy.context.preferences.extensions.repos
    return next(i for i, r in enumerate(repos) if r.module == "user_default")


@pytest.fixture
def clean_scene(extension):
    """An empty scene for each test (the extension stays enabled)."""
    for coll in (bpy.data.objects, bpy.data.meshes, bpy.data.images):
        for item in list(coll):
            coll.remove(item)
    yield bpy.context.scene
