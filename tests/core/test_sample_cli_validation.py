"""``python -m core.sample``: parameters are validated before any work (issue 11: ``--depth nan``
wrote NaN vertices and exited 0, ``--order 200`` ran 60 s into an overflow, ``--grid 100000`` died
in a 74.5 GiB MemoryError, a corrupted space .npz gave a 38-line traceback).  Every bad input is
exit status 2 and one stderr line that names the file or the parameter."""
from __future__ import annotations

import contextlib
import io
import os
import sys
import time
import zipfile

import numpy as np
import pytest

from core.sample.__main__ import main

sys.path.insert(0, os.path.dirname(__file__))
from hostile_meshes import icosphere, write_obj  # noqa: E402


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue().strip().splitlines()


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli")
    mesh = folder / "sphere.obj"
    write_obj(mesh, *icosphere(3))
    space = folder / "sphere.npz"
    rc, _, err = _run(["build", mesh, "--out", space])
    assert rc == 0, err
    return folder, mesh, space


@pytest.mark.parametrize("flag,value,words", [("--grid", 100000, "grid must be in [2, 64]"),
                                              ("--order", 200, "order must be in [0, 24]"),
                                              ("--radius", "nan", "radius must be"),
                                              ("--radius", 1.5, "radius must be"),
                                              ("--threads", 0, "threads must be in [1, 256]")])
def test_build_parameters_rejected_before_reading(built, flag, value, words):
    folder, mesh, _ = built
    t0 = time.perf_counter()
    rc, out, err = _run(["build", mesh, "--out", folder / "x.npz", flag, value])
    assert rc == 2 and out == "" and len(err) == 1, err
    assert err[0].startswith("error: ") and words in err[0] and str(mesh) in err[0], err
    assert time.perf_counter() - t0 < 5  # no work was started
    assert not (folder / "x.npz").exists()


def test_build_output_folder_checked_first(built, tmp_path):
    _, mesh, _ = built
    for out, words in ((tmp_path / "missing" / "x.npz", "does not exist"),
                       (tmp_path, "is a folder")):
        rc, _, err = _run(["build", mesh, "--out", out])
        assert rc == 2 and len(err) == 1 and words in err[0] and str(out) in err[0], err


@pytest.mark.parametrize("extra,words", [(["--apply", "crater", "--depth", "nan"], "--depth"),
                                         (["--apply", "crater", "--depth", "inf"], "--depth"),
                                         (["--apply", "crater", "--crater-radius", "0"],
                                          "--crater-radius"),
                                         (["--apply", "uv", "--region-radius", "-1"],
                                          "--region-radius"),
                                         (["--apply", "uv", "--threshold", "nan"], "--threshold"),
                                         (["--apply", "uv", "--k", "0"], "--k"),
                                         (["--apply", "edit"], "--edited")])
def test_propagate_parameters_rejected(built, extra, words):
    folder, mesh, space = built
    out = folder / "out.obj"
    rc, stdout, err = _run(["propagate", mesh, space, "--vertex", 0, "--out", out] + extra)
    assert rc == 2 and stdout == "" and len(err) == 1 and words in err[0], err
    assert str(mesh) in err[0]
    assert not out.exists()  # nothing written: no NaN vertices


def test_query_threshold_nan_rejected(built):
    _, mesh, space = built
    rc, _, err = _run(["query", mesh, space, "--vertex", 0, "--threshold", "nan"])
    assert rc == 2 and len(err) == 1 and "--threshold" in err[0]


def _corruptions(space, folder):
    """Damaged copies of a good space file: (path, what)."""
    raw = space.read_bytes()
    cases = []
    p = folder / "truncated.npz"
    p.write_bytes(raw[: len(raw) // 2])
    cases.append(p)
    p = folder / "garbage.npz"
    p.write_bytes(os.urandom(4096))
    cases.append(p)
    p = folder / "flipped.npz"  # bytes flipped inside a member: CRC / header errors
    b = bytearray(raw)
    for k in range(2000, len(b), 997):
        b[k] ^= 0xFF
    p.write_bytes(bytes(b))
    cases.append(p)
    data = dict(np.load(space))
    p = folder / "faces_out_of_range.npz"
    bad = dict(data, faces=data["faces"] + 10 ** 6)
    np.savez(p, **bad)
    cases.append(p)
    p = folder / "short_heightmaps.npz"
    np.savez(p, **dict(data, heightmaps=data["heightmaps"][:5]))
    cases.append(p)
    p = folder / "not_a_space.npz"
    np.savez(p, x=np.zeros(3))
    cases.append(p)
    p = folder / "member_missing.npz"
    with zipfile.ZipFile(space) as src, zipfile.ZipFile(p, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("descriptors"):
                dst.writestr(item, src.read(item))
    cases.append(p)
    return cases


def test_corrupted_space_files_one_line(built):
    folder, mesh, space = built
    for bad in _corruptions(space, folder):
        for argv in (["query", mesh, bad, "--vertex", 0, "--k", 2],
                     ["propagate", mesh, bad, "--vertex", 0, "--k", 2, "--apply", "crater",
                      "--out", folder / "c.obj"]):
            rc, out, err = _run(argv)
            assert rc == 2 and out == "" and len(err) == 1, (bad.name, err)
            assert str(bad) in err[0] and err[0].startswith("error: "), (bad.name, err)
