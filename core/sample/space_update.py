"""Keeping a dual space across edits that only move vertices (issue 15, "edits in a row").

A Crater or a propagated edit (thesis 4.2) moves some vertices and keeps the topology.  Instead of
rebuilding the whole dual space (thesis 4.1), ``updated_space`` recomputes what the move can
change, with the build's stages and parameters (``DualSpace.build``):

* frames (``frames.vertex_frames``): a vertex normal depends on its one ring, the shape operator
  on the normals of its neighbours and is smoothed over the one ring once, so frames change only
  within three rings of a moved vertex;
* heightmaps (``heightmap.heightmaps``) of those vertices and of every vertex whose heightmap
  cylinder (radius and half-height eps around it: within eps * sqrt(2)) can reach a moved
  triangle, old or new (a moved triangle lies within its longest edge of its moved vertex);
  then their frame orientation (``orient_frames``) and Zernike magnitudes;
* region descriptors (equation 4.4) of every vertex within eps (the Gaussian's cut-off) of a
  vertex whose magnitudes changed or that moved (old or new position), computed on those
  vertices and their eps-neighbourhoods, which is the same sum as over the whole mesh.

Everything else is kept as stored.  eps stays the space's own (the build's fraction of the
diagonal before the edit; an edit that grows the bounding box does not rescale the descriptor),
and the computation uses the build's local frame (``mesh.local_frame`` of the vertices before the
edit), so the result equals a fresh build with that eps up to float32 rounding of the ray casts.
A mesh whose cleaned topology differs (faces, welds, dropped vertices) cannot be updated:
``StaleDualSpaceError``.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .dual_space import StaleDualSpaceError, mesh_hash, orient_frames
from .frames import vertex_frames
from .heightmap import EmbreeIntersector, heightmaps as compute_heightmaps, surface_side
from .mesh import clean_mesh, local_frame
from .region import region_descriptors
from .zernike import magnitudes as zernike_magnitudes, zernike_basis

__all__ = ["updated_space", "FRAME_RINGS"]

#: Rings around a moved vertex whose frames can change (normals 1, shape operator 2, smoothing 3).
FRAME_RINGS = 3


def _rings(faces, n, seeds, rings):
    f = np.asarray(faces, dtype=np.int64)
    a = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    b = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    adj = sp.csr_matrix((np.ones(2 * len(a), np.int8), (np.r_[a, b], np.r_[b, a])), shape=(n, n))
    mask = np.asarray(seeds, dtype=bool).copy()
    for _ in range(rings):
        mask |= (adj @ mask.astype(np.int8)) > 0
    return mask


def _within(tree, points, radius, n):
    """Mask (n,) of the tree's points within ``radius`` of any of ``points``."""
    mask = np.zeros(n, dtype=bool)
    if len(points):
        hits = tree.query_ball_point(points, radius)
        if len(hits):
            mask[np.concatenate([np.asarray(h, dtype=np.int64) for h in hits])] = True
    return mask


def updated_space(space, vertices, faces, name="mesh", threads=2):
    """The dual space of the caller mesh (``vertices``, ``faces``), which differs from the one
    ``space`` was built for only in vertex positions (module docstring).  Returns a new
    ``DualSpace`` (the input is not changed) with the new mesh hash; ``timings`` holds
    ``update_s`` and the counts of recomputed heightmaps and descriptors.  Raises
    ``StaleDualSpaceError`` when the cleaned topology differs, ``MeshError`` for a bad mesh."""
    t0 = time.perf_counter()
    mesh = clean_mesh(vertices, faces, name=name)
    if (mesh.vertex_map.shape != space.vertex_map.shape
            or not np.array_equal(mesh.vertex_map, space.vertex_map)
            or not np.array_equal(mesh.faces, space.faces)):
        raise StaleDualSpaceError(f"{name}: the mesh's topology changed since the similarity "
                                  "space was built: rebuild it")
    digest = mesh_hash(vertices, faces)
    old = np.asarray(space.vertices, dtype=np.float64)
    new = mesh.vertices
    moved = np.any(new != old, axis=1)
    n = len(new)
    if not moved.any():
        return dataclasses.replace(space, mesh_hash=digest,
                                   timings={"update_s": time.perf_counter() - t0,
                                            "heightmaps_updated": 0, "descriptors_updated": 0})
    origin, scale = local_frame(old, name=name)  # the build's frame (module docstring)
    local = (new - origin) / scale
    local_old = (old - origin) / scale
    eps = float(space.eps) / scale
    grid, order = int(space.grid), int(space.order)
    weighting = space.report.get("normal_weighting", "angle")

    # frames: recomputed, kept where no moved vertex is within FRAME_RINGS rings
    framed = _rings(mesh.faces, n, moved, FRAME_RINGS)
    normals, tu, tv, _ = vertex_frames(local, mesh.faces, normal_weighting=weighting)
    out_normals = np.array(space.normals, dtype=np.float64)
    out_tu = np.array(space.tangent_u, dtype=np.float64)
    out_tv = np.array(space.tangent_v, dtype=np.float64)

    # heightmaps: frames changed, or the heightmap cylinder reaches a moved triangle
    f = mesh.faces
    touched = moved[f].any(axis=1)
    edges = np.concatenate([np.linalg.norm(p[f[touched]] - p[np.roll(f[touched], 1, axis=1)],
                                           axis=2).ravel() for p in (local, local_old)])
    reach = np.sqrt(2.0) * eps + (edges.max() if len(edges) else 0.0)
    tree = cKDTree(local)
    mv = np.flatnonzero(moved)
    redo = framed | _within(tree, np.concatenate([local[mv], local_old[mv]]), reach, n)
    ids = np.flatnonzero(redo)
    hm = compute_heightmaps(local, f, local[ids], normals[ids], tu[ids], tv[ids], eps, grid=grid,
                            intersector=EmbreeIntersector(local, f), threads=threads,
                            side=surface_side(local, f, normals)[ids])
    tu_r, tv_r, hm = orient_frames(tu[ids], tv[ids], hm)
    mags_r = zernike_magnitudes(hm, zernike_basis(grid, order), scale=eps)
    out_normals[ids], out_tu[ids], out_tv[ids] = normals[ids], tu_r, tv_r
    heights = np.array(space.heightmaps, copy=True)
    heights[ids] = hm * np.float32(scale)
    mags = np.array(space.magnitudes, copy=True)
    mags[ids] = mags_r

    # region descriptors within eps of a changed magnitude or a moved vertex (old or new place)
    cutoff = eps * (1 + 1e-9)
    changed = np.union1d(ids, mv)
    desc_ids = np.flatnonzero(_within(tree, np.concatenate([local[changed], local_old[mv]]),
                                      cutoff, n))
    support = np.flatnonzero(_within(tree, local[desc_ids], cutoff, n))
    sub = region_descriptors(local[support], mags[support], sigma=eps / 2.0, cutoff=2.0)
    position = -np.ones(n, dtype=np.int64)
    position[support] = np.arange(len(support))
    desc = np.array(space.descriptors, copy=True)
    desc[desc_ids] = sub[position[desc_ids]]

    info = dict(space.report)
    info["updates"] = int(info.get("updates", 0)) + 1
    timings = {"update_s": time.perf_counter() - t0, "heightmaps_updated": int(len(ids)),
               "descriptors_updated": int(len(desc_ids))}
    return dataclasses.replace(space, vertices=new, normals=out_normals, tangent_u=out_tu,
                               tangent_v=out_tv, heightmaps=heights, magnitudes=mags,
                               descriptors=desc, mesh_hash=digest, timings=timings, report=info)
