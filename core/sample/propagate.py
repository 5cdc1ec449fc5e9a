"""Propagating mesh processing from a local exemplar to similar regions (thesis 4.1, "Propagating
Mesh Processing"; 4.2): the plan and the transfer of values.

The stages, one module each:

1. regions and frames (``exemplar``): the exemplar region and the target regions (balls around
   the similar centres, edge-connected to them), each with a local frame (u, v, w); by default
   (``frame="region"``) the centre vertex's frame turned onto the region's mean normal,
   ``frame="vertex"`` keeps the centre vertex's own frame;
2. alignment (``alignment``): per target, the rotation alpha in its tangent plane (and a small
   translation and height offset) that best aligns its heights with the exemplar's: coarse on
   the stored heightmaps, then Gauss-Newton on the region heights;
3. location (``patch_locator``): every target vertex mapped into the exemplar's (u, v) plane
   and located on the exemplar triangles (barycentric weights);
4. transfer (``propagate_attribute``, here): the exemplar's values interpolated at the located
   points and blended into each target with a smoothstep falloff over the outer ``blend_band``
   of the region radius.  One mechanism serves UVs, displacements (``kind="vector"``: rotated
   from the exemplar frame into each target frame) and any per-vertex attribute (colours,
   weights).

``plan_propagation`` runs stages 1-3 in local coordinates: the mesh translated to the exemplar
centre and divided by a power of two near the exemplar radius, so a mesh 1e8 from the origin or
1e-30 / 1e30 across is aligned with the same (absolute) tolerances as one of unit size; the plan's
lengths are mapped back to the mesh's units.

Why region frames and the offset model (measured on the planted re-triangulated copies of
tests/core/test_propagate.py, ``sample_synthetic.planted_surface(copies=4, distractors=2)``, every
copy mapped, median error of the mapped points in eps): the query's centre vertices sit on the
steep flank of the bump-beside-dimple feature, their one-ring normals are 14-41 degrees off the
base plane and differ by up to 27 degrees between copies, so orthogonal projections of the copies
differ by a foreshortening no rigid motion of the plane absorbs; removing each side's plane then
removes the feature's dominant odd (linear) part, leaves a shape close to symmetric under a half
turn, and a fit about 160-180 degrees off can score lower than the true one.  The search is not
at fault (refined from 36 starts, the global minimum of the cost is the wrong one), nor is the
180-degree frame orientation of ``dual_space.orient_frames`` (the same result without it).
Which copy fails depends on the normals: with the one-ring (vertex) frames and plane model the
test's seeds 7 and 8 give a largest error of 1.09 eps with angle-weighted normals (0.175 with
area-weighted ones); over seeds 0-19 (60 copies) 4 (angle) and 6 (area) copies are above
0.2 eps.  Region frames + offset model + 0.75 margin: largest error 0.086 eps, none above 0.2,
median 0.026, with either normal weighting (region frames with the plane model: 2-4 failures;
the offset model with vertex frames: 34, the frame tilt then is not compensated at all).

Translation starts: with surface-sampled descriptors the query's target centres lie farther from
the points that correspond to the exemplar centre (90th percentile 0.39 feature radii, largest
0.42), and a target that needs a translation of ~0.6 of the region radius was out of reach of the
refinement started from zero translation: seeds 6 and 16 (either weighting) mapped one copy
1.06 / 0.98 eps off, a half-turn fit whose cost was 1.9x / 4.9x that of the true motion refined
from the planted one.  Every start is therefore also tried with the translation that takes the
target feature's centroid (points weighted by their squared height above their least-squares
plane, ``alignment.feature_centroids``) onto the exemplar's under the start's angle; the cheaper
of the two is refined.  Seeds 0-19, both weightings (120 copies per sampling): surface samples
largest error 0.115 eps (was 1.06), none above 0.2 (was 4); per vertex 0.091 (was 0.126).  With
the scan around each start narrowed from +-3 to +-1 coarse steps (``_SCAN_STEPS``: the same errors
on those 240 copies) the plan for 50 targets on the 134K scan costs what it did without the
translation starts.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .alignment import (_HeightRaster, _coarse_candidates, _map_points, _plane_fit, _plane_residual,
                        _rigid_refine, _rotation_scan, _target_samples, coarse_rotation, feature_centroids,
                        rotated_heightmaps)
from .exemplar import (ExemplarRegion, PropagationError, _balls, _connected_part, _region_parts,
                       exemplar_region, falloff_weight, local_coordinates, local_frame,
                       region_normals, transport_frames, vertex_adjacency, vertex_vector_areas)
from .patch_locator import PatchLocator

__all__ = ["PropagationError", "ExemplarRegion", "PatchLocator", "PropagationPlan",
           "exemplar_region", "local_frame", "local_coordinates", "vertex_vector_areas",
           "transport_frames", "region_normals", "vertex_adjacency",
           "rotated_heightmaps", "coarse_rotation", "falloff_weight", "plan_propagation",
           "propagate_attribute"]


# --------------------------------------------------------------------------- the plan
@dataclass
class PropagationPlan:
    """Everything that does not depend on the propagated values (reuse it for several attributes).

    Per target t: centre, alpha (radians), translation (2,) in the exemplar's (u, v) plane, cost
    (mean squared detrended height difference), frame (origin, axes).  Per affected target vertex (all
    targets concatenated): vertex id, owner target, falloff weight, exemplar corners (local ids into
    exemplar.vertices) and barycentric weights, hit (inside the exemplar footprint).
    """
    exemplar: ExemplarRegion
    exemplar_axes: np.ndarray
    exemplar_uvw: np.ndarray
    centres: np.ndarray
    alphas: np.ndarray
    costs: np.ndarray
    origins: np.ndarray
    axes: np.ndarray
    vertices: np.ndarray
    owner: np.ndarray
    weights: np.ndarray
    corners: np.ndarray
    bary: np.ndarray
    hit: np.ndarray
    n_vertices: int
    timings: dict = field(default_factory=dict)
    translations: np.ndarray = None

    def target_vertices(self, t) -> np.ndarray:
        return self.vertices[self.owner == t]


@dataclass
class _Local:
    """The mesh of a dual space in the plan's local coordinates (what ``exemplar_region`` reads)."""
    vertices: np.ndarray
    faces: np.ndarray
    eps: float
    vertex_faces: object = None  # the space's, when it keeps them


_RASTER_CELLS = 96  # raster cells across the exemplar region (2 R)
_SEARCH_POINTS = 64  # points per target in the multi-start stage of the fine search
# its raster samples and residuals in single precision (it only picks each target's start; the
# winner's polish on up to max_points points stays float64)
_SEARCH_DTYPE = np.float32
# coarse steps scanned on either side of each start before its refinement: 1 (was 3 before the
# translation starts; the same mapping errors over propagation seeds 0-19 with either sampling,
# and the plan's cost back to what it was without the translation starts)
_SCAN_STEPS = 1


def _local_unit(radius) -> float:
    """The plan's length unit: the power of two nearest the exemplar radius (exact division)."""
    r = float(radius)
    if not (np.isfinite(r) and r > 0):
        raise PropagationError(f"exemplar radius must be positive, got {radius!r}")
    return float(2.0 ** np.round(np.log2(r)))


def plan_propagation(space, exemplar, targets, blend_band=0.2, coarse_step=1.0, max_points=256,
                     refine=True, candidates=4, uniform_starts=8, adjacency=None,
                     frame="region", align_margin=0.75, height_model="offset",
                     translation_starts=True) -> PropagationPlan:
    """Align every target region with the exemplar and locate its vertices on the exemplar patch.

    exemplar: an ExemplarRegion or a centre vertex id (radius eps); targets: centre vertex ids (for
    example ``similar_regions(...).centres``).  Target regions are the vertices within the exemplar
    radius of the target centre, edge-connected to it inside that ball.  ``frame``: "region"
    (default: each centre's frame transported onto its region's mean normal, module docstring) or
    "vertex" (the centre vertex's own frame); ``align_margin``: how much wider than the exemplar
    region the exemplar height field used by the fine alignment is (0: the region itself), also
    the largest translation accepted (at least half the radius); ``height_model``: "offset"
    (default, rigid motion plus a height offset) or "plane" (each side's least-squares plane
    removed first); ``translation_starts``: also start the fine search from the translation that
    matches the exemplar's and the target's feature centroids (module docstring; needs
    ``refine``).  ``frame="vertex", align_margin=0, height_model="plane",
    translation_starts=False`` is the earlier behaviour.
    """
    import time

    t0 = time.perf_counter()
    V = np.asarray(space.vertices, dtype=np.float64)
    n = V.shape[0]
    F = np.asarray(space.faces, dtype=np.int64)
    if not isinstance(exemplar, ExemplarRegion):
        exemplar = exemplar_region(space, exemplar, adjacency=adjacency)
    targets = np.asarray(targets, dtype=np.int64).ravel()
    if targets.shape[0] and (targets.min() < 0 or targets.max() >= n):
        raise PropagationError(f"target centre out of range (mesh has {n} vertices)")
    if frame not in ("region", "vertex"):
        raise PropagationError(f"unknown frame {frame!r} (use 'region' or 'vertex')")
    if height_model not in ("offset", "plane"):
        raise PropagationError(f"unknown height_model {height_model!r} (use 'offset' or 'plane')")
    if not align_margin >= 0:
        raise PropagationError(f"align_margin must be >= 0, got {align_margin!r}")
    # local coordinates (module docstring): origin the exemplar centre, unit ~ the exemplar radius
    world_vertices = V
    unit = _local_unit(exemplar.radius)
    V = (V - V[exemplar.centre]) / unit
    cached_faces = getattr(space, "vertex_faces", None)
    local_space = _Local(V, F, float(space.eps) / unit, cached_faces if callable(cached_faces) else None)
    R = exemplar.radius / unit
    e_origin, e_axes = V[exemplar.centre], local_frame(space, exemplar.centre)[1]
    if frame == "region":
        # directions only (region_normals): the space's own, computed once, when it keeps them
        cached = getattr(space, "vertex_vector_areas", None)
        vector_areas = cached() if callable(cached) else vertex_vector_areas(V, F)
        e_axes = transport_frames(e_axes[None], region_normals(
            vector_areas, exemplar.vertices, np.zeros(exemplar.vertices.shape[0], np.int64), 1))[0]
    e_uvw = local_coordinates(V[exemplar.vertices], e_origin, e_axes)
    local_id = -np.ones(n, dtype=np.int64)
    local_id[exemplar.vertices] = np.arange(exemplar.vertices.shape[0])
    locator = PatchLocator(e_uvw[:, :2], local_id[exemplar.faces])
    T = targets.shape[0]
    timings = {}
    if T == 0:
        empty_i = np.zeros(0, dtype=np.int64)
        return PropagationPlan(exemplar, e_axes, e_uvw * unit, targets, np.zeros(0), np.zeros(0),
                               np.zeros((0, 3)), np.zeros((0, 3, 3)), empty_i, empty_i, np.zeros(0),
                               np.zeros((0, 3), dtype=np.int64), np.zeros((0, 3)),
                               np.zeros(0, dtype=bool), n, timings, np.zeros((0, 2)))
    # target regions: ball of radius R, connected to the centre; the exemplar keeps its own values
    in_exemplar = np.zeros(n, dtype=bool)
    in_exemplar[exemplar.vertices] = True
    ball_candidates = None
    cached_tree = getattr(space, "vertex_tree", None)
    if callable(cached_tree):
        # a superset of every ball from the space's k-d tree (radius widened far beyond the
        # rounding of either frame), tested exactly below: the same balls, without a pass over
        # every vertex per target
        tree, t_origin, t_scale = cached_tree()
        t_centres = (world_vertices[targets] - t_origin) / t_scale
        ball_candidates = tree.query_ball_point(t_centres, exemplar.radius / t_scale * (1 + 1e-6) + 1e-12)
    balls = _balls(V, V[targets], R, candidates=ball_candidates)
    graph = None
    if adjacency is None:
        cached_graph = getattr(space, "edge_adjacency", None)
        graph = cached_graph() if callable(cached_graph) else None
        parts = _region_parts(F, n, balls, targets, adjacency=graph)
    else:
        parts = [_connected_part(adjacency, b, c) for b, c in zip(balls, targets)]
    whole = parts
    parts = [p[~in_exemplar[p]] for p in parts]
    counts = np.array([p.shape[0] for p in parts])
    verts = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
    owner = np.repeat(np.arange(T), counts)
    timings["regions_s"] = time.perf_counter() - t0
    # frames and target-local coordinates
    origins = V[targets]
    axes = np.stack([np.asarray(space.tangent_u, dtype=np.float64)[targets],
                     np.asarray(space.tangent_v, dtype=np.float64)[targets],
                     np.asarray(space.normals, dtype=np.float64)[targets]], axis=1)  # (T, 3, 3)
    if frame == "region":
        sizes = np.array([p.shape[0] for p in whole])
        axes = transport_frames(axes, region_normals(vector_areas, np.concatenate(whole),
                                                     np.repeat(np.arange(T), sizes), T))
    uvw = np.einsum("mij,mj->mi", axes[owner], V[verts] - origins[owner])
    # rotation search: coarse on the centres' heightmaps (cast on demand), fine on the region heights
    t1 = time.perf_counter()
    pair = np.asarray(space.heightmaps_at(np.concatenate([[exemplar.centre], targets])),
                      dtype=np.float64) / unit
    timings["heightmaps_s"] = time.perf_counter() - t1
    G = pair.shape[-1]
    cc = (np.arange(G) + 0.5) / G * 2 - 1
    gu, gv = np.meshgrid(cc, cc)
    pair = _plane_residual(np.broadcast_to(gu, pair.shape), np.broadcast_to(gv, pair.shape), pair,
                           np.isfinite(pair))
    _, coarse_cost, coarse_angles = coarse_rotation(pair[0], pair[1:], step_degrees=coarse_step)
    starts = _coarse_candidates(coarse_cost, coarse_angles, candidates)  # (T, M)
    if uniform_starts:
        # the heightmap comparison can miss the right basin when the centre vertices sit at
        # different places of the feature: also start the rigid refinement from evenly spread angles
        spread = np.deg2rad(np.arange(uniform_starts) * 360.0 / uniform_starts)
        starts = np.concatenate([starts, np.broadcast_to(spread, (T, uniform_starts))], axis=1)
    M = starts.shape[1]
    timings["coarse_s"] = time.perf_counter() - t1 - timings["heightmaps_s"]
    t_raster = time.perf_counter()
    # the exemplar's shape for the alignment: its heights (detrended by the region's plane for the
    # "plane" model) over a ball (1 + align_margin) R wide, so that target points shifted by the
    # translation still find exemplar surface under them (values are still read from the region)
    plane = _plane_fit(e_uvw[:, 0], e_uvw[:, 1], e_uvw[:, 2])
    if align_margin > 0:
        wide_candidates = None
        if callable(cached_tree):  # the wide ball's candidates from the k-d tree, as for the targets
            tree, t_origin, t_scale = cached_tree()
            wide_candidates = tree.query_ball_point(
                (world_vertices[exemplar.centre] - t_origin) / t_scale,
                (1.0 + align_margin) * exemplar.radius / t_scale * (1 + 1e-6) + 1e-12)
        wide = exemplar_region(local_space, exemplar.centre, radius=(1.0 + align_margin) * R,
                               adjacency=adjacency if adjacency is not None else graph,
                               candidates=wide_candidates)
        w_uvw = local_coordinates(V[wide.vertices], e_origin, e_axes)
        wide_id = -np.ones(n, dtype=np.int64)
        wide_id[wide.vertices] = np.arange(wide.vertices.shape[0])
        w_locator = PatchLocator(w_uvw[:, :2], wide_id[wide.faces])
    else:
        w_uvw, w_locator = e_uvw, locator
    offset = height_model == "offset"
    if offset:
        w_heights = w_uvw[:, 2]
    else:
        w_heights = w_uvw[:, 2] - (plane[0] + plane[1] * w_uvw[:, 0] + plane[2] * w_uvw[:, 1])
    raster = _HeightRaster(w_locator, w_heights, (1.0 + align_margin) * R,
                           resolution=int(round(_RASTER_CELLS * (1.0 + align_margin))),
                           limit=max(0.5, align_margin) * R)
    timings["raster_s"] = time.perf_counter() - t_raster
    t_fine = time.perf_counter()
    # stage 1: every target x every start at once (rows t * M + m) on a sparse point subsample
    few, fvalid = _target_samples(uvw, owner, T, min(_SEARCH_POINTS, max_points))
    fheights = (np.where(fvalid, few[:, :, 2], np.nan) if offset
                else _plane_residual(few[:, :, 0], few[:, :, 1], few[:, :, 2], fvalid))
    pts_m, valid_m, heights_m = (np.repeat(x, M, axis=0) for x in (few, fvalid, fheights))
    # every start is scanned without translation and tried at its own angle with the translation
    # that matches the two features' centroids (``translation_starts``): a target centre a large
    # fraction of the radius off the point that corresponds to the exemplar centre is out of the
    # refinement's reach from zero translation, and a half-turn fit near it can win (module
    # docstring); the cheaper of the two goes on to the refinement
    alphas, costs = _rotation_scan(raster, pts_m, heights_m, valid_m, starts.ravel(),
                                   np.deg2rad(_SCAN_STEPS * coarse_step), np.deg2rad(coarse_step), offset=offset,
                                   dtype=_SEARCH_DTYPE)
    translations = np.zeros((T * M, 2))
    if translation_starts and refine:  # (the scan-only search keeps zero translation)
        gc = (np.arange(raster.res) + 0.5) / raster.res * 2 - 1
        gu, gv = np.meshgrid(gc * raster.radius, gc * raster.radius)
        in_region = (np.hypot(gu, gv) <= R) & np.isfinite(raster.grid)
        e_centroid = feature_centroids(gu[None], gv[None], raster.grid[None], in_region[None])[0]
        t_centroids = np.repeat(feature_centroids(few[:, :, 0], few[:, :, 1], few[:, :, 2], fvalid), M, axis=0)
        moved_alphas, moved_costs, moves = _rotation_scan(
            raster, pts_m, heights_m, valid_m, starts.ravel(), 0.0, np.deg2rad(coarse_step),
            offset=offset, centroids=(e_centroid, t_centroids), dtype=_SEARCH_DTYPE)
        moved = moved_costs < costs  # per start, the better of the two goes on to the refinement
        alphas = np.where(moved, moved_alphas, alphas)
        costs = np.where(moved, moved_costs, costs)
        translations = np.where(moved[:, None], moves, translations)
    if refine:
        alphas, translations, costs = _rigid_refine(raster, pts_m, heights_m, valid_m, alphas, iterations=6,
                                                    start_translation=translations, offset=offset,
                                                    dtype=_SEARCH_DTYPE)
    pick = np.arange(T) * M + np.argmin(costs.reshape(T, M), axis=1)
    alphas, translations, costs = alphas[pick], translations[pick], costs[pick]
    # stage 2: polish the winner of each target on up to max_points vertices
    pts, pvalid = _target_samples(uvw, owner, T, max_points)
    heights = (np.where(pvalid, pts[:, :, 2], np.nan) if offset
               else _plane_residual(pts[:, :, 0], pts[:, :, 1], pts[:, :, 2], pvalid))
    if refine:
        alphas, translations, costs = _rigid_refine(raster, pts, heights, pvalid, alphas, iterations=8,
                                                    start_translation=translations, offset=offset)
    else:
        alphas, costs = _rotation_scan(raster, pts, heights, pvalid, alphas, np.deg2rad(coarse_step),
                                       np.deg2rad(0.05), offset=offset)
    timings["fine_s"] = time.perf_counter() - t_fine
    timings["rotation_s"] = time.perf_counter() - t1
    # map every target vertex into the exemplar plane and locate it on the exemplar triangles
    t2 = time.perf_counter()
    mu, mv = _map_points(uvw[:, 0], uvw[:, 1], alphas[owner], translations[owner, 0], translations[owner, 1])
    mapped = np.stack([mu, mv], axis=1)
    corners, bary, hit = locator.weights(mapped)
    dist = np.linalg.norm(V[verts] - origins[owner], axis=1)
    weights = falloff_weight(dist, R, blend_band)
    timings["locate_s"] = time.perf_counter() - t2
    timings["plan_s"] = time.perf_counter() - t0
    return PropagationPlan(exemplar, e_axes, e_uvw * unit, targets, alphas, costs * unit ** 2,
                           world_vertices[targets], axes, verts, owner, weights, corners, bary, hit,
                           n, timings, translations * unit)


def propagate_attribute(space, exemplar, targets, values, plan=None, kind="scalar", base=None,
                        blend=True, **plan_options):
    """Carry a per-vertex attribute from the exemplar region to every target region (thesis 4.1).

    values: (N,) or (N, C) per cleaned-mesh vertex; only the exemplar region's rows are read.
    kind "scalar": components are interpolated as they are (UVs, colours, weights);
    kind "vector": (N, 3) world vectors (displacements) are expressed in the exemplar frame
    (u, v, w), interpolated, rotated by -alpha into each target frame and back to world axes.
    base: the values the targets blend with (default ``values``; for a displacement field that is 0
    outside the exemplar).  blend False assigns the propagated value (weight 1) in the whole region.
    Where target regions overlap, the region whose falloff weight is larger wins.  The exemplar
    region keeps its own values.  Returns (N, C) (or (N,)) float64 and the plan.
    """
    if plan is None:
        plan = plan_propagation(space, exemplar, targets, **plan_options)
    vals = np.asarray(values, dtype=np.float64)
    squeeze = vals.ndim == 1
    if squeeze:
        vals = vals[:, None]
    if vals.shape[0] != plan.n_vertices:
        raise PropagationError(f"values have {vals.shape[0]} rows, the mesh has {plan.n_vertices} vertices")
    ex = vals[plan.exemplar.vertices]
    if kind == "vector":
        if vals.shape[1] != 3:
            raise PropagationError("vector attributes must be (N, 3)")
        ex = ex @ plan.exemplar_axes.T  # world -> exemplar (u, v, w)
    elif kind != "scalar":
        raise PropagationError(f"unknown attribute kind {kind!r} (use 'scalar' or 'vector')")
    prop = np.einsum("mk,mkc->mc", plan.bary, ex[plan.corners])
    if kind == "vector":
        ca = np.cos(plan.alphas)[plan.owner]
        sa = np.sin(plan.alphas)[plan.owner]
        du = ca * prop[:, 0] + sa * prop[:, 1]  # R(-alpha) applied to (du', dv')
        dv = -sa * prop[:, 0] + ca * prop[:, 1]
        local = np.stack([du, dv, prop[:, 2]], axis=1)
        prop = np.einsum("mi,mij->mj", local, plan.axes[plan.owner])  # target local -> world
    out = vals.copy() if base is None else np.array(base, dtype=np.float64).reshape(vals.shape)
    if plan.vertices.shape[0]:
        w = plan.weights if blend else np.ones_like(plan.weights)
        # one value per vertex: the covering region with the largest weight
        order = np.lexsort((-w, plan.vertices))
        first = np.ones(order.shape[0], dtype=bool)
        first[1:] = plan.vertices[order][1:] != plan.vertices[order][:-1]
        sel = order[first]
        vid = plan.vertices[sel]
        ws = w[sel][:, None]
        if blend:
            out[vid] = ws * prop[sel] + (1.0 - ws) * out[vid]
        else:
            out[vid] = prop[sel]
    return (out[:, 0] if squeeze else out), plan
