"""Time series from numbered files (core.volume.io.sequence), without Blender: finding the
numbered files, ordering, naming, and one series on one mesh or grid when the files share it."""
from __future__ import annotations

import numpy as np
import pytest

from core.volume.io import load_tet_volume
from core.volume.io.sequence import load_series, natural_key, numbered_sequence, series_name
from core.volume.model import RegularVolume, TetVolume, VolumeError


def _off(path, positions, tets, scalars):
    lines = [f"{len(positions)} {len(tets)}"]
    lines += [f"{x!r} {y!r} {z!r} {v!r}" for (x, y, z), v in zip(positions.tolist(), scalars.tolist())]
    lines += [" ".join(map(str, t)) for t in tets.tolist()]
    path.write_text("\n".join(lines) + "\n")


CUBE_P = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
CUBE_T = np.array([[0, 1, 2, 3], [1, 2, 3, 4]])


def test_numbered_sequence_finds_the_siblings_in_numeric_order(tmp_path):
    for n in ("blob_9.vtk", "blob_10.vtk", "blob_2.vtk", "blob_2.vtu", "blobx_3.vtk", "other.vtk"):
        (tmp_path / n).write_text("")
    got = numbered_sequence(tmp_path / "blob_10.vtk")
    assert [p.rsplit("/", 1)[1] for p in got] == ["blob_2.vtk", "blob_9.vtk", "blob_10.vtk"]
    assert numbered_sequence(tmp_path / "other.vtk") == [str(tmp_path / "other.vtk")]
    assert numbered_sequence(tmp_path / "gone" / "f_1.vtk") == [str(tmp_path / "gone" / "f_1.vtk")]
    assert sorted(["f10", "f2", "F1"], key=natural_key) == ["F1", "f2", "f10"]
    assert series_name(["/d/blob_000.vtk", "/d/blob_001.vtk"]) == "blob"
    assert series_name(["/d/blob_000.vtk"]) == "blob_000"
    assert series_name(["/d/007.vtk", "/d/008.vtk"]) == "007" and series_name([]) == "Volume"


def test_files_on_one_mesh_become_one_series(tmp_path):
    files = []
    for k in range(3):
        f = tmp_path / f"s_{k}.off"
        _off(f, CUBE_P, CUBE_T, np.arange(5.0) * (k + 1))
        files.append(f)
    volumes, series = load_series(files)
    assert len(volumes) == 1 and isinstance(series.mesh, TetVolume) and len(series) == 3
    assert series.scalar_range == (0.0, 12.0)
    np.testing.assert_array_equal(series.frame(2).scalars, np.arange(5.0) * 3)
    one, none = load_series(files[:1])
    assert none is None and len(one) == 1 and np.array_equal(one[0].scalars, volumes[0].scalars)
    _off(tmp_path / "s_1.off", CUBE_P * 2, CUBE_T, np.arange(5.0))  # another mesh in the middle
    volumes, series = load_series(files)
    assert series.mesh is None and len(volumes) == 3 and len(series) == 3
    np.testing.assert_allclose(series.frame(1).positions, CUBE_P * 2)


def test_grids_stay_grids_in_a_series(tmp_path):
    files = []
    for k in range(2):
        f = tmp_path / f"g_{k}.raw"
        (np.arange(24, dtype=np.uint8) * (k + 1)).tofile(f)
        files.append(f)
    volumes, series = load_series(files, dims=(4, 3, 2))
    assert isinstance(series.mesh, RegularVolume) and series.scalar_range == (0.0, 46.0)
    frame = series.frame(1)
    assert isinstance(frame, RegularVolume) and frame.scalars[-1] == 46.0
    np.testing.assert_array_equal(frame.to_tets().scalars, frame.scalars)  # tets only on request
    off = tmp_path / "g_9.off"
    _off(off, CUBE_P, CUBE_T, np.arange(5.0))
    with pytest.raises(VolumeError, match=r"g_9\.off: a tetrahedral mesh, but .*g_0\.raw is a regular grid"):
        load_series([files[0], off], dims=(4, 3, 2))


def test_curvilinear_files_are_split(tmp_path):
    from pathlib import Path

    xyz = Path(__file__).resolve().parents[2] / "sample_data" / "bluntfinxyz.bin"
    with pytest.warns(UserWarning, match="trailing bytes"):
        volumes, series = load_series([xyz])
    assert series is None and isinstance(volumes[0], TetVolume)
    with pytest.warns(UserWarning):
        assert volumes[0].n_tets == load_tet_volume(xyz).n_tets
