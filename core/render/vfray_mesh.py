"""VF-Ray-GPU's data structures and host-side geometry (thesis 3.1, Fig. 3.3; appendix B).

* :func:`con_tet` -- the tetrahedra connectivity ``conTet``: for face ``fi`` of tetrahedron
  ``t``, with the thesis's vertex order (face ``fi`` is ``(v_i, v_{i+1}, v_{i+2})``, indices mod
  4, opposite ``v_{i+3}``), the tetrahedron across it; on the boundary ``t`` itself.
* :func:`ext_faces` -- the external faces list ``extFaces``, each face as ``t * 4 + fi``.
* :func:`transfer_kinks` -- where the transfer function stops being linear (its breakpoints,
  :func:`transfer_breakpoints`), so the kernels split a segment there and every piece is
  integrated by partial pre-integration with a linear transfer function.
* :func:`locate_point` -- the tetrahedron containing a point (the eye of a perspective camera
  inside the mesh) and its barycentric coordinates.
* :func:`ray_frame` -- what the kernels need of a :class:`core.volume.camera.Camera`: image
  plane coordinates of the pixel centres, the near and far planes as depths.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


#: conTet entries pack the neighbour (26 bits) with the crossing: see :func:`con_tet`
NEIGHBOUR_BITS = 26
MAX_TETS = 1 << NEIGHBOUR_BITS


def con_tet(tets, face_adjacency, chunk: int = 1 << 20) -> np.ndarray:
    """(M, 4) int32 ``conTet`` in the thesis's face order (see the module docstring), each
    entry packing what the walk needs to cross the face without reading the neighbour's vertex
    list: bits 0-25 the neighbour ``n`` (``t`` itself on the boundary) and, in bits 26 + 2 k, the
    slot in ``n`` of the vertex at position ``k`` (0, 1, 2) of face ``fi`` of ``t`` -- position
    ``k`` of face ``f`` is vertex slot ``(f + k) % 4``. Boundary entries carry zeros there.

    ``face_adjacency[t, i]`` (``TetVolume.face_adjacency``) is the neighbour across the face
    opposite vertex ``i``, -1 on the boundary; face ``fi`` of the thesis is opposite vertex
    ``(fi + 3) % 4``."""
    tets = np.asarray(tets, dtype=np.int64)
    m = len(tets)
    if m > MAX_TETS:
        raise ValueError(f"conTet packs neighbours in {NEIGHBOUR_BITS} bits: at most {MAX_TETS:,} "
                         f"tetrahedra, got {m:,}")
    adj = np.asarray(face_adjacency, dtype=np.int64)[:, [3, 0, 1, 2]]
    out = np.empty((m, 4), dtype=np.uint32)
    face_slots = (np.arange(4)[:, None] + np.arange(3)[None, :]) % 4  # (4 faces, 3 positions)
    for lo in range(0, m, chunk):
        hi = min(m, lo + chunk)
        t = np.arange(lo, hi)
        nb = adj[lo:hi]  # (C, 4)
        inside = nb >= 0
        n_safe = np.where(inside, nb, t[:, None])
        face_ids = tets[lo:hi][:, face_slots]          # (C, 4, 3) vertex ids of face fi
        n_ids = tets[n_safe]                           # (C, 4, 4) the neighbour's vertices
        match = face_ids[..., None] == n_ids[:, :, None, :]  # (C, 4, 3 positions, 4 slots)
        slot = np.argmax(match, axis=3).astype(np.uint32)    # the neighbour slot of each position
        packed = (n_safe.astype(np.uint32) | (slot[..., 0] << 26) | (slot[..., 1] << 28)
                  | (slot[..., 2] << 30))
        out[lo:hi] = np.where(inside, packed, t[:, None].astype(np.uint32))
    return out.view(np.int32)


def con_tet_neighbours(connectivity: np.ndarray) -> np.ndarray:
    """The neighbour index of each packed ``conTet`` entry (bits 0-25)."""
    return (connectivity.view(np.uint32) & np.uint32(MAX_TETS - 1)).astype(np.int64)


def morton_order(points: np.ndarray, bits: int = 10) -> np.ndarray:
    """Indices ordering ``points`` (N, 3) along a Z-order (Morton) curve of their bounding box."""
    p = np.asarray(points, dtype=np.float64)
    lo, hi = p.min(axis=0), p.max(axis=0)
    q = ((p - lo) / np.where(hi > lo, hi - lo, 1.0) * ((1 << bits) - 1)).astype(np.uint64)
    code = np.zeros(len(p), dtype=np.uint64)
    for b in range(bits):
        for axis in range(3):
            code |= ((q[:, axis] >> np.uint64(b)) & np.uint64(1)) << np.uint64(3 * b + axis)
    return np.argsort(code, kind="stable")


class GpuMesh(NamedTuple):
    """A TetVolume laid out for the walk: tetrahedra in Z-order of their centroids and vertices
    in order of first use, so the cells a ray crosses lie close together in memory (the image
    does not depend on the order). ``tet_order[k]`` / ``vertex_order[k]`` is the original index of
    the k-th; ``tet_rank`` / ``vertex_rank`` map original indices to the new ones."""

    positions: np.ndarray     # (N, 3) float32
    tets: np.ndarray          # (M, 4) int32, new vertex indices
    con_tet: np.ndarray       # (M, 4) int32, packed (:func:`con_tet`)
    ext_faces: np.ndarray     # (K,) int32
    tet_order: np.ndarray
    tet_rank: np.ndarray
    vertex_order: np.ndarray
    vertex_rank: np.ndarray


def gpu_mesh(volume, reorder: bool = True) -> GpuMesh:
    """The walk's layout of ``volume`` (see :class:`GpuMesh`); ``reorder=False`` keeps the
    volume's own order."""
    m, n = volume.n_tets, volume.n_vertices
    if reorder:
        tet_order = morton_order(volume.centroids)
        _, first = np.unique(np.asarray(volume.tets)[tet_order].ravel(), return_index=True)
        used = np.zeros(n, dtype=bool)
        used[np.asarray(volume.tets).ravel()] = True
        vertex_order = np.concatenate([np.flatnonzero(used)[np.argsort(first, kind="stable")],
                                       np.flatnonzero(~used)])
    else:
        tet_order, vertex_order = np.arange(m), np.arange(n)
    tet_rank = np.empty(m, dtype=np.int64)
    tet_rank[tet_order] = np.arange(m)
    vertex_rank = np.empty(n, dtype=np.int64)
    vertex_rank[vertex_order] = np.arange(n)
    tets = vertex_rank[np.asarray(volume.tets, dtype=np.int64)[tet_order]].astype(np.int32)
    adj = np.asarray(volume.face_adjacency, dtype=np.int64)[tet_order]
    adj = np.where(adj >= 0, tet_rank[np.maximum(adj, 0)], -1)
    connectivity = con_tet(tets, adj)
    positions = np.ascontiguousarray(np.asarray(volume.positions, dtype=np.float32)[vertex_order])
    return GpuMesh(positions, tets, connectivity, ext_faces(connectivity), tet_order, tet_rank,
                   vertex_order, vertex_rank)


def ext_faces(connectivity: np.ndarray) -> np.ndarray:
    """(K,) int32 external faces ``t * 4 + fi`` (``conTet[t][fi] == t``)."""
    m = len(connectivity)
    flat = np.flatnonzero(con_tet_neighbours(connectivity).reshape(-1) == np.repeat(np.arange(m), 4))
    return flat.astype(np.int32)


def transfer_breakpoints(table: np.ndarray, tolerance: float = 1e-4) -> np.ndarray:
    """Entries of an (N, 4) transfer table between which it is linear to within ``tolerance``
    of each channel's range (colour, attenuation): a greedy piecewise-linear fit, each piece as
    long as the chord between its ends stays within the tolerance of every entry it spans.
    ``tolerance=0`` keeps every entry where the slope changes at all (exact for the linear
    filter, as the reference renderer integrates it). Returns the inner breakpoints, ascending."""
    t = np.asarray(table, dtype=np.float64)
    n = len(t)
    scale = np.maximum(t.max(axis=0) - t.min(axis=0), 1e-30)
    tol = max(float(tolerance), 1e-9) * scale
    points, start = [], 0
    while start < n - 1:
        end = start + 1
        while end + 1 < n:  # can the piece reach end + 1?
            k = np.arange(start + 1, end + 1)
            w = ((k - start) / (end + 1 - start))[:, None]
            chord = t[start] * (1 - w) + t[end + 1] * w
            if np.any(np.abs(chord - t[k]) > tol):
                break
            end += 1
        if end < n - 1:
            points.append(end)
        start = end
    return np.asarray(points, dtype=np.int64)


def transfer_kinks(table: np.ndarray, tolerance: float = 1e-4) -> np.ndarray:
    """(2N,) int32 for an (N, 4) transfer table: ``[:N]`` the next breakpoint after entry ``i``
    (N if none), ``[N:]`` the previous one before entry ``i`` (-1 if none); the breakpoints of
    :func:`transfer_breakpoints`, where the kernels split a ray segment so that the transfer
    function is linear along every piece (and partial pre-integration exact)."""
    kinks = transfer_breakpoints(table, tolerance)
    n = len(table)
    i = np.arange(n)
    if len(kinks) == 0:
        return np.concatenate([np.full(n, n), np.full(n, -1)]).astype(np.int32)
    nxt = np.searchsorted(kinks, i, side="right")
    nxt = np.where(nxt < len(kinks), kinks[np.minimum(nxt, len(kinks) - 1)], n)
    prv = np.searchsorted(kinks, i, side="left") - 1
    prv = np.where(prv >= 0, kinks[np.maximum(prv, 0)], -1)
    return np.concatenate([nxt, prv]).astype(np.int32)


class TetLocator:
    """Point location in a tetrahedral mesh: per-tetrahedron bounding boxes filter the
    candidates, barycentric coordinates (float64) decide."""

    def __init__(self, volume):
        p = volume.positions.astype(np.float64)
        self.tets = volume.tets
        self.corners = p[volume.tets]  # (M, 4, 3)
        self.lo = self.corners.min(axis=1)
        self.hi = self.corners.max(axis=1)
        self.bbox = (self.lo.min(axis=0), self.hi.max(axis=0))

    def barycentric(self, tet: int, point) -> np.ndarray:
        v = self.corners[tet]
        lam = np.linalg.solve((v[1:] - v[0]).T, np.asarray(point, np.float64) - v[0])
        return np.concatenate([[1.0 - lam.sum()], lam])

    def locate(self, point, tol: float = 1e-9):
        """``(tet, barycentric (4,))`` of a tetrahedron containing ``point`` (within ``tol``),
        the one the point is deepest inside of when several touch it; ``(-1, None)`` outside."""
        q = np.asarray(point, dtype=np.float64)
        pad = tol * float(np.abs(self.bbox[1] - self.bbox[0]).max() or 1.0)
        if np.any(q < self.bbox[0] - pad) or np.any(q > self.bbox[1] + pad):
            return -1, None
        cand = np.flatnonzero(np.all((self.lo - pad <= q) & (q <= self.hi + pad), axis=1))
        if cand.size == 0:
            return -1, None
        v = self.corners[cand]
        e = np.transpose(v[:, 1:] - v[:, :1], (0, 2, 1))  # columns = edges
        rhs = q - v[:, 0]
        ok = np.abs(np.linalg.det(e)) > 0
        lam = np.full((cand.size, 3), -np.inf)
        lam[ok] = np.linalg.solve(e[ok], rhs[ok][..., None])[..., 0]
        bary = np.concatenate([1.0 - lam.sum(axis=1, keepdims=True), lam], axis=1)
        depth = bary.min(axis=1)
        best = int(np.argmax(depth))
        if not depth[best] >= -tol:
            return -1, None
        return int(cand[best]), bary[best]


class RayFrame(NamedTuple):
    """A camera in the kernels' terms (view space, rays of depth parameter t = -z)."""

    perspective: bool
    pixel_to_u: np.ndarray  # (3,): u = (col + .5, row + .5, 1) . pixel_to_u
    pixel_to_v: np.ndarray
    uv_to_col: np.ndarray   # (3,): col + .5 = (u, v, 1) . uv_to_col
    uv_to_row: np.ndarray
    t_near: float
    t_far: float


class CameraError(ValueError):
    """A projection the ray caster cannot follow (the message says why)."""


def ray_frame(camera) -> RayFrame:
    """The image-plane coordinates of the pixel centres (the house convention: NDC
    ``x = (col + .5) / W * 2 - 1``) and the clip planes, from the camera's projection.

    Orthographic: a pixel's ray is the view-space line through ``(u, v, 0)`` along ``-z``;
    perspective: the ray from the eye along ``(u, v, -1)``. Either way ``(u, v)`` is affine in
    the pixel coordinates (off-centre projections included) and the depth ``t = -z`` runs from
    ``t_near`` to ``t_far``."""
    p = np.asarray(camera.projection, dtype=np.float64)
    w, h = camera.width, camera.height
    persp = bool(camera.is_perspective)
    if persp:
        if not np.allclose(p[3], [0.0, 0.0, -1.0, 0.0], atol=1e-12 * np.abs(p).max()):
            raise CameraError(f"perspective projection must have the last row (0, 0, -1, 0), got {p[3]}")
        offset = np.array([p[0, 3] - p[0, 2], p[1, 3] - p[1, 2]])  # NDC of the ray (u, v, -1)
        t_near = p[2, 3] / (p[2, 2] - 1.0)
        t_far = p[2, 3] / (p[2, 2] + 1.0)
    else:
        if not np.allclose(p[3], [0.0, 0.0, 0.0, 1.0], atol=1e-12):
            raise CameraError(f"orthographic projection must have the last row (0, 0, 0, 1), got {p[3]}")
        if abs(p[0, 2]) > 1e-12 or abs(p[1, 2]) > 1e-12 or abs(p[2, 0]) > 1e-12 or abs(p[2, 1]) > 1e-12:
            raise CameraError("oblique orthographic projections are not supported")
        offset = np.array([p[0, 3], p[1, 3]])
        t_near = (1.0 + p[2, 3]) / p[2, 2]
        t_far = (p[2, 3] - 1.0) / p[2, 2]
    a2 = p[:2, :2]
    if not abs(np.linalg.det(a2)) > 0:
        raise CameraError("the projection maps the image plane to a line")
    if not (np.isfinite(t_near) and np.isfinite(t_far) and t_far > t_near):
        raise CameraError(f"near and far planes must satisfy near < far, got {t_near}, {t_far}")
    # NDC (x, y) = a2 (u, v) + offset; pixel coordinates c = (x + 1) W / 2
    to_ndc = np.array([[2.0 / w, 0.0, -1.0], [0.0, 2.0 / h, -1.0]])
    inv = np.linalg.inv(a2)
    pix_to_uv = inv @ (to_ndc - np.column_stack([np.zeros((2, 2)), offset]))
    uv_to_ndc = np.column_stack([a2, offset])
    uv_to_pix = np.diag([w / 2.0, h / 2.0]) @ (uv_to_ndc + np.array([[0, 0, 1.0], [0, 0, 1.0]]))
    return RayFrame(persp, pix_to_uv[0], pix_to_uv[1], uv_to_pix[0], uv_to_pix[1],
                    float(t_near), float(t_far))
