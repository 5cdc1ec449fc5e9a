"""Mesh files for SAMPLE (core/sample/mesh_files.py): strips, n-gons, STL counts, PLY headers.

Expectations come from how the files were written (the generator's own triangles), never from
reading them back with the code under test."""
from __future__ import annotations

import os
import sys

import numpy as np
import pytest

from core.sample.mesh_files import MeshError, fan_triangles, load_mesh, triangle_strips

sys.path.insert(0, os.path.dirname(__file__))
from hostile_meshes import icosphere, write_ply, write_stl_binary  # noqa: E402


def _same_triangles(a, b):
    """Same triangles with the same winding (cyclic rotations allowed), in any order."""
    def canon(t):
        t = np.asarray(t, np.int64)
        k = np.argmin(t, axis=1)
        rolled = np.stack([np.roll(row, -s) for row, s in zip(t, k)])
        return sorted(map(tuple, rolled))

    return canon(a) == canon(b)


def test_triangle_strips_decode_a_grid_with_one_winding():
    n = 5
    grid = np.arange(n * n).reshape(n, n)
    strips, expected = [], []
    for r in range(n - 1):
        strip = []
        for c in range(n):
            strip += [grid[r, c], grid[r + 1, c]]
        strips += strip + [-1]
        for c in range(n - 1):  # the quad (r, c) as the strip gives it: (a, b, d) and (b, e, d)
            a, b, d, e = grid[r, c], grid[r + 1, c], grid[r, c + 1], grid[r + 1, c + 1]
            expected += [(a, b, d), (b, e, d)]
    tri = triangle_strips([strips])
    assert _same_triangles(tri, expected)
    # stitching triangles (repeated vertices) are dropped; a strip shorter than 3 gives nothing
    assert len(triangle_strips([[0, 1, 2, 2, 3, 4]])) == 2
    assert len(triangle_strips([[0, 1], [-1], []])) == 0


def test_fan_triangles_of_mixed_polygons():
    tri = fan_triangles([[0, 1, 2], [3, 4, 5, 6], [7, 8, 9, 10, 11], [1, 2]])
    assert _same_triangles(tri, [(0, 1, 2), (3, 4, 5), (3, 5, 6), (7, 8, 9), (7, 9, 10),
                                 (7, 10, 11)])


def test_ply_strips_ascii_and_binary(tmp_path):
    k = 6
    gx, gy = np.meshgrid(np.arange(k, dtype=float), np.arange(k, dtype=float))
    v = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(k * k)])
    strip = []
    for r in range(k - 1):
        for c in range(k):
            strip += [r * k + c, (r + 1) * k + c]
        strip.append(-1)
    for binary in (False, True):
        path = tmp_path / f"strips_{binary}.ply"
        write_ply(path, v, strips=[strip[:-1]], binary=binary)
        rv, rf = load_mesh(path)
        np.testing.assert_array_equal(rv, v.astype(np.float32))
        assert _same_triangles(rf, triangle_strips([strip]))
        # one winding: every triangle's normal points the same way (+z for this strip order)
        n = np.cross(rv[rf[:, 1]] - rv[rf[:, 0]], rv[rf[:, 2]] - rv[rf[:, 0]])
        assert len(rf) == 2 * (k - 1) ** 2 and np.all(np.sign(n[:, 2]) == np.sign(n[0, 2]))


def test_off_with_comments_colours_and_ngons(tmp_path):
    path = tmp_path / "mixed.off"
    path.write_text("OFF # a comment\n# another\n5 2 0\n0 0 0\n1 0 0\n1 1 0 0.5 0.5 0.5\n0 1 0\n"
                    "2 2 1\n4 0 1 2 3 255 0 0\n3 1 4 2\n")
    v, f = load_mesh(path)
    assert v.shape == (5, 3) and _same_triangles(f, [(0, 1, 2), (0, 2, 3), (1, 4, 2)])
    path.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n")
    with pytest.raises(MeshError, match="says 4 vertices but lists 3"):
        load_mesh(path)
    path.write_text("OFF\n30 10 0\n0 0 0\n")
    with pytest.raises(MeshError, match="declares 30 vertices and 10 faces"):
        load_mesh(path)


def test_stl_count_must_match_the_size(tmp_path):
    v, f = icosphere(1)
    good = tmp_path / "good.stl"
    write_stl_binary(good, v, f)
    rv, rf = load_mesh(good)
    assert len(rf) == len(f)
    np.testing.assert_allclose(rv[rf], v[f].astype(np.float32))
    for count in (0, len(f) - 1, len(f) + 1, 2 ** 32 - 1):
        bad = tmp_path / f"bad_{count}.stl"
        write_stl_binary(bad, v, f, count=count)
        with pytest.raises(MeshError) as err:
            load_mesh(bad)
        msg = str(err.value)
        assert str(bad) in msg and f"says {count} triangles" in msg and f"room for {len(f)}" in msg
    tiny = tmp_path / "tiny.stl"
    tiny.write_bytes(b"x" * 40)
    with pytest.raises(MeshError, match="too short for a binary STL"):
        load_mesh(tiny)


def test_ply_header_checked_against_the_file_size(tmp_path):
    path = tmp_path / "huge.ply"
    path.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\n"
                     b"property float x\nproperty float y\nproperty float z\nend_header\n"
                     + b"\0" * 120)
    with pytest.raises(MeshError, match="needs at least 48000000000 bytes"):
        load_mesh(path)
    v, f = icosphere(1)
    ok = tmp_path / "ok.ply"
    write_ply(ok, v, faces=f, binary=True)
    rv, rf = load_mesh(ok)
    np.testing.assert_array_equal(rf, f)
    np.testing.assert_allclose(rv, v, atol=1e-6)


def test_far_mesh_collapsed_to_float32_says_why():
    """A unit sphere 1e8 from the origin stored as float32 (Blender's positions) has no triangle
    left: the message says it is the distance from the origin."""
    from core.sample.mesh import clean_mesh

    v, f = icosphere(2)
    far = (v + 1e8).astype(np.float32).astype(np.float64)
    with pytest.raises(MeshError, match="from the origin"):
        clean_mesh(far, f)
