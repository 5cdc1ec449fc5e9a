"""Face-corner <-> per-vertex data and the exemplar choice (core.sample.corners, exemplar_vertex):
small meshes whose answers are counted by hand."""
import numpy as np
import pytest

from core.sample.corners import complete_face_corners, first_corner_values
from core.sample.exemplar import exemplar_vertex

# a quad (0 1 2 3) and a triangle (1 4 2): corners in face order
CORNERS = np.array([0, 1, 2, 3, 1, 4, 2])
STARTS = np.array([0, 4])


def test_first_corner_value_of_each_vertex():
    values = np.arange(7 * 2, dtype=float).reshape(7, 2)  # corner i holds (2i, 2i + 1)
    got = first_corner_values(values, CORNERS, 6)
    expected = np.array([[0, 1], [2, 3], [4, 5], [6, 7], [10, 11], [0, 0]], dtype=float)
    assert np.array_equal(got, expected)  # vertex 5 has no corner: zero
    with pytest.raises(ValueError):
        first_corner_values(values[:-1], CORNERS, 6)


def test_corners_of_faces_whose_vertices_are_all_defined():
    defined = np.array([True, True, True, False, True, False])
    corners, faces = complete_face_corners(defined, CORNERS, STARTS)
    assert faces.tolist() == [False, True]  # vertex 3 is missing from the quad
    assert corners.tolist() == [False] * 4 + [True] * 3
    corners, faces = complete_face_corners(np.ones(6, bool), CORNERS, STARTS)
    assert corners.all() and faces.all()
    corners, faces = complete_face_corners(np.ones(6, bool), np.zeros(0, int), np.zeros(0, int))
    assert corners.shape == (0,) and faces.shape == (0,)


def test_exemplar_vertex_prefers_the_active_then_the_centre_of_the_selection():
    positions = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [10, 0, 0]], dtype=float)
    selection = np.array([True, True, True, True, False])
    assert exemplar_vertex(positions, selection, active=3) == 3  # active and selected
    assert exemplar_vertex(positions, selection, active=4) in (1, 2)  # active, not selected
    assert exemplar_vertex(positions, np.array([True, True, True, False, False])) == 1
    assert exemplar_vertex(positions, np.zeros(5, bool)) == -1
    assert exemplar_vertex(positions, np.zeros(5, bool), fallback=4) == 4
