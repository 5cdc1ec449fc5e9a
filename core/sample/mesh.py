"""Mesh input and cleaning for SAMPLE (thesis 4.1).

The thesis notes (4.1, "Establishing the Dual Space") that the ray-cast heightmap descriptor is
robust to poorly shaped triangles, non-manifoldness and holes because it only needs ray-triangle
intersections.  The other stages (normals, principal directions, the Gaussian region average)
still need a mesh without NaNs, repeated vertices, degenerate faces or unreferenced vertices, so
``clean_mesh`` welds and drops those and keeps a map back to the caller's vertex indices:

* ``vertex_map[k]`` is the cleaned vertex of caller vertex ``k`` (``-1`` for a caller vertex that
  no kept face references: isolated vertices and vertices of dropped degenerate faces only);
* ``source_vertex[i]`` is the first caller vertex welded into cleaned vertex ``i``.

Holes and non-manifold edges are kept (counted in ``report``): the descriptor handles them.
Files are read by ``mesh_files.load_mesh`` (re-exported here).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .mesh_files import MESH_EXTENSIONS, MeshError, load_mesh

__all__ = ["MeshError", "CleanMesh", "clean_mesh", "load_mesh", "local_frame", "MESH_EXTENSIONS",
           "SCALE_RANGE"]

#: Mesh sizes (bounding-box diagonals) the dual space accepts: its heightmaps are float32 in the
#: mesh's units, and heights down to 1e-6 of the size must stay normal float32 numbers.
SCALE_RANGE = (2.0 ** -110, 2.0 ** 110)


@dataclass
class CleanMesh:
    """A cleaned triangle mesh with the map back to the caller's vertex indices."""

    vertices: np.ndarray  # (N, 3) float64
    faces: np.ndarray  # (F, 3) int64
    vertex_map: np.ndarray  # (N_in,) int64, -1 where the caller vertex was dropped
    source_vertex: np.ndarray  # (N,) int64, first caller vertex of each cleaned vertex
    report: dict = field(default_factory=dict)

    @property
    def n_input(self) -> int:
        return int(self.vertex_map.shape[0])


def local_frame(points, name="mesh"):
    """(origin (3,), scale) of the local coordinates ``(points - origin) / scale`` in which the
    SAMPLE stages compute: origin the bounding-box centre, scale the power of two nearest the
    bounding-box diagonal (dividing by it is exact in floating point, so only the translation
    rounds).  A mesh 1e8 from the origin or 1e-30 / 1e30 across then has coordinates of order 1,
    where float32 (Embree, stored heights) and the absolute tolerances of the stages hold.
    Raises ``MeshError`` for an empty, non-finite or out-of-range (``SCALE_RANGE``) extent."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        raise MeshError(f"{name}: no vertices")
    lo, hi = p.min(axis=0), p.max(axis=0)
    origin = lo / 2.0 + hi / 2.0  # halves first: no overflow near the float64 limit
    half = (hi / 2.0 - lo / 2.0)
    diag = 2.0 * float(np.linalg.norm(half)) if np.all(np.isfinite(half)) else np.inf
    if not np.isfinite(diag) or not np.all(np.isfinite(origin)):
        raise MeshError(f"{name}: the mesh's extent is not finite")
    if not SCALE_RANGE[0] <= diag <= SCALE_RANGE[1]:
        raise MeshError(f"{name}: the mesh is {diag:.3g} units across; SAMPLE supports sizes from "
                        f"{SCALE_RANGE[0]:.2g} to {SCALE_RANGE[1]:.2g} (float32 heightmaps): "
                        "rescale the mesh")
    return origin, float(2.0 ** np.round(np.log2(diag)))


def _validate(vertices, faces, name):
    try:
        v = np.asarray(vertices, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MeshError(f"{name}: vertices are not numeric ({exc})") from None
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(f"{name}: vertices must have shape (N, 3), got {v.shape}")
    try:
        f = np.asarray(faces)
    except (TypeError, ValueError) as exc:
        raise MeshError(f"{name}: faces are not an integer array ({exc})") from None
    if f.size == 0:
        f = f.reshape(0, 3)
    if f.ndim != 2 or f.shape[1] != 3:
        raise MeshError(f"{name}: faces must have shape (F, 3) (triangles), got {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.isfinite(f)) or not np.all(f == np.round(f)):
            raise MeshError(f"{name}: face indices are not integers")
    f = f.astype(np.int64)
    if len(v) == 0:
        raise MeshError(f"{name}: the mesh has no vertices")
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise MeshError(f"{name}: face indices out of range [0, {len(v)}) "
                        f"(min {f.min()}, max {f.max()})")
    return v, f


def _unique_rows(rows):
    """(inverse, first): group id of each row (ids in sorted-row order) and the index of the first
    row of each group; like np.unique(axis=0, return_inverse, return_index) but by lexsort."""
    rows = np.asarray(rows)
    if len(rows) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    order = np.lexsort(rows.T[::-1])
    srt = rows[order]
    new = np.r_[True, np.any(srt[1:] != srt[:-1], axis=1)]
    ids = np.cumsum(new) - 1
    inverse = np.empty(len(rows), np.int64)
    inverse[order] = ids
    # first occurrence (smallest original index) of each group: lexsort is stable
    first = order[np.flatnonzero(new)]
    return inverse, first


def clean_mesh(vertices, faces, weld_tolerance: float = 1e-7, name: str = "mesh") -> CleanMesh:
    """Weld duplicate vertices, drop degenerate/duplicate faces and unreferenced vertices.

    ``weld_tolerance`` is relative to the bounding-box diagonal: vertices whose coordinates
    quantised to that step coincide are merged (exact duplicates always merge).  Faces with a
    repeated vertex after welding, faces of zero area (relative to ``weld_tolerance``) and repeated
    faces (same vertex set) are dropped.  Raises ``MeshError`` for non-finite coordinates, bad
    shapes, out-of-range indices or when no face survives.
    """
    v, f = _validate(vertices, faces, name)
    n_in = len(v)
    used_in = np.zeros(n_in, dtype=bool)
    if len(f):
        used_in[f.ravel()] = True
    if not np.all(np.isfinite(v[used_in])):
        bad = int(np.count_nonzero(~np.all(np.isfinite(v), axis=1) & used_in))
        raise MeshError(f"{name}: {bad} vertices used by faces have non-finite coordinates")
    used_idx = np.flatnonzero(used_in)  # only vertices referenced by a face take part
    vu = v[used_idx]
    if len(vu):
        lo, hi = vu.min(axis=0), vu.max(axis=0)
    else:
        lo = hi = np.zeros(3)
    diag = float(np.linalg.norm(hi - lo))
    report = {"input_vertices": n_in, "input_faces": int(len(f))}

    # --- weld: quantise to the tolerance, group identical keys ------------------------------
    step = max(diag * weld_tolerance, np.finfo(np.float64).tiny)
    keys = np.floor((vu - lo) / step).astype(np.int64)
    inverse_used, first = _unique_rows(keys)
    first_of_group = used_idx[first]  # first caller vertex of each group
    n_groups = len(first)
    inverse = np.full(n_in, -1, dtype=np.int64)
    inverse[used_idx] = inverse_used
    report["welded_vertices"] = int(len(used_idx) - n_groups)
    fw = inverse[f] if len(f) else f

    # --- faces: repeated indices, zero area, duplicates ----------------------------------------
    keep = (fw[:, 0] != fw[:, 1]) & (fw[:, 1] != fw[:, 2]) & (fw[:, 0] != fw[:, 2])
    report["degenerate_faces"] = int(np.count_nonzero(~keep))
    # representative position of each welded group: its first caller vertex
    pos = v[first_of_group]
    if np.any(keep):
        a, b, c = pos[fw[:, 0]], pos[fw[:, 1]], pos[fw[:, 2]]
        area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
        zero = keep & (area2 <= (diag * weld_tolerance) ** 2)
        report["zero_area_faces"] = int(np.count_nonzero(zero))
        keep &= ~zero
    else:
        report["zero_area_faces"] = 0
    fk = fw[keep]
    _, first_face = _unique_rows(np.sort(fk, axis=1))
    report["duplicate_faces"] = int(len(fk) - len(first_face))
    fk = fk[np.sort(first_face)]
    if len(fk) == 0:
        far = float(np.abs(vu).max(initial=0.0))
        hint = ""
        if len(vu) and far > 1e6 * max(diag, np.finfo(np.float64).tiny):
            hint = (f"; its coordinates are {far:.3g} from the origin for a size of {diag:.3g}: "
                    "at that distance float32 positions (as Blender stores them) cannot tell its "
                    "vertices apart -- move it near the origin")
        raise MeshError(f"{name}: no non-degenerate triangle left after cleaning "
                        f"({len(f)} faces in input){hint}")

    # --- compact: drop unreferenced groups ---------------------------------------------------
    # cleaned vertices keep the caller's order (by their first caller vertex): a clean input
    # maps to itself
    used_groups = np.unique(fk.ravel())
    used_groups = used_groups[np.argsort(first_of_group[used_groups], kind="stable")]
    new_index = np.full(n_groups, -1, dtype=np.int64)
    new_index[used_groups] = np.arange(len(used_groups))
    faces_out = new_index[fk]
    source_vertex = first_of_group[used_groups]
    vertices_out = v[source_vertex].copy()
    vertex_map = np.where(inverse >= 0, new_index[np.maximum(inverse, 0)], -1)
    report["dropped_vertices"] = int(np.count_nonzero(vertex_map < 0))

    # --- topology facts (kept, only reported) -------------------------------------------------
    edges = np.sort(faces_out[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges[:, 0] * np.int64(len(vertices_out)) + edges[:, 1],
                          return_counts=True)
    report["boundary_edges"] = int(np.count_nonzero(counts == 1))
    report["non_manifold_edges"] = int(np.count_nonzero(counts > 2))
    report["vertices"] = int(len(vertices_out))
    report["faces"] = int(len(faces_out))
    return CleanMesh(vertices_out, faces_out.astype(np.int64), vertex_map.astype(np.int64),
                     source_vertex.astype(np.int64), report)
