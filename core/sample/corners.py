"""Face-corner data and per-vertex data (a mesh's corners: Blender's loops, OBJ's face vertices).

A polygon mesh stores some attributes per face corner (UV maps, corner colours): ``corner_vertices``
(L,) is the vertex of each corner and ``face_starts`` (F,) the first corner of each face, its corners
running up to the next face's start. SAMPLE computes per vertex (thesis 4.1: the dual space is
per vertex), so what it reads per corner becomes per vertex, and what it writes per vertex goes
to the corners of the faces it covers.
"""
from __future__ import annotations

import numpy as np

__all__ = ["first_corner_values", "complete_face_corners"]


def first_corner_values(values, corner_vertices, n_vertices: int) -> np.ndarray:
    """(n_vertices, C) float64: each vertex's value at its first corner (in corner order), zero
    for a vertex no corner uses. ``values`` (L, C) per corner."""
    v = np.asarray(values, dtype=np.float64)
    v = v.reshape(len(v), -1)
    cv = np.asarray(corner_vertices, dtype=np.int64).ravel()
    if cv.shape[0] != v.shape[0]:
        raise ValueError(f"{cv.shape[0]} corner vertices but {v.shape[0]} corner values")
    out = np.zeros((int(n_vertices), v.shape[1]))
    out[cv[::-1]] = v[::-1]  # assigned last to first: the first corner of each vertex wins
    return out


def complete_face_corners(defined, corner_vertices, face_starts) -> tuple[np.ndarray, np.ndarray]:
    """(corners (L,) bool, faces (F,) bool): the faces whose every corner's vertex is ``defined``
    ((n_vertices,) bool) and the corners of those faces."""
    ok = np.asarray(defined, dtype=bool)
    cv = np.asarray(corner_vertices, dtype=np.int64).ravel()
    starts = np.asarray(face_starts, dtype=np.int64).ravel()
    if starts.shape[0] == 0:
        return np.zeros(cv.shape[0], dtype=bool), np.zeros(0, dtype=bool)
    corner_ok = ok[cv]
    faces = np.logical_and.reduceat(corner_ok, starts)
    sizes = np.diff(np.append(starts, cv.shape[0]))
    return np.repeat(faces, sizes), faces
