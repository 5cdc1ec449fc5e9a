"""Keeping a dual space across edits that only move vertices (issue 15, "edits in a row").

A Crater or a propagated edit (thesis 4.2) moves some vertices and keeps the topology.  Instead of
rebuilding the whole dual space (thesis 4.1), ``updated_space`` recomputes what the move can
change, with the build's stages and parameters (``DualSpace.build``).  The space keeps no
heightmaps or Zernike magnitudes (issue 11: its size), so the heightmaps that the recomputed
region descriptors average are cast again, only around the edit:

* per-vertex spaces (``sampling == "vertex"``): frames (``frames.vertex_frames``) change only
  within three rings of a moved vertex (normal: one ring; shape operator: the neighbours'
  normals; one smoothing pass); a heightmap changes where its frame did or where its cylinder
  (radius and half-height eps: within eps * sqrt(2)) can reach a moved triangle, old or new (a
  moved triangle lies within its longest edge of its moved vertex); a region descriptor
  (equation 4.4) changes within eps (the Gaussian's cut-off) of such a vertex or of a moved one
  (old or new place).  Those descriptors are recomputed from the magnitudes of every vertex within
  eps of them (heightmaps cast in the new frames where they changed, in the stored ones
  elsewhere), which is the same sum as over the whole mesh: the result equals a fresh build with
  this eps up to float32 rounding of the ray casts.
* surface-sampled spaces (``"surface"``): the samples of the edited mesh are drawn again
  (``sampling.surface_samples``, as the build does), and the descriptors and rising frames of the
  vertices within reach (eps * sqrt(2) + the longest moved edge) + eps + the interpolation cut-off
  (1.5 spacing) of a moved vertex are recomputed from the samples around them (heightmaps at the
  samples within eps of those).  Elsewhere the stored descriptors stay: they come from the samples
  drawn before the edit, which differ from a fresh draw by the sampling's own noise (the samples
  are a deterministic but global draw), not by the edit.

eps stays the space's own (the build's fraction of the diagonal before the edit; an edit that
grows the bounding box does not rescale the descriptor), and the computation uses local
coordinates (``mesh.local_frame`` of the vertices before the edit).  A mesh whose cleaned topology
differs (faces, welds, dropped vertices) cannot be updated: ``StaleDualSpaceError``.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .dual_space import StaleDualSpaceError, mesh_hash, rising_frames
from .frames import fallback_tangent, vertex_frames, vertex_normals
from .heightmap import EmbreeIntersector, heightmaps as compute_heightmaps, surface_side
from .mesh import clean_mesh, local_frame
from .region import region_descriptors
from .sampling import face_areas, surface_samples
from .zernike import magnitudes_and_first_moment, zernike_basis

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
    f = mesh.faces
    mv = np.flatnonzero(moved)
    # a moved triangle lies within its longest edge (old or new) of its moved vertex
    touched = moved[f].any(axis=1)
    edges = np.concatenate([np.linalg.norm(p[f[touched]] - p[np.roll(f[touched], 1, axis=1)],
                                           axis=2).ravel() for p in (local, local_old)])
    longest = float(edges.max()) if len(edges) else 0.0
    reach = np.sqrt(2.0) * eps + longest  # a heightmap cylinder that can meet a moved triangle
    moved_points = np.concatenate([local[mv], local_old[mv]])
    tree = cKDTree(local)
    scene = EmbreeIntersector(local, f)
    basis = zernike_basis(int(space.grid), int(space.order))
    weighting = space.report.get("normal_weighting", "angle")
    normals_out = np.array(space.normals, dtype=np.float32)
    tu_out = np.array(space.tangent_u, dtype=np.float32)
    tv_out = np.array(space.tangent_v, dtype=np.float32)
    desc = np.array(space.descriptors, dtype=np.float32)
    grid = int(space.grid)
    cutoff = eps * (1 + 1e-9)

    if space.sampling == "surface":
        normals = vertex_normals(local, f, weighting=weighting)
        spacing = float(space.spacing) * eps
        samples = surface_samples(local, f, normals, spacing, areas=face_areas(local, f))
        stree = cKDTree(samples.points)
        desc_ids = np.flatnonzero(_within(tree, moved_points, reach + eps + 1.5 * spacing, n))
        # stage 2 sources (the samples the vertices interpolate), stage 1 sources (their regions)
        s2 = np.flatnonzero(_within(stree, local[desc_ids], 1.5 * spacing * (1 + 1e-9),
                                    len(samples.points)))
        s1 = np.flatnonzero(_within(stree, samples.points[s2], cutoff, len(samples.points)))
        c_n = samples.normals[s1]
        c_u = fallback_tangent(c_n)
        c_v = np.cross(c_n, c_u)
        hm = compute_heightmaps(local, f, samples.points[s1], c_n, c_u, c_v, eps, grid=grid,
                                intersector=scene, threads=threads)
        mags, first = magnitudes_and_first_moment(hm, basis, scale=eps)
        del hm
        rising = first[:, :1] * c_u + first[:, 1:] * c_v
        values = np.hstack([mags, rising])
        # the build's two Gaussian stages (dual_space._sampled_region) on these samples only:
        # stage 1 at s2 from s1, stage 2 at the vertices from s2
        at_s2 = region_descriptors(samples.points[s2], values, sigma=eps / 2.0, cutoff=2.0,
                                   sources=samples.points[s1], weights=samples.area[s1],
                                   threads=threads)
        out = region_descriptors(local[desc_ids], at_s2, sigma=spacing / 2.0, cutoff=3.0,
                                 sources=samples.points[s2], weights=samples.area[s2],
                                 threads=threads)
        k = mags.shape[1]
        n_d = normals[desc_ids]
        tu_d, tv_d, _ = rising_frames(n_d, out[:, k:], fallback_tangent(n_d))
        normals_out[desc_ids], tu_out[desc_ids], tv_out[desc_ids] = n_d, tu_d, tv_d
        desc[desc_ids] = out[:, :k]
        n_heightmaps = len(s1)
    else:
        # frames: recomputed, kept where no moved vertex is within FRAME_RINGS rings
        framed = _rings(f, n, moved, FRAME_RINGS)
        normals, tu, tv, _ = vertex_frames(local, f, normal_weighting=weighting)
        redo = framed | _within(tree, moved_points, reach, n)
        desc_ids = np.flatnonzero(_within(tree, np.concatenate([local[redo], local_old[mv]]),
                                          cutoff, n))
        support = np.flatnonzero(_within(tree, local[desc_ids], cutoff, n))
        new_frame = redo[support]
        normals_out[redo] = normals[redo]
        tu_out[redo], tv_out[redo] = tu[redo], tv[redo]
        side = surface_side(local, f, normals_out.astype(np.float64))[support]
        hm = compute_heightmaps(local, f, local[support], normals_out[support],
                                tu_out[support], tv_out[support], eps, grid=grid,
                                intersector=scene, threads=threads, side=side)
        mags, first = magnitudes_and_first_moment(hm, basis, scale=eps)
        del hm
        flip = support[new_frame & (first[:, 0] < 0)]  # orient_frames's rule, as the build
        tu_out[flip] *= -1.0
        tv_out[flip] *= -1.0
        sub = region_descriptors(local[support], mags, sigma=eps / 2.0, cutoff=2.0,
                                 threads=threads)
        position = -np.ones(n, dtype=np.int64)
        position[support] = np.arange(len(support))
        desc[desc_ids] = sub[position[desc_ids]]
        n_heightmaps = len(support)

    info = dict(space.report)
    info["updates"] = int(info.get("updates", 0)) + 1
    timings = {"update_s": time.perf_counter() - t0, "heightmaps_updated": int(n_heightmaps),
               "descriptors_updated": int(len(desc_ids))}
    out_space = dataclasses.replace(space, vertices=new, normals=normals_out, tangent_u=tu_out,
                                    tangent_v=tv_out, descriptors=desc, mesh_hash=digest,
                                    timings=timings, report=info)
    out_space._intersector = (origin, scale, scene)  # the scene of the new positions, reused
    return out_space
