"""The SAMPLE dual space (thesis 4.1, "Establishing the Dual Space", equation 4.5).

Each vertex is embedded in R^K (K = 25 for order 8) by its region descriptor z_sigma (the
Gaussian-weighted average of Zernike magnitudes of heightmaps around it); similar vertices are
nearest neighbours under the Euclidean metric, s(v_i, v_j) = d(z_sigma_i, z_sigma_j) (4.5).

Pipeline of ``DualSpace.build``: clean the mesh (``mesh.clean_mesh``), vertex frames, heightmaps
(``heightmap.heightmaps``, disc radius eps = radius * bounding-box diagonal), Zernike magnitudes of
heights / eps (``zernike``), Gaussian region average with sigma = eps / 2 (``region``).  Where the
heightmaps are taken (``sampling``):

* ``"surface"``: on surface samples at ``spacing`` * eps (``sampling.surface_samples``: at most
  one per cube of that side, each standing for its area), and the region average of equation 4.4
  runs from the samples to every vertex, area-weighted.  The cost is set by the area / eps^2, not
  by the vertex count, and the descriptor no longer depends on how densely a region is
  tessellated.  Frames: angle-weighted vertex normals, and u along the region-averaged direction
  in which the heights rise (``rising_frames``; intrinsic like a principal direction, but averaged
  over the region, no curvature fit per vertex).
* ``"vertex"``: the thesis: one heightmap per vertex in its principal-direction frame
  (``frames.vertex_frames``), the region average over vertices (4.4 as printed).
* ``"auto"`` (default): ``"vertex"`` for meshes of up to ``AUTO_VERTEX_LIMIT`` (50,000)
  vertices whose density is even (the region stage's pair bound at most ``AUTO_PAIRS_PER_VERTEX``
  per vertex), else ``"surface"``, unless that would take more heightmaps than there are vertices.
  Measured (docs/benchmarks.md): the per-vertex descriptor locates the corresponding centres of
  re-triangulated copies more tightly (90th percentile 0.30 against 0.39 feature radii), and
  propagation, which starts from those centres, never fell into its half-turn trap with it (0 of
  40 copies, 4 of 40 with surface samples before the fine search had translation starts, 0 of 120
  since: ``propagate`` module docstring); surface samples bound the cost and memory on large or
  clustered meshes, give the better planted-copy precision (worst over eight sheets 0.99, per
  vertex 0.89) and keep a re-meshed region's descriptor.

The sign of the tangent u is fixed intrinsically (``orient_frames``): u points where the heights
rise (first moment of the heightmap along u positive); in surface mode the samples' first moments
are region-averaged to the vertices like the magnitudes and give u itself.

Every stage computes in local coordinates (``mesh.local_frame``: origin the bounding-box centre,
scale a power of two near the diagonal), so a mesh far from the origin or at 1e-30 / 1e30 scale
gets the descriptors of the same mesh at unit size; eps, heights and the stored vertices are in
the mesh's units.

Heightmaps are not kept: propagation needs them only at a few region centres
(``DualSpace.heightmaps_at`` casts them in the stored frames on demand).  The saved space
(``save``/``load``, format 2) keeps what queries and propagation read: vertices (float64), faces
and index maps (int32), frames (float32), descriptors (float32); see docs/benchmarks.md for sizes.

The fraction 0.2 was chosen on the planted synthetic surface (tests/core/sample_synthetic.py,
seeds 1 and 2, every copy centre queried): precision and recall 1.0 at 0.2; at 0.15 recall
drops to 0.67 for some queries, at 0.25 precision to 0.69-0.87.

Dual-distance threshold used by the tests and offered as a default: a vertex j is a dual neighbour
of i when s(i, j) < ``DEFAULT_THRESHOLD_FRACTION`` * median_k s(i, k) (the median over all
vertices of the query's distances): relative to the mesh's own distance distribution, so
independent of the descriptor's units.
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field

import numpy as np

from .frames import (NORMAL_WEIGHTINGS, fallback_tangent, orient_frames, rising_frames,
                     vertex_frames, vertex_normals)
from .heightmap import EmbreeIntersector, heightmaps as compute_heightmaps, surface_side
from .mesh import clean_mesh, local_frame
from .query import dual_distances as query_dual_distances
from .region import pair_bound, region_descriptors
from .sampling import DEFAULT_SPACING, estimated_sample_count, face_areas, surface_samples
from .space_file import (FORMAT_VERSION, SAVED as _SAVED, DualSpaceFileError, _FORMAT_NAME,
                         index_dtype as _index_dtype, read_space_file)
from .zernike import magnitudes_and_first_moment, zernike_basis, zernike_indices

__all__ = ["DualSpace", "StaleDualSpaceError", "DualSpaceFileError", "BuildCancelled",
           "mesh_hash", "orient_frames", "rising_frames", "SAMPLINGS", "DEFAULT_RADIUS", "DEFAULT_GRID",
           "DEFAULT_ORDER", "DEFAULT_SAMPLING", "DEFAULT_SPACING", "DEFAULT_THRESHOLD_FRACTION",
           "AUTO_VERTEX_LIMIT", "AUTO_PAIRS_PER_VERTEX"]

DEFAULT_RADIUS = 0.025
DEFAULT_GRID = 16
DEFAULT_ORDER = 8
DEFAULT_SAMPLING = "auto"
SAMPLINGS = ("auto", "surface", "vertex")
DEFAULT_THRESHOLD_FRACTION = 0.2
# heightmaps cast and projected at once (a batch holds batch * grid^2 float32 heights)
_HEIGHTMAP_BATCH = 1 << 15
# surface sampling is used when its estimated sample count times this (the orientation factor of
# cube sampling, 1 to sqrt(3)) stays below the vertex count
_SAMPLE_COUNT_FACTOR = 1.5
#: "auto" keeps the thesis's per-vertex heightmaps up to this many vertices ...
AUTO_VERTEX_LIMIT = 50_000
#: ... when the region stage's pair bound (``region.pair_bound``) stays below this per vertex
#: (measured: 212 on the planted sheet, 475 on the Armadillo, 757 on the Armadillo with two
#: levels of refined spots, 3,486 with three)
AUTO_PAIRS_PER_VERTEX = 1000
#: Largest heightmap grid and Zernike order accepted (the add-on offers 64 and 16): a 64 x 64
#: float32 heightmap is 16 KiB per vertex; equation 4.2's alternating sums lose digits in float64
#: beyond order ~24.
MAX_GRID = 64
MAX_ORDER = 24


def _validated(name, radius, grid, order, threads):
    """Checked build parameters (radius, grid, order, threads); ValueError naming the parameter."""
    try:
        radius = float(radius)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: radius must be a number, got {radius!r}") from None
    if not 0 < radius < 1:  # also rejects NaN
        raise ValueError(f"{name}: radius must be a fraction of the diagonal in (0, 1), "
                         f"got {radius}")
    out = []
    for label, value, lo, hi in (("grid", grid, 2, MAX_GRID), ("order", order, 0, MAX_ORDER),
                                 ("threads", threads, 1, 256)):
        if isinstance(value, (float, np.floating)) and not float(value).is_integer():
            raise ValueError(f"{name}: {label} must be an integer, got {value!r}")
        try:
            value = int(value)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{name}: {label} must be an integer, got {value!r}") from None
        if not lo <= value <= hi:
            raise ValueError(f"{name}: {label} must be in [{lo}, {hi}], got {value}")
        out.append(value)
    return (radius, *out)


class StaleDualSpaceError(ValueError):
    """The stored dual space was built for a different mesh (hash mismatch)."""


class BuildCancelled(Exception):
    """The progress callback returned False during ``DualSpace.build``."""


def mesh_hash(vertices, faces) -> str:
    """SHA-256 of the caller's mesh (vertices as float64, faces as int64, with their shapes)."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    h = hashlib.sha256()
    h.update(f"{v.shape}{f.shape}".encode())
    h.update(v.tobytes())
    h.update(f.tobytes())
    return h.hexdigest()


class _Stages:
    """Wall-clock and process CPU seconds per build stage (a stage may be entered many times)."""

    def __init__(self):
        self.wall, self.cpu = {}, {}
        self.start = (time.perf_counter(), time.process_time())

    def run(self, stage, fn, *args, **kwargs):
        t, c = time.perf_counter(), time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            self.wall[stage] = self.wall.get(stage, 0.0) + time.perf_counter() - t
            self.cpu[stage] = self.cpu.get(stage, 0.0) + time.process_time() - c

    def timings(self, names):
        out = {f"{k}_s": self.wall.get(k, 0.0) for k in names}
        out["total_s"] = time.perf_counter() - self.start[0]
        out.update({f"{k}_cpu_s": self.cpu.get(k, 0.0) for k in names})
        out["total_cpu_s"] = time.process_time() - self.start[1]
        return out


@dataclass
class DualSpace:
    """Per-vertex SAMPLE descriptors of a cleaned mesh (thesis 4.1).

    Arrays are indexed by CLEANED vertex; ``vertex_map[k]`` is the cleaned vertex of caller vertex
    k (-1 if it was dropped as unreferenced), ``source_vertex[i]`` the first caller vertex of
    cleaned vertex i.  The heightmap of a vertex (``heightmaps_at``) has cell (i, j) centred at
    tangent coordinates (u, v) = (((j + .5)/G*2 - 1) eps, ((i + .5)/G*2 - 1) eps) in the
    (tangent_u, tangent_v) frame.  ``sampling``: "surface" or "vertex" (module docstring);
    ``spacing``: the surface sample spacing in units of eps.
    """

    vertices: np.ndarray  # (N, 3) float64
    faces: np.ndarray  # (F, 3) int64
    vertex_map: np.ndarray  # (N_in,) int64
    source_vertex: np.ndarray  # (N,) int64
    normals: np.ndarray  # (N, 3) float32, unit
    tangent_u: np.ndarray  # (N, 3) float32, unit, normal to the normal
    tangent_v: np.ndarray  # (N, 3) float32, normal x tangent_u
    descriptors: np.ndarray  # (N, K) float32
    eps: float
    radius: float = DEFAULT_RADIUS
    grid: int = DEFAULT_GRID
    order: int = DEFAULT_ORDER
    sampling: str = "vertex"
    spacing: float = DEFAULT_SPACING
    mesh_hash: str = ""
    timings: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)
    _intersector: object = field(default=None, init=False, repr=False, compare=False)
    _sq_norms: object = field(default=None, init=False, repr=False, compare=False)
    _vector_areas: object = field(default=None, init=False, repr=False, compare=False)
    _vertex_tree: object = field(default=None, init=False, repr=False, compare=False)
    _edge_adjacency: object = field(default=None, init=False, repr=False, compare=False)
    _vertex_faces: object = field(default=None, init=False, repr=False, compare=False)

    # ------------------------------------------------------------------ build
    @classmethod
    def build(cls, vertices, faces, radius: float = DEFAULT_RADIUS, grid: int = DEFAULT_GRID,
              order: int = DEFAULT_ORDER, progress=None, threads: int = 2, name: str = "mesh",
              normal_weighting: str = "angle", sampling: str = DEFAULT_SAMPLING,
              spacing: float = DEFAULT_SPACING):
        """Compute the dual space of a caller mesh.

        ``progress(fraction, stage_name)``: called between and during stages; returning False
        cancels the build with ``BuildCancelled``.  ``timings``: clean_s, frames_s, samples_s,
        heightmap_s, zernike_s, region_s, total_s wall-clock seconds, and the same keys with
        ``_cpu_s`` for the process CPU time (all threads) of each stage.  ``normal_weighting``:
        the vertex normals, "angle" (default) or "area" (``frames.vertex_normals``).
        ``sampling``: "auto" (default), "surface" or "vertex" (module docstring); ``spacing``:
        the surface sample spacing in units of eps.  ``report`` records the mesh cleaning, the
        sampling used and the sample count.
        """
        radius, grid, order, threads = _validated(name, radius, grid, order, threads)
        if normal_weighting not in NORMAL_WEIGHTINGS:
            raise ValueError(f"{name}: unknown normal_weighting {normal_weighting!r} "
                             f"(use one of {', '.join(NORMAL_WEIGHTINGS)})")
        if sampling not in SAMPLINGS:
            raise ValueError(f"{name}: unknown sampling {sampling!r} (use one of "
                             f"{', '.join(SAMPLINGS)})")
        try:
            spacing = float(spacing)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: spacing must be a number, got {spacing!r}") from None
        if not 0 < spacing <= 1:  # also rejects NaN
            raise ValueError(f"{name}: spacing must be in (0, 1] (units of eps), got {spacing}")

        def report(fraction, stage):
            if progress is not None and progress(float(fraction), stage) is False:
                raise BuildCancelled(f"{name}: dual space build cancelled during {stage}")

        stages = _Stages()
        report(0.0, "clean")
        digest = mesh_hash(vertices, faces)
        mesh = stages.run("clean", clean_mesh, vertices, faces, name=name)
        # every stage computes in local coordinates (mesh.local_frame: bbox centre, power-of-two
        # scale); results with units (eps) are mapped back below
        origin, scale = local_frame(mesh.vertices, name=name)
        V, F = (mesh.vertices - origin) / scale, mesh.faces
        eps = float(radius) * float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
        areas = face_areas(V, F)
        if sampling == "auto":
            sampling = _auto_sampling(V, F, eps, spacing, areas)
        report(0.02, "frames")
        if sampling == "vertex":
            normals, tu, tv, used = stages.run("frames", vertex_frames, V, F,
                                               normal_weighting=normal_weighting)
        else:
            normals = stages.run("frames", vertex_normals, V, F, weighting=normal_weighting)
            tu = fallback_tangent(normals)
            tv = np.cross(normals, tu)
            used = np.zeros(len(V), dtype=bool)
        scene = stages.run("heightmap", EmbreeIntersector, V, F)
        if sampling == "surface":
            report(0.06, "samples")
            samples = stages.run("samples", surface_samples, V, F, normals, spacing * eps,
                                 areas=areas)
            centres, c_n = samples.points, samples.normals
            c_u = fallback_tangent(c_n)
            c_v = np.cross(c_n, c_u)
            c_side = None  # the ray-order guess saves nothing here (1.27 rays per cell without)
        else:
            centres, c_n, c_u, c_v = V, normals, tu, tv
            c_side = surface_side(V, F, normals)
        # heightmaps -> Zernike magnitudes and first moments, batch by batch (heights not kept)
        basis = zernike_basis(grid, order)
        m = len(centres)
        mags = np.empty((m, basis.shape[0]), dtype=np.float32)
        first = np.empty((m, 2), dtype=np.float32)
        hit_cells = 0.0
        for s in range(0, m, _HEIGHTMAP_BATCH):
            e = min(s + _HEIGHTMAP_BATCH, m)
            report(0.08 + 0.8 * s / m, "heightmaps")

            def batch_progress(f, s=s, e=e):
                return progress is None or progress(0.08 + 0.8 * (s + f * (e - s)) / m,
                                                    "heightmaps") is not False

            hm = stages.run("heightmap", compute_heightmaps, V, F, centres[s:e], c_n[s:e],
                            c_u[s:e], c_v[s:e], eps, grid=grid, intersector=scene,
                            threads=threads, side=None if c_side is None else c_side[s:e],
                            progress=batch_progress)
            if hm is None:
                raise BuildCancelled(f"{name}: dual space build cancelled during heightmaps")
            report(0.08 + 0.8 * e / m, "zernike")
            hit_cells += float(np.isfinite(hm).sum())
            mags[s:e], first[s:e] = stages.run("zernike", magnitudes_and_first_moment, hm, basis,
                                               scale=eps)
            del hm
        report(0.9, "region")
        k = mags.shape[1]
        if sampling == "surface":
            rising = first[:, :1] * c_u + first[:, 1:] * c_v  # (M, 3): where the heights rise
            out = stages.run("region", _sampled_region, V, centres, np.hstack([mags, rising]),
                             samples.area, eps, spacing * eps, threads)
            desc = out[:, :k]
            tu, tv, used = rising_frames(normals, out[:, k:], tu)
        else:
            desc = stages.run("region", region_descriptors, V, mags, sigma=eps / 2.0, cutoff=2.0,
                              threads=threads)
            flip = first[:, 0] < 0  # orient_frames's rule, from the same heightmaps
            tu[flip] *= -1.0
            tv[flip] *= -1.0
        report(1.0, "done")
        info = dict(mesh.report)
        info["normal_weighting"] = normal_weighting
        info["sampling"] = sampling
        info["heightmaps"] = int(m)
        info["curvature_frames" if sampling == "vertex" else "rising_frames"] = \
            int(np.count_nonzero(used))
        info["fallback_frames"] = int(len(used) - np.count_nonzero(used))
        info["mean_hit_cells"] = hit_cells / max(m, 1)
        if sampling == "surface":
            info["vertex_samples"] = int(np.count_nonzero(samples.vertex >= 0))
        space = cls(vertices=mesh.vertices, faces=F, vertex_map=mesh.vertex_map,
                    source_vertex=mesh.source_vertex, normals=normals.astype(np.float32),
                    tangent_u=tu.astype(np.float32), tangent_v=tv.astype(np.float32),
                    descriptors=np.ascontiguousarray(desc, dtype=np.float32), eps=eps * scale,
                    radius=float(radius), grid=grid, order=order, sampling=sampling,
                    spacing=spacing, mesh_hash=digest,
                    timings=stages.timings(("clean", "frames", "samples", "heightmap", "zernike",
                                            "region")),
                    report=info)
        space._intersector = (origin, scale, scene)
        return space

    # ------------------------------------------------------------------ index helpers
    @property
    def n_vertices(self) -> int:
        return int(len(self.vertices))

    def cleaned_index(self, caller_vertices) -> np.ndarray:
        """Cleaned vertex of each caller vertex index (-1 where dropped)."""
        return self.vertex_map[np.asarray(caller_vertices, dtype=np.int64)]

    def caller_vertices(self, cleaned_vertices) -> np.ndarray:
        """All caller vertex indices welded into the given cleaned vertices (sorted)."""
        sel = np.zeros(self.n_vertices, dtype=bool)
        sel[np.asarray(cleaned_vertices, dtype=np.int64)] = True
        mapped = self.vertex_map >= 0
        return np.flatnonzero(mapped & sel[np.where(mapped, self.vertex_map, 0)])

    def to_caller(self, values, fill=np.nan) -> np.ndarray:
        """Per-cleaned-vertex ``values`` (N, ...) spread to the caller's vertices (N_in, ...)."""
        values = np.asarray(values)
        out = np.empty((len(self.vertex_map),) + values.shape[1:],
                       dtype=np.result_type(values.dtype, np.asarray(fill).dtype))
        out[...] = fill
        ok = self.vertex_map >= 0
        out[ok] = values[self.vertex_map[ok]]
        return out

    # ------------------------------------------------------------------ heightmaps on demand
    def intersector(self):
        """(origin, scale, Embree scene) of the cleaned mesh in its local coordinates
        ``(vertices - origin) / scale`` (``mesh.local_frame``; built once, kept with the space,
        never saved)."""
        if self._intersector is None:
            origin, scale = local_frame(self.vertices)
            local = (np.asarray(self.vertices, dtype=np.float64) - origin) / scale
            self._intersector = (origin, scale, EmbreeIntersector(local, self.faces))
        return self._intersector

    def heightmaps_at(self, vertices, threads: int = 2) -> np.ndarray:
        """Heightmaps (n, G, G) float32, in the mesh's units, of the given cleaned vertices in
        their stored frames (thesis 4.1, Figure 4.2; NaN = miss or outside the disc), cast now
        (``heightmap``) in local coordinates."""
        ids = np.asarray(vertices, dtype=np.int64).ravel()
        if ids.size and (ids.min() < 0 or ids.max() >= self.n_vertices):
            raise IndexError(f"heightmaps_at: vertex index out of range [0, {self.n_vertices})")
        origin, scale, scene = self.intersector()
        local = (np.asarray(self.vertices, dtype=np.float64) - origin) / scale
        hm = compute_heightmaps(local, self.faces, local[ids], self.normals[ids],
                                self.tangent_u[ids], self.tangent_v[ids], self.eps / scale,
                                grid=self.grid, intersector=scene, threads=threads)
        return hm * np.float32(scale)  # exact: a power of two

    def vertex_vector_areas(self) -> np.ndarray:
        """(N, 3) float64: ``exemplar.vertex_vector_areas`` of the cleaned mesh, in its local
        coordinates (``intersector``'s frame: lengths / scale, a power of two), computed once.
        Propagation only takes their region sums' directions (``exemplar.region_normals``)."""
        if self._vector_areas is None:
            from .exemplar import vertex_vector_areas

            origin, scale, _ = self.intersector()
            local = (np.asarray(self.vertices, dtype=np.float64) - origin) / scale
            self._vector_areas = vertex_vector_areas(local, self.faces)
        return self._vector_areas

    def vertex_tree(self):
        """(k-d tree of the cleaned vertices in ``intersector``'s local coordinates, origin,
        scale), built once: the propagation plan takes its target balls' candidates from it."""
        if self._vertex_tree is None:
            from scipy.spatial import cKDTree

            origin, scale, _ = self.intersector()
            local = (np.asarray(self.vertices, dtype=np.float64) - origin) / scale
            self._vertex_tree = (cKDTree(local), origin, scale)
        return self._vertex_tree

    def edge_adjacency(self):
        """``exemplar.vertex_adjacency`` of the cleaned mesh (CSR), built once: regions are cut
        from it without a pass over every face per propagation plan."""
        if self._edge_adjacency is None:
            from .exemplar import vertex_adjacency

            self._edge_adjacency = vertex_adjacency(self.faces, self.n_vertices)
        return self._edge_adjacency

    def vertex_faces(self):
        """``exemplar.vertex_faces`` of the cleaned mesh (the faces around each vertex, CSR
        arrays), built once: a region's faces are found around it, not among every face."""
        if self._vertex_faces is None:
            from .exemplar import vertex_faces

            self._vertex_faces = vertex_faces(self.faces, self.n_vertices)
        return self._vertex_faces

    # ------------------------------------------------------------------ dual distances
    def descriptor_sq_norms(self) -> np.ndarray:
        """|z_sigma_j|^2 (N,) float32, computed once (the descriptors are never changed)."""
        if self._sq_norms is None:
            d = self.descriptors
            self._sq_norms = np.einsum("ij,ij->i", d, d)
        return self._sq_norms

    def dual_distances(self, vertex: int) -> np.ndarray:
        """s(v_i, v_j) = |z_sigma_i - z_sigma_j| for all j (equation 4.5), float64 (N,)
        (``query.dual_distances``)."""
        return query_dual_distances(self, vertex)

    def default_threshold(self, vertex: int, fraction: float = DEFAULT_THRESHOLD_FRACTION,
                          distances=None) -> float:
        """``fraction`` * median of the query's dual distances (the documented default tau)."""
        if distances is None:
            distances = self.dual_distances(vertex)
        return float(fraction * np.median(distances))

    # ------------------------------------------------------------------ storage
    def save(self, path) -> None:
        """Write an (uncompressed) .npz, format 2: the arrays of ``_SAVED`` (indices as int32
        where they fit), a JSON ``meta`` record with the parameters, mesh hash, timings, report."""
        path = os.fspath(path)
        meta = {"format": _FORMAT_NAME, "version": FORMAT_VERSION, "eps": self.eps,
                "radius": self.radius, "grid": self.grid, "order": self.order,
                "sampling": self.sampling, "spacing": self.spacing, "mesh_hash": self.mesh_hash,
                "timings": self.timings, "report": self.report}
        n, n_in = self.n_vertices, len(self.vertex_map)
        arrays = {
            "vertices": np.asarray(self.vertices, np.float64),
            "faces": np.asarray(self.faces).astype(_index_dtype(n), copy=False),
            "vertex_map": np.asarray(self.vertex_map).astype(_index_dtype(n), copy=False),
            "source_vertex": np.asarray(self.source_vertex).astype(_index_dtype(n_in),
                                                                   copy=False),
        }
        for key in ("normals", "tangent_u", "tangent_v", "descriptors"):
            arrays[key] = np.asarray(getattr(self, key), np.float32)
        with open(path, "wb") as fh:
            np.savez(fh, meta=np.array(json.dumps(meta)), **arrays)

    @classmethod
    def load(cls, path, vertices=None, faces=None):
        """Read a .npz written by ``save``.  With ``vertices`` and ``faces`` (the caller's mesh),
        raise ``StaleDualSpaceError`` if its hash differs from the stored one.  Any other problem
        (not an archive, an older format, missing, mis-shaped or inconsistent arrays) raises
        ``DualSpaceFileError`` naming the file."""
        path = os.fspath(path)
        if (vertices is None) != (faces is None):
            raise ValueError(f"{path}: give both vertices and faces to check the mesh, or neither")
        meta, arrays = read_space_file(path, MAX_GRID, MAX_ORDER)
        if vertices is not None:
            current = mesh_hash(vertices, faces)
            if current != meta["mesh_hash"]:
                raise StaleDualSpaceError(
                    f"{path}: the dual space was built for a different mesh (hash "
                    f"{meta['mesh_hash'][:12]}, this mesh {current[:12]}); rebuild it")
        return cls(eps=meta["eps"], radius=meta["radius"], grid=meta["grid"],
                   order=meta["order"], sampling=meta["sampling"], spacing=meta["spacing"],
                   mesh_hash=meta["mesh_hash"], timings=meta["timings"], report=meta["report"],
                   **arrays)


def _auto_sampling(V, F, eps, spacing, areas) -> str:
    """The sampling "auto" stands for (module docstring)."""
    if len(V) <= AUTO_VERTEX_LIMIT and pair_bound(V, eps) <= AUTO_PAIRS_PER_VERTEX * len(V):
        return "vertex"
    estimate = estimated_sample_count(V, F, spacing * eps, areas) * _SAMPLE_COUNT_FACTOR
    return "surface" if estimate < len(V) else "vertex"


#: Surface sampling: "direct" evaluates equation 4.4 at every vertex from the samples (N x ~70
#: pairs); "samples" evaluates it at the samples and interpolates to the vertices with a
#: Gaussian of sigma = spacing / 2 (N x ~7 pairs).
REGION_EVALUATION = "samples"


def _sampled_region(vertices, samples, values, areas, eps, spacing, threads):
    """Region descriptors (eq. 4.4, sigma = eps / 2) of sample values at the vertices."""
    if REGION_EVALUATION == "direct":
        return region_descriptors(vertices, values, sigma=eps / 2.0, cutoff=2.0, sources=samples,
                                  weights=areas, threads=threads)
    at_samples = region_descriptors(samples, values, sigma=eps / 2.0, cutoff=2.0,
                                    sources=samples, weights=areas, threads=threads)
    return region_descriptors(vertices, at_samples, sigma=spacing / 2.0, cutoff=3.0,
                              sources=samples, weights=areas, threads=threads)
