"""Synthetic SAMPLE test meshes with planted ground truth (shared by the SAMPLE tests).

``planted_surface`` builds a height field z = h(x, y) on [-1, 1]^2, triangulated by Delaunay over
jittered random points (so every region, each copy included, has its own triangulation), carrying
``copies`` copies of an asymmetric feature (a bump beside a dimple: not mirror-symmetric in its
own rotation, so its rotation is well defined) at random rotations (scales unchanged) among
``distractors`` other features (round bumps, round dimples, rings).  Features are
``feature_radius`` = radius * (xy diagonal) wide, the SAMPLE heightmap radius eps, and are at least
``separation`` * feature_radius apart.  Returned ground truth: copy centres, their nearest
vertices, the vertex sets within the feature radius, the rotation angles, distractor centres.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay


@dataclass
class PlantedSurface:
    vertices: np.ndarray  # (N, 3)
    faces: np.ndarray  # (F, 3)
    centres: np.ndarray  # (copies, 3) copy centres on the surface
    centre_vertices: np.ndarray  # (copies,) vertex nearest each copy centre
    vertex_sets: list  # per copy: vertices within feature_radius (xy distance) of its centre
    rotations: np.ndarray  # (copies,) radians
    distractor_centres: np.ndarray  # (distractors, 3)
    distractor_kinds: list
    feature_radius: float


def _window(r2):
    """Smooth compact window: 1 at r = 0, 0 (with zero slope) for r >= 1 (r2 = r^2)."""
    return np.where(r2 < 1.0, (1.0 - np.minimum(r2, 1.0)) ** 3, 0.0)


def feature_height(x, y, amplitude):
    """The planted asymmetric feature in its own frame, (x, y) in units of the feature radius."""
    bump = np.exp(-((x - 0.3) ** 2 + y ** 2) / (2 * 0.22 ** 2))
    dimple = 0.7 * np.exp(-((x + 0.3) ** 2 + (y - 0.25) ** 2) / (2 * 0.18 ** 2))
    return amplitude * (bump - dimple) * _window(x * x + y * y)


def distractor_height(kind, x, y, amplitude):
    r2 = x * x + y * y
    if kind == "bump":
        return 1.3 * amplitude * np.exp(-r2 / (2 * 0.3 ** 2)) * _window(r2)
    if kind == "dimple":
        return -amplitude * np.exp(-r2 / (2 * 0.35 ** 2)) * _window(r2)
    if kind == "ring":
        return 0.8 * amplitude * np.exp(-(np.sqrt(r2) - 0.55) ** 2 / (2 * 0.12 ** 2)) * _window(r2)
    raise ValueError(kind)


def planted_surface(copies: int = 6, distractors: int = 6, radius: float = 0.025,
                    spacing: float = 0.2, amplitude: float = 0.35, separation: float = 5.0,
                    seed: int = 0) -> PlantedSurface:
    """Build the planted surface (see the module docstring).

    ``spacing`` is the mean vertex spacing in units of the feature radius; ``amplitude`` the
    feature height in units of the feature radius.
    """
    rng = np.random.default_rng(seed)
    feature_radius = radius * np.sqrt(8.0)  # eps of the [-1, 1]^2 square's diagonal
    step = spacing * feature_radius
    g = np.arange(-1.0, 1.0 + step / 2, step)
    gx, gy = np.meshgrid(g, g)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    inner = np.all(np.abs(pts) < 1.0 - step / 2, axis=1)
    pts[inner] += rng.uniform(-0.35, 0.35, size=(inner.sum(), 2)) * step
    faces = Delaunay(pts).simplices.astype(np.int64)
    # centres by rejection sampling, away from the border
    total = copies + distractors
    centres = []
    while len(centres) < total:
        c = rng.uniform(-1.0 + 2.5 * feature_radius, 1.0 - 2.5 * feature_radius, size=2)
        if all(np.hypot(*(c - o)) >= separation * feature_radius for o in centres):
            centres.append(c)
    centres = np.array(centres)
    rotations = rng.uniform(0.0, 2 * np.pi, size=copies)
    kinds = [("bump", "dimple", "ring")[k % 3] for k in range(distractors)]
    z = np.zeros(len(pts))
    amp = amplitude * feature_radius
    for k in range(total):
        d = (pts - centres[k]) / feature_radius
        if k < copies:
            ca, sa = np.cos(rotations[k]), np.sin(rotations[k])
            x, y = ca * d[:, 0] + sa * d[:, 1], -sa * d[:, 0] + ca * d[:, 1]  # R(-theta) d
            z += feature_height(x, y, amp)
        else:
            phi = rng.uniform(0, 2 * np.pi)
            x = np.cos(phi) * d[:, 0] + np.sin(phi) * d[:, 1]
            y = -np.sin(phi) * d[:, 0] + np.cos(phi) * d[:, 1]
            z += distractor_height(kinds[k - copies], x, y, amp)
    vertices = np.column_stack([pts, z])
    centre_vertices = np.array([np.argmin(np.hypot(*(pts - c).T)) for c in centres[:copies]])
    vertex_sets = [np.flatnonzero(np.hypot(*(pts - c).T) <= feature_radius)
                   for c in centres[:copies]]
    c3 = np.column_stack([centres, np.zeros(total)])
    for k in range(total):
        c3[k, 2] = z[np.argmin(np.hypot(*(pts - centres[k]).T))]
    return PlantedSurface(vertices=vertices, faces=faces, centres=c3[:copies],
                          centre_vertices=centre_vertices, vertex_sets=vertex_sets,
                          rotations=rotations, distractor_centres=c3[copies:],
                          distractor_kinds=kinds, feature_radius=float(feature_radius))


def copy_labels(surface: PlantedSurface, points):
    """Per point (N, 2+): the planted feature within 2 feature radii of it (copies first, then
    distractors), or -1; and whether that feature is a copy."""
    xy = np.asarray(points)[:, :2]
    centres = np.vstack([surface.centres, surface.distractor_centres])[:, :2]
    dist = np.hypot(xy[:, None, 0] - centres[None, :, 0], xy[:, None, 1] - centres[None, :, 1])
    nearest = np.argmin(dist, axis=1)
    label = np.where(dist[np.arange(len(xy)), nearest] < 2 * surface.feature_radius, nearest, -1)
    return label, (label >= 0) & (label < len(surface.centres))


def query_precision_recall(surface: PlantedSurface, space, points=None, vertex_sets=None,
                           query_vertices=None):
    """Precision and recall of one default-threshold query from each copy's centre vertex
    (caller indices): precision = share of the caller vertices under the threshold that lie on a
    copy, recall = share of the copies with at least one vertex under it.  ``points`` /
    ``vertex_sets`` / ``query_vertices`` default to the surface's own (give them for a remeshed
    version of it).  Returns (precisions, recalls), one per query."""
    points = surface.vertices if points is None else points
    vertex_sets = surface.vertex_sets if vertex_sets is None else vertex_sets
    queries = surface.centre_vertices if query_vertices is None else query_vertices
    _, on_copy = copy_labels(surface, points)
    precisions, recalls = [], []
    for q in queries:
        c = int(space.vertex_map[q])
        d = space.dual_distances(c)
        found = space.to_caller(d < space.default_threshold(c, distances=d), fill=False)
        precisions.append(float(np.mean(on_copy[found])))
        recalls.append(float(np.mean([found[vs].any() for vs in vertex_sets])))
    return precisions, recalls


def surface_vertex(space, x, y):
    """Vertex nearest the first surface point hit by a ray from +z at (x, y)."""
    from core.sample.heightmap import EmbreeIntersector

    scene = EmbreeIntersector(space.vertices, space.faces)
    o = np.array([[x, y, 10.0]])
    t = scene.distances(o, np.array([[0, 0, -1.0]]), 100.0)[0]
    p = o[0] + t * np.array([0, 0, -1.0])
    return int(np.argmin(np.linalg.norm(space.vertices - p, axis=1)))
