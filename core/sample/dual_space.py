"""The SAMPLE dual space (thesis 4.1, "Establishing the Dual Space", equation 4.5).

Each vertex is embedded in R^K (K = 25 for order 8) by its region descriptor z_sigma (the
Gaussian-weighted average of the Zernike magnitudes of its heightmap); similar vertices are
nearest neighbours under the Euclidean metric, s(v_i, v_j) = d(z_sigma_i, z_sigma_j) (4.5).

Pipeline of ``DualSpace.build``: clean the mesh (``mesh.clean_mesh``), local frames
(``frames.vertex_frames``, angle-weighted normals by default), heightmaps
(``heightmap.heightmaps``, disc radius eps = radius * bounding-box diagonal; then the sign of u
fixed by the heightmap, ``orient_frames``), Zernike magnitudes of heights / eps
(``zernike.magnitudes``), region average with sigma = eps / 2 (``region.region_descriptors``).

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
import os
import time
from dataclasses import dataclass, field

import numpy as np

from .frames import NORMAL_WEIGHTINGS, vertex_frames
from .heightmap import EmbreeIntersector, heightmaps as compute_heightmaps, surface_side
from .mesh import clean_mesh, local_frame
from .region import region_descriptors
from .zernike import magnitudes as zernike_magnitudes, zernike_basis

__all__ = ["DualSpace", "StaleDualSpaceError", "BuildCancelled", "mesh_hash", "orient_frames",
           "DEFAULT_RADIUS", "DEFAULT_GRID", "DEFAULT_ORDER", "DEFAULT_THRESHOLD_FRACTION"]

DEFAULT_RADIUS = 0.025
DEFAULT_GRID = 16
DEFAULT_ORDER = 8
DEFAULT_THRESHOLD_FRACTION = 0.2
FORMAT_VERSION = 1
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


def orient_frames(tangent_u, tangent_v, heightmaps):
    """Fix the sign ambiguity of principal directions (u and -u are both principal) intrinsically:
    turn each frame by 180 degrees (u, v -> -u, -v, heightmap rotated by 180 degrees, exact on
    the symmetric grid) where the heightmap's first moment along u, sum h(u, v) u, is negative.
    Rigid copies of a region then get the same frame relative to the surface.
    Returns (tangent_u, tangent_v, heightmaps) (new arrays where flipped).
    """
    grid = heightmaps.shape[-1]
    coord = (np.arange(grid) + 0.5) / grid * 2.0 - 1.0  # column j -> u
    moment = np.einsum("nij,j->n", np.nan_to_num(heightmaps, nan=0.0), coord)
    flip = moment < 0
    if np.any(flip):
        tangent_u = tangent_u.copy()
        tangent_v = tangent_v.copy()
        heightmaps = heightmaps.copy()
        tangent_u[flip] *= -1.0
        tangent_v[flip] *= -1.0
        heightmaps[flip] = heightmaps[flip][:, ::-1, ::-1]
    return tangent_u, tangent_v, heightmaps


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


def _check_arrays(path, a, grid):
    """Shapes and index ranges of a loaded space agree (a damaged file fails here, one line)."""
    n = len(a["vertices"])
    rows = {"vertices": (n, 3), "normals": (n, 3), "tangent_u": (n, 3), "tangent_v": (n, 3),
            "source_vertex": (n,), "heightmaps": (n, grid, grid)}
    bad = [k for k, shape in rows.items() if a[k].shape != shape]
    k = a["descriptors"].shape[1:] if a["descriptors"].ndim == 2 else None
    if k is None or a["descriptors"].shape[0] != n or a["magnitudes"].shape != a["descriptors"].shape:
        bad.append("descriptors")
    f, vm = a["faces"], a["vertex_map"]
    if f.ndim != 2 or f.shape[1:] != (3,) or (f.size and (f.min() < 0 or f.max() >= n)):
        bad.append("faces")
    if vm.ndim != 1 or (vm.size and (vm.min() < -1 or vm.max() >= n)):
        bad.append("vertex_map")
    if not bad and not np.all(np.isfinite(a["descriptors"])):
        bad.append("descriptors (non-finite)")
    if bad:
        raise ValueError(f"{path}: corrupt dual space file (inconsistent {', '.join(bad)})")


_ARRAYS = ("vertices", "faces", "vertex_map", "source_vertex", "normals", "tangent_u",
           "tangent_v", "heightmaps", "magnitudes", "descriptors")


@dataclass
class DualSpace:
    """Per-vertex SAMPLE descriptors of a cleaned mesh (thesis 4.1).

    Arrays are indexed by CLEANED vertex; ``vertex_map[k]`` is the cleaned vertex of caller vertex
    k (-1 if it was dropped as unreferenced), ``source_vertex[i]`` the first caller vertex of
    cleaned vertex i.  Heightmap cell (i, j) has its centre at tangent coordinates
    (u, v) = (((j + .5)/G*2 - 1) eps, ((i + .5)/G*2 - 1) eps) in the (tangent_u, tangent_v) frame.
    """

    vertices: np.ndarray  # (N, 3) float64
    faces: np.ndarray  # (F, 3) int64
    vertex_map: np.ndarray  # (N_in,) int64
    source_vertex: np.ndarray  # (N,) int64
    normals: np.ndarray  # (N, 3) float64
    tangent_u: np.ndarray  # (N, 3) float64
    tangent_v: np.ndarray  # (N, 3) float64
    heightmaps: np.ndarray  # (N, G, G) float32, NaN = miss or outside the disc
    magnitudes: np.ndarray  # (N, K) float32
    descriptors: np.ndarray  # (N, K) float32
    eps: float
    radius: float = DEFAULT_RADIUS
    grid: int = DEFAULT_GRID
    order: int = DEFAULT_ORDER
    mesh_hash: str = ""
    timings: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ build
    @classmethod
    def build(cls, vertices, faces, radius: float = DEFAULT_RADIUS, grid: int = DEFAULT_GRID,
              order: int = DEFAULT_ORDER, progress=None, threads: int = 2, name: str = "mesh",
              normal_weighting: str = "angle"):
        """Compute the dual space of a caller mesh.

        ``progress(fraction, stage_name)``: called between and during stages; returning False
        cancels the build with ``BuildCancelled``.  ``timings``: heightmap_s, zernike_s,
        region_s, total_s (plus clean_s, frames_s) wall-clock seconds, and the same keys with
        ``_cpu_s`` for the process CPU time (all threads) of each stage.  ``normal_weighting``:
        the vertex normals of the frames, "angle" (default) or "area" (``frames.vertex_normals``;
        recorded in ``report``).
        """
        radius, grid, order, threads = _validated(name, radius, grid, order, threads)
        if normal_weighting not in NORMAL_WEIGHTINGS:
            raise ValueError(f"{name}: unknown normal_weighting {normal_weighting!r} "
                             f"(use one of {', '.join(NORMAL_WEIGHTINGS)})")

        def report(fraction, stage):
            if progress is not None and progress(float(fraction), stage) is False:
                raise BuildCancelled(f"{name}: dual space build cancelled during {stage}")

        clock = []

        def mark():
            clock.append((time.perf_counter(), time.process_time()))

        mark()
        report(0.0, "clean")
        digest = mesh_hash(vertices, faces)
        mesh = clean_mesh(vertices, faces, name=name)
        # every stage computes in local coordinates (mesh.local_frame: bbox centre, power-of-two
        # scale), results with units are mapped back below
        origin, scale = local_frame(mesh.vertices, name=name)
        local = (mesh.vertices - origin) / scale
        mark()
        report(0.02, "frames")
        normals, tu, tv, used = vertex_frames(local, mesh.faces,
                                              normal_weighting=normal_weighting)
        mark()
        eps_local = float(radius) * float(np.linalg.norm(local.max(axis=0) - local.min(axis=0)))
        report(0.08, "heightmaps")
        scene = EmbreeIntersector(local, mesh.faces)
        hm = compute_heightmaps(local, mesh.faces, local, normals, tu, tv, eps_local,
                                grid=grid, intersector=scene, threads=threads,
                                side=surface_side(local, mesh.faces, normals),
                                progress=lambda f: (progress is None
                                                    or progress(0.08 + 0.8 * f, "heightmaps")
                                                    is not False))
        if hm is None:
            raise BuildCancelled(f"{name}: dual space build cancelled during heightmaps")
        tu, tv, hm = orient_frames(tu, tv, hm)
        mark()
        report(0.88, "zernike")
        mags = zernike_magnitudes(hm, zernike_basis(grid, order), scale=eps_local)
        mark()
        report(0.9, "region")
        desc = region_descriptors(local, mags, sigma=eps_local / 2.0, cutoff=2.0)
        eps = eps_local * scale
        hm *= np.float32(scale)  # heights in the mesh's units (exact: a power of two)
        mark()
        report(1.0, "done")
        info = dict(mesh.report)
        info["normal_weighting"] = normal_weighting
        info["curvature_frames"] = int(np.count_nonzero(used))
        info["fallback_frames"] = int(len(used) - np.count_nonzero(used))
        disc = np.isfinite(hm).sum(axis=(1, 2))
        info["mean_hit_cells"] = float(disc.mean())
        names = ("clean", "frames", "heightmap", "zernike", "region")
        timings = {}
        for k, stage in enumerate(names):
            timings[f"{stage}_s"] = clock[k + 1][0] - clock[k][0]
        timings["total_s"] = clock[-1][0] - clock[0][0]
        for k, stage in enumerate(names):  # process CPU time (all threads) per stage
            timings[f"{stage}_cpu_s"] = clock[k + 1][1] - clock[k][1]
        timings["total_cpu_s"] = clock[-1][1] - clock[0][1]
        return cls(vertices=mesh.vertices, faces=mesh.faces, vertex_map=mesh.vertex_map,
                   source_vertex=mesh.source_vertex, normals=normals, tangent_u=tu,
                   tangent_v=tv, heightmaps=hm, magnitudes=mags, descriptors=desc, eps=eps,
                   radius=float(radius), grid=grid, order=order, mesh_hash=digest,
                   timings=timings, report=info)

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

    # ------------------------------------------------------------------ dual distances
    def dual_distances(self, vertex: int) -> np.ndarray:
        """s(v_i, v_j) = |z_sigma_i - z_sigma_j| for all j (equation 4.5), float64 (N,)."""
        d = self.descriptors.astype(np.float64)
        return np.linalg.norm(d - d[int(vertex)], axis=1)

    def default_threshold(self, vertex: int, fraction: float = DEFAULT_THRESHOLD_FRACTION,
                          distances=None) -> float:
        """``fraction`` * median of the query's dual distances (the documented default tau)."""
        if distances is None:
            distances = self.dual_distances(vertex)
        return float(fraction * np.median(distances))

    # ------------------------------------------------------------------ storage
    def save(self, path) -> None:
        """Write an (uncompressed) .npz with the arrays, parameters and mesh hash."""
        path = os.fspath(path)
        meta = np.array([self.eps, self.radius, self.grid, self.order, FORMAT_VERSION],
                        dtype=np.float64)
        arrays = {k: getattr(self, k) for k in _ARRAYS}
        with open(path, "wb") as fh:
            np.savez(fh, params=meta, mesh_hash=np.array(self.mesh_hash),
                     timings=np.array(repr(self.timings)), report=np.array(repr(self.report)),
                     **arrays)

    @classmethod
    def load(cls, path, vertices=None, faces=None):
        """Read a .npz written by ``save``.  With ``vertices`` and ``faces`` (the caller's mesh),
        raise ``StaleDualSpaceError`` if its hash differs from the stored one."""
        import ast

        path = os.fspath(path)
        try:
            data = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise FileNotFoundError(f"{path}: no such dual space file") from None
        except Exception as exc:
            raise ValueError(f"{path}: not a dual space .npz ({exc})") from None
        try:
            with data:
                missing = [k for k in _ARRAYS + ("params", "mesh_hash") if k not in data.files]
                if missing:
                    raise ValueError(f"{path}: not a dual space file (missing {', '.join(missing)})")
                eps, radius, grid, order, version = data["params"].tolist()
                if int(version) != FORMAT_VERSION:
                    raise ValueError(f"{path}: dual space format {int(version)} is not supported "
                                     f"(expected {FORMAT_VERSION})")
                arrays = {k: data[k] for k in _ARRAYS}
                stored = str(data["mesh_hash"])
                timings = ast.literal_eval(str(data["timings"])) if "timings" in data.files else {}
                info = ast.literal_eval(str(data["report"])) if "report" in data.files else {}
            _check_arrays(path, arrays, int(grid))
        except Exception as exc:  # a damaged zip member, a truncated array, a bad header
            if isinstance(exc, ValueError) and str(exc).startswith(path):
                raise
            raise ValueError(f"{path}: corrupt dual space file ({type(exc).__name__}: {exc})") from None
        if (vertices is None) != (faces is None):
            raise ValueError(f"{path}: give both vertices and faces to check the mesh, or neither")
        if vertices is not None:
            current = mesh_hash(vertices, faces)
            if current != stored:
                raise StaleDualSpaceError(
                    f"{path}: the dual space was built for a different mesh (hash {stored[:12]}, "
                    f"this mesh {current[:12]}); rebuild it")
        return cls(eps=float(eps), radius=float(radius), grid=int(grid), order=int(order),
                   mesh_hash=stored, timings=timings, report=info, **arrays)
