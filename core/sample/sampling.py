"""Surface samples for the heightmap descriptor: a cost set by the surface area, not the vertex count.

The thesis (4.1) casts one heightmap per vertex, so its cost grows with the tessellation.  The
region descriptor (equation 4.4) is a Gaussian average at sigma = eps / 2, smooth at the scale of
eps, so the Zernike magnitudes it averages can be taken on a point set of the surface at a spacing
well below eps instead of at the vertices (``DualSpace.build(sampling="surface")``): about
area / spacing^2 heightmaps, whatever the number of vertices.

Sampling (stratified, blue-noise-like, deterministic): random candidates uniformly distributed
by area (``candidates`` per spacing^2 of surface, a fixed seed) are binned into cubes of side
``spacing``; each occupied cube keeps the candidate closest to its centre, and stands for the area
of the surface inside it (its share of the candidates times the total area).  So samples are
never denser than one per cube, whatever the vertex distribution (the region stage then has a
bounded number of samples per ball), and every surface point lies within sqrt(3) * spacing of a
sample.  A cube that holds vertices but no candidate (a component or a sliver too small to be hit)
gets one of its vertices as a sample, with the area of its vertices, so every vertex has a sample
in its own cube.

Sample normals (the heightmaps' tangent planes) are patch normals: the Gaussian mean (sigma =
spacing / 2, cut-off spacing) of the face normals at the candidates around the sample, i.e. of
the surface's normal over a patch a quarter of eps wide, whatever its triangulation.  Vertex
normals interpolated to the samples (``normals="vertex"``) change where a region is re-meshed
more finely (the normal at a new edge midpoint is its two faces' mean, not its two ends'), and
the descriptor with them: a copy of the planted feature refined three times was then found only
by queries from the other copies (docs/benchmarks.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SurfaceSamples", "surface_samples", "estimated_sample_count", "face_areas",
           "vertex_areas",
           "DEFAULT_SPACING", "DEFAULT_CANDIDATES"]

#: Sample spacing in units of the heightmap radius eps (chosen by measurement: docs/benchmarks.md).
DEFAULT_SPACING = 0.25
#: Random candidates per spacing^2 of surface (32: the kept samples sit close to their cubes'
#: centres, a near-regular pattern; 8 gave noisier descriptors, docs/benchmarks.md).
DEFAULT_CANDIDATES = 32
_BLOCK = 1 << 20  # candidates generated at once
_MAX_CANDIDATES = 1 << 26
_MAX_NORMAL_SOURCES = 1 << 22  # candidates kept for the patch normals (32 bytes each)
#: Candidates per spacing^2 that the patch normals average (the first ones drawn: a uniform
#: sample of the surface by area).
NORMAL_CANDIDATES = 8
_MAX_CUBES_PER_AXIS = 1 << 20  # cube keys of three axes fit an int64


@dataclass
class SurfaceSamples:
    """Points on the surface with their normals and the surface area each one stands for.

    points (M, 3), normals (M, 3) unit, area (M,), face (M,) the triangle each sample lies on,
    vertex (M,) the vertex a sample was placed at (-1 for area samples), spacing (absolute).
    """

    points: np.ndarray
    normals: np.ndarray
    area: np.ndarray
    face: np.ndarray
    vertex: np.ndarray
    spacing: float

    def __len__(self) -> int:
        return int(len(self.points))


def face_areas(vertices, faces) -> np.ndarray:
    """Triangle areas (F,)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)


def vertex_areas(vertices, faces, areas=None) -> np.ndarray:
    """One third of the area of every incident face, per vertex (N,) (``areas``: the faces')."""
    f = np.asarray(faces, np.int64)
    a = face_areas(vertices, f) if areas is None else areas
    return sum(np.bincount(f[:, k], weights=a / 3.0, minlength=len(vertices)) for k in range(3))


def estimated_sample_count(vertices, faces, spacing, areas=None) -> float:
    """About how many samples ``surface_samples`` gives: area / spacing^2 (a plane along a cube
    axis; up to sqrt(3) times more for other orientations)."""
    a = face_areas(vertices, faces) if areas is None else areas
    return float(np.sum(a)) / float(spacing) ** 2


class _Cubes:
    """Integer keys of the cubes of side ``size`` over a bounding box (size grown if needed so
    that three axes of keys fit an int64)."""

    def __init__(self, lo, hi, size):
        extent = float(np.max(hi - lo))
        self.size = max(float(size), extent / _MAX_CUBES_PER_AXIS, 1e-300)
        self.lo = lo
        self.dims = np.floor((hi - lo) / self.size).astype(np.int64) + 1

    def cells(self, p):
        g = np.floor((p - self.lo) / self.size).astype(np.int64)
        return np.clip(g, 0, self.dims - 1)

    def keys(self, p):
        g = self.cells(p)
        return (g[:, 0] * self.dims[1] + g[:, 1]) * self.dims[2] + g[:, 2]

    def centre_offset(self, p):
        """Squared distance of points to the centre of their cube."""
        c = self.lo + (self.cells(p) + 0.5) * self.size
        d = p - c
        return np.einsum("ij,ij->i", d, d)


def _best_per_key(keys, score):
    """Index of the lowest score per distinct key (the first such when tied), and the distinct
    keys (sorted): one stable sort of the keys and a per-group minimum (no two-key lexsort)."""
    order = np.argsort(keys, kind="stable")
    k = keys[order]
    first = np.ones(len(k), dtype=bool)
    first[1:] = k[1:] != k[:-1]
    starts = np.flatnonzero(first)
    sc = score[order]
    group = np.cumsum(first) - 1
    minimal = np.flatnonzero(sc == np.minimum.reduceat(sc, starts)[group])
    keep = np.ones(len(minimal), dtype=bool)
    keep[1:] = group[minimal][1:] != group[minimal][:-1]
    return order[minimal[keep]], k[starts]


def surface_samples(vertices, faces, vertex_normals, spacing, candidates: int = DEFAULT_CANDIDATES,
                    seed: int = 0, areas=None, normals: str = "patch") -> SurfaceSamples:
    """Stratified surface samples at ``spacing`` (absolute units); see the module docstring.

    ``normals``: "patch" (default: the mean normal of the surface within ``spacing``, from the
    candidates, ``_patch_normals``) or "vertex" (``vertex_normals`` interpolated, barycentric).
    ``vertex_normals`` (N, 3) unit also serve where a patch normal is undefined.  ``areas``: the
    face areas when already known.  Deterministic for a given seed.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    n = np.asarray(vertex_normals, np.float64)
    spacing = float(spacing)
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"surface_samples: spacing must be positive, got {spacing}")
    if normals not in ("patch", "vertex"):
        raise ValueError(f"surface_samples: unknown normals {normals!r} (use 'patch' or 'vertex')")
    if len(f) == 0:
        raise ValueError("surface_samples: the mesh has no faces")
    areas = face_areas(v, f) if areas is None else np.asarray(areas, np.float64)
    total = float(areas.sum())
    if not total > 0:
        raise ValueError("surface_samples: the mesh has no area")
    lo, hi = v.min(axis=0), v.max(axis=0)
    cubes = _Cubes(lo, hi, spacing)
    count = int(min(max(1.0, np.ceil(candidates * total / cubes.size ** 2)), _MAX_CANDIDATES))
    normal_count = int(min(max(1.0, np.ceil(NORMAL_CANDIDATES * total / cubes.size ** 2)),
                           _MAX_NORMAL_SOURCES, count))
    cumulative = np.cumsum(areas)
    rng = np.random.default_rng(seed)
    # per block: the best candidate of each cube and the cube's candidate count; then merged.
    # The candidates' points and faces are kept (up to _MAX_NORMAL_SOURCES) for patch normals.
    keep_face, keep_bary, keep_key, keep_score, keep_count = [], [], [], [], []
    source_points, source_faces = [], []
    kept_sources = 0
    for start in range(0, count, _BLOCK):
        m = min(_BLOCK, count - start)
        face = np.minimum(np.searchsorted(cumulative, rng.random(m) * total, side="right"),
                          len(f) - 1)
        r1, r2 = np.sqrt(rng.random(m)), rng.random(m)
        bary = np.stack([1.0 - r1, r1 * (1.0 - r2), r1 * r2], axis=1)
        p = np.einsum("mk,mkj->mj", bary, v[f[face]])
        key = cubes.keys(p)
        score = cubes.centre_offset(p)
        best, distinct = _best_per_key(key, score)
        per = np.bincount(np.searchsorted(distinct, key), minlength=len(distinct))
        keep_face.append(face[best])
        keep_bary.append(bary[best])
        keep_key.append(distinct)
        keep_score.append(score[best])
        keep_count.append(per)
        if normals == "patch" and kept_sources < normal_count:
            take = min(m, normal_count - kept_sources)
            source_points.append(p[:take])
            source_faces.append(face[:take])
            kept_sources += take
    face = np.concatenate(keep_face)
    bary = np.concatenate(keep_bary)
    key = np.concatenate(keep_key)
    score = np.concatenate(keep_score)
    per = np.concatenate(keep_count)
    best, distinct = _best_per_key(key, score)
    counts = np.bincount(np.searchsorted(distinct, key), weights=per, minlength=len(distinct))
    face, bary = face[best], bary[best]
    points = np.einsum("mk,mkj->mj", bary, v[f[face]])
    area = counts * (total / count)
    interpolated = np.einsum("mk,mkj->mj", bary, n[f[face]])
    # vertices in cubes without a sample: one vertex per such cube, with its cube's vertex area
    vkey = cubes.keys(v)
    lonely = ~np.isin(vkey, distinct)
    extra_vertex = np.zeros(0, dtype=np.int64)
    extra_area = np.zeros(0)
    if np.any(lonely):
        ids = np.flatnonzero(lonely)
        va = vertex_areas(v, f, areas)[ids]
        first, cube = _best_per_key(vkey[ids], ids.astype(np.float64))
        extra_vertex = ids[first]
        extra_area = np.bincount(np.searchsorted(cube, vkey[ids]), weights=va,
                                 minlength=len(cube))
    # face of a vertex sample: any incident face (the sample's side of the surface, for rays)
    incident = np.zeros(len(v), dtype=np.int64)
    incident[f.ravel()] = np.repeat(np.arange(len(f)), 3)
    points = np.vstack([points, v[extra_vertex]])
    interpolated = np.vstack([interpolated, n[extra_vertex]])
    area = np.concatenate([area, extra_area])
    face = np.concatenate([face, incident[extra_vertex]])
    vertex = np.concatenate([np.full(len(best), -1, dtype=np.int64), extra_vertex])
    out_normals = _unit_or_face_normal(interpolated, v, f, face)
    if normals == "patch":
        patch, defined = _patch_normals(v, f, points, np.concatenate(source_points),
                                        np.concatenate(source_faces), spacing)
        # keep the interpolated normal where the patch's normals cancel (inconsistent winding)
        out_normals[defined] = patch[defined]
    return SurfaceSamples(points=points, normals=out_normals, area=area, face=face,
                          vertex=vertex, spacing=spacing)


def _unit_or_face_normal(normals, v, f, face):
    """Normalised ``normals``; the face's own normal where they vanish (cancelled)."""
    out = np.array(normals, dtype=np.float64)
    length = np.linalg.norm(out, axis=1)
    bad = ~(length > 1e-12)
    if np.any(bad):
        e = v[f[face[bad]]]
        out[bad] = np.cross(e[:, 1] - e[:, 0], e[:, 2] - e[:, 0])
        length[bad] = np.linalg.norm(out[bad], axis=1)
    return out / np.where(length > 0, length, 1.0)[:, None]


#: A patch normal is kept where the mean of the unit face normals is at least this long (where
#: they cancel, e.g. inconsistent winding or a thin fold, the interpolated vertex normal is used).
PATCH_NORMAL_MIN_LENGTH = 0.5


def _patch_normals(v, f, points, source_points, source_faces, spacing):
    """The surface normal around each point: the mean of the face normals at the area-uniform
    candidates within ``spacing`` of it, Gaussian weights at sigma = spacing / 2 (thesis-style
    cut-off at 2 sigma; ``region.gaussian_average``, bounded memory).  It describes the surface
    patch, not its triangulation (a patch refined into many small triangles keeps its normals,
    which interpolated vertex normals do not).  Returns (unit normals, defined)."""
    from .region import gaussian_average

    tri = v[f]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    unit = cross / np.maximum(np.linalg.norm(cross, axis=1), 1e-300)[:, None]
    mean = gaussian_average(points, source_points, unit[source_faces], 0.5 * spacing,
                            missing="nan").astype(np.float64)
    length = np.linalg.norm(mean, axis=1)
    defined = np.isfinite(length) & (length >= PATCH_NORMAL_MIN_LENGTH)
    safe = np.where(defined, length, 1.0)
    return np.where(defined[:, None], mean / safe[:, None], 0.0), defined
