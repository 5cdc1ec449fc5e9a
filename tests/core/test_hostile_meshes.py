"""Hostile meshes through the SAMPLE command line (issue 11 section 1: the process never aborts).

Every case of tests/core/hostile_meshes.py (open sheets jittered / flat / folded, components of
very different sizes, duplicates, zero-area faces, non-manifold edges, isolated vertices, NaN/inf,
1e-30 and 1e30 scales, a mesh 1e8 from the origin, a single triangle, point clouds, quads and
n-gons, binary STL with a wrong count, PLY triangle strips, broken files) runs in its own
subprocess (tests/core/hostile_driver.py: build, query, threshold query, propagate uv / crater /
edit): the subprocess must exit normally (no signal, no abort), every step must end with status 0
or with status 2 and exactly one stderr line that starts with "error:" and names the file; the
cases the issue says must build do build and query.  Two subprocesses run at a time.

In-process tests then check what the results must be, against independent expectations: the
same mesh at the origin and moved 1e8 away, or scaled by 1e-30 / 1e30, gets the same regions and
the same crater (translation and scale invariance), and the crater moves only vertices inside the
exemplar and target balls (a geometric bound).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
from hostile_meshes import corpus, icosphere, write_case  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DRIVER = Path(__file__).with_name("hostile_driver.py")
CASES = {name: expect for name, _, expect, _ in corpus()}
MUST_BUILD = {name for name, expect in CASES.items() if expect == "ok"}


def _run_case(folder, name):
    case = write_case(str(folder / name), name)
    res = subprocess.run([sys.executable, str(DRIVER), case.path, str(folder / name)], cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    steps = [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]
    return case, res, steps


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile")
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(lambda n: _run_case(folder, n), CASES))
    return {case.name: (case, res, steps) for case, res, steps in runs}


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_mesh_exits_cleanly(results, name):
    case, res, steps = results[name]
    # a native abort is a negative return code (the signal): it must never happen
    assert res.returncode == 0, f"{name}: exit {res.returncode}\n{res.stderr[-2000:]}"
    assert steps and steps[0]["step"] == "build", res.stdout[-2000:]
    for step in steps:
        assert step["rc"] in (0, 2), (name, step)
        if step["rc"] == 2:
            lines = step["stderr"].strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("error: "), (name, step)
            assert case.path in lines[0], (name, step)  # the message names the file
    build = steps[0]
    if case.expect == "ok":
        assert build["rc"] == 0, (name, build["stderr"])
        done = {s["step"]: s["rc"] for s in steps}
        assert done.get("query") == 0 and done.get("query_threshold") == 0, (name, steps)
    elif case.expect == "error":
        assert build["rc"] == 2, (name, build)


def test_hostile_messages_say_what_is_wrong(results):
    """The one-line errors for the broken files say what is wrong, not 'no triangles'."""
    def message(name):
        return results[name][2][0]["stderr"].strip()

    for name in ("stl_count_too_large", "stl_count_too_small"):
        m = message(name)
        assert "binary STL header says" in m and "room for 1280 triangles" in m, m
    assert "point cloud (642 vertices" in message("point_cloud_obj")
    assert "point cloud (642 vertices" in message("point_cloud_ply")
    assert "non-finite" in message("nan_coordinates") and "non-finite" in message("inf_coordinates")
    assert "declares element vertex 1000000000000" in message("huge_header_ply")
    assert "empty file" in message("empty_file")
    assert "out of range" in message("face_index_out_of_range")


def test_strips_and_ngons_read_as_their_triangles(results):
    """PLY strips and OFF n-gons give the triangles of the polygons written (counted from the
    generator: 29 x 29 quads = 1682 triangles; quads_ngons: quads + 1 hexagon)."""
    for name in ("ply_tristrips", "ply_tristrips_binary"):
        build = json.loads(results[name][2][0]["out"])
        assert build["faces"] == 2 * 29 * 29
    obj = json.loads(results["quads_ngons"][2][0]["out"])
    off = json.loads(results["quads_ngons_off"][2][0]["out"])
    assert obj["faces"] == off["faces"] and obj["vertices"] == off["vertices"] == 400


# ------------------------------------------------------------------------ invariance, in process
def _crater(vertices, faces, exemplar, radius, k=3):
    from core.sample.detail import propagate_crater
    from core.sample.dual_space import DualSpace
    from core.sample.propagate import exemplar_region
    from core.sample.query import similar_regions

    space = DualSpace.build(vertices, faces)
    found = similar_regions(space, exemplar, k=k, region_radius=radius)
    region = exemplar_region(space, exemplar, radius=radius)
    _, disp, _ = propagate_crater(space, region, found.centres, radius=0.75 * radius,
                                  depth=-0.3 * radius)
    return space, found, disp


TRANSFORMS = [((1e8, -1e8, 1e8), 1.0), ((0, 0, 0), 1e-30), ((0, 0, 0), 1e30),
              ((5e5, -3e5, 1e5), 1e-2)]


@pytest.fixture(scope="module")
def planted():
    from sample_synthetic import planted_surface

    ps = planted_surface(copies=4, distractors=2, seed=3, spacing=0.4)
    return ps, _crater(ps.vertices, ps.faces, ps.centre_vertices[0], ps.feature_radius)


@pytest.mark.parametrize("offset,scale", TRANSFORMS)
def test_planted_copies_invariant_to_translation_and_scale(planted, offset, scale):
    """The planted sheet at the origin and moved 1e8 / scaled by 1e-30, 1e30, or 1e-2 and moved 6e5: the same
    copies found, the same descriptors, the same crater (times the scale)."""
    ps, (ref_space, ref_found, ref_disp) = planted
    moved = ps.vertices * scale + np.asarray(offset, float)
    space, found, disp = _crater(moved, ps.faces, ps.centre_vertices[0], ps.feature_radius * scale)
    # the reference itself finds the planted copies (ground truth of the generator)
    xy = ps.vertices[ref_found.centres, :2]
    assert np.all(np.linalg.norm(xy[:, None] - ps.centres[None, 1:, :2], axis=2).min(axis=1)
                  < ps.feature_radius)
    assert np.array_equal(found.centres, ref_found.centres)
    # float32 ray casting (a grazing cell may flip between hit and miss): agreement to 1e-3 of
    # the largest descriptor component (measured 1.5e-4 after the 1e8 move)
    np.testing.assert_allclose(space.descriptors, ref_space.descriptors, rtol=0,
                               atol=1e-3 * np.abs(ref_space.descriptors).max())
    assert space.eps == pytest.approx(ref_space.eps * scale, rel=1e-5)  # the input itself rounds
    np.testing.assert_allclose(disp / scale, ref_disp, atol=1e-4 * np.abs(ref_disp).max())


@pytest.mark.parametrize("offset,scale", TRANSFORMS)
def test_crater_on_a_far_sphere_moves_only_its_regions(offset, scale):
    """Issue 11: a sphere moved 1e8 from the origin got a crater that moved 2,022 of its 2,562
    vertices.  Only vertices inside the exemplar ball and the target balls may move, by at most
    the crater depth, whatever the position and scale."""
    v, f = icosphere(4)
    moved = v * scale + np.asarray(offset, float)
    radius = 0.25 * scale
    space, found, disp = _crater(moved, f, 0, radius)
    assert len(found.centres) == 3
    changed = np.flatnonzero(np.linalg.norm(disp, axis=1) > 0)
    centres = space.vertices[np.concatenate([[0], found.centres])]
    d = np.linalg.norm(space.vertices[changed][:, None] - centres[None], axis=2).min(axis=1)
    assert 0 < len(changed) < 0.15 * len(v)
    assert np.all(d <= radius * (1 + 1e-9))
    assert np.linalg.norm(disp, axis=1).max() <= 0.3 * radius * (1 + 1e-9)
