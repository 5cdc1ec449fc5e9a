"""Detail transfer (thesis 4.2, second application; figure 4.8).

(a) The thesis's editing mask: a Gaussian-weighted extrusion of a fixed radius along the local
normal ("crater").  Vertex i at distance d from the centre moves by

    depth * g(d) * n_i,   g(d) = (exp(-d^2 / (2 sigma^2)) - exp(-r^2 / (2 sigma^2))) / (1 - exp(-r^2 / (2 sigma^2)))

for d < r (zero beyond), sigma = r / 3 by default: g(0) = 1 and g is continuous at the radius r.
Positive depth extrudes outwards along the normal, negative depth digs in.

(b) Any edit: given the mesh before and after editing the exemplar (same topology), the
displacement field of the exemplar region, expressed in the exemplar's local frame (u, v, w), is
carried to every similar region and rotated into that region's frame
(``propagate_attribute(kind="vector")``), so the propagated mesh equals editing each region by hand
(thesis 4.2) up to the interpolation error.
"""
from __future__ import annotations

import numpy as np

from .propagate import ExemplarRegion, PropagationError, exemplar_region, plan_propagation, propagate_attribute

__all__ = ["crater_displacement", "edit_displacement", "propagate_displacement", "propagate_crater",
           "propagate_edit", "most_moved_vertex", "propagate_caller_edit"]


def crater_displacement(vertices, normals, centre_position, radius, depth, sigma=None,
                        vertex_set=None) -> np.ndarray:
    """Gaussian-weighted extrusion along the per-vertex normals (thesis 4.2): (N, 3) displacement.

    Only vertices within ``radius`` (Euclidean) of ``centre_position`` move; with ``vertex_set`` only
    those vertices can move (the exemplar region, so a crater never leaks onto another sheet).
    """
    V = np.asarray(vertices, dtype=np.float64)
    Nrm = np.asarray(normals, dtype=np.float64)
    r = float(radius)
    if not np.isfinite(r) or r <= 0:
        raise PropagationError(f"crater radius must be positive, got {radius!r}")
    s = r / 3.0 if sigma is None else float(sigma)
    if not np.isfinite(s) or s <= 0:
        raise PropagationError(f"crater sigma must be positive, got {sigma!r}")
    d2 = np.einsum("ij,ij->i", V - centre_position, V - centre_position)
    floor = np.exp(-r * r / (2 * s * s))
    g = np.clip((np.exp(-d2 / (2 * s * s)) - floor) / (1.0 - floor), 0.0, None)
    g[d2 >= r * r] = 0.0
    if vertex_set is not None:
        keep = np.zeros(V.shape[0], dtype=bool)
        keep[np.asarray(vertex_set, dtype=np.int64)] = True
        g[~keep] = 0.0
    return float(depth) * g[:, None] * Nrm


def edit_displacement(original_vertices, edited_vertices, region_vertices) -> np.ndarray:
    """The exemplar edit as a displacement field: edited - original on the region, 0 elsewhere."""
    a = np.asarray(original_vertices, dtype=np.float64)
    b = np.asarray(edited_vertices, dtype=np.float64)
    if a.shape != b.shape:
        raise PropagationError(f"edited mesh has {b.shape[0]} vertices, the original has {a.shape[0]}: "
                               "the edit must keep the topology")
    out = np.zeros_like(a)
    rv = np.asarray(region_vertices, dtype=np.int64)
    out[rv] = b[rv] - a[rv]
    return out


def propagate_displacement(space, exemplar, targets, displacement, plan=None, blend=True, **plan_options):
    """Carry an exemplar displacement field to the targets in local frames; returns (new vertex
    positions (N, 3), full displacement field (N, 3), plan).  The exemplar region keeps its own
    displacement; target regions get the rotated field, faded by the border falloff."""
    disp = np.asarray(displacement, dtype=np.float64)
    base = np.zeros_like(disp)
    if plan is None:
        plan = plan_propagation(space, exemplar, targets, **plan_options)
    base[plan.exemplar.vertices] = disp[plan.exemplar.vertices]
    field, plan = propagate_attribute(space, exemplar, targets, disp, plan=plan, kind="vector",
                                      base=base, blend=blend)
    return np.asarray(space.vertices, dtype=np.float64) + field, field, plan


def propagate_crater(space, exemplar, targets, radius=None, depth=None, sigma=None, plan=None,
                     **plan_options):
    """Crater the exemplar (radius default 0.75 x the region radius, depth default 0.3 x the region
    radius) and propagate it.  Returns (new positions (N, 3), displacement (N, 3), plan)."""
    if not isinstance(exemplar, ExemplarRegion):
        exemplar = exemplar_region(space, exemplar) if plan is None else plan.exemplar
    r = 0.75 * exemplar.radius if radius is None else float(radius)
    dep = 0.3 * exemplar.radius if depth is None else float(depth)
    V = np.asarray(space.vertices, dtype=np.float64)
    disp = crater_displacement(V, space.normals, V[exemplar.centre], r, dep, sigma=sigma,
                               vertex_set=exemplar.vertices)
    return propagate_displacement(space, exemplar, targets, disp, plan=plan, **plan_options)


def propagate_edit(space, exemplar, targets, edited_vertices, plan=None, **plan_options):
    """Propagate an arbitrary edit of the exemplar (thesis 4.2): ``edited_vertices`` (N, 3) are the
    cleaned-mesh positions after editing.  Returns (new positions, displacement, plan)."""
    if not isinstance(exemplar, ExemplarRegion):
        exemplar = exemplar_region(space, exemplar) if plan is None else plan.exemplar
    disp = edit_displacement(space.vertices, edited_vertices, exemplar.vertices)
    return propagate_displacement(space, exemplar, targets, disp, plan=plan, **plan_options)


def most_moved_vertex(before, after) -> int:
    """The vertex an edit moved farthest (``before`` / ``after`` (N, 3)), -1 when none moved."""
    d = np.linalg.norm(np.asarray(after, dtype=np.float64) - np.asarray(before, dtype=np.float64), axis=1)
    return int(np.argmax(d)) if d.shape[0] and d.max() > 0 else -1


def propagate_caller_edit(space, plan, targets, before, after, blend=True):
    """Propagate an edit of the caller's mesh, the one ``space`` was built from (caller vertex k
    is cleaned vertex ``space.vertex_map[k]``): ``before`` / ``after`` (N_in, 3) the caller's
    positions before the edit (those the space was built for) and now.

    The exemplar's edit is propagated to the target regions of ``plan`` in local frames
    (:func:`propagate_edit`). Returns ``(positions, outside)``: ``after`` with every target
    region's vertices moved to ``before`` + the propagated displacement (N_in, 3), and the caller
    vertices the edit moved outside the exemplar region (N_in,) bool, which are not propagated."""
    b = np.asarray(before, dtype=np.float64)
    a = np.asarray(after, dtype=np.float64)
    n_in = len(space.vertex_map)
    if b.shape != (n_in, 3) or a.shape != (n_in, 3):
        raise PropagationError(f"before {b.shape} and after {a.shape} must both be ({n_in}, 3): "
                               "the edit must keep the topology")
    mapped = space.vertex_map >= 0
    edited = np.asarray(space.vertices, dtype=np.float64).copy()
    edited[space.vertex_map[mapped]] = a[mapped]
    _, field, _ = propagate_edit(space, plan.exemplar, targets, edited, plan=plan, blend=blend)
    in_targets = np.zeros(n_in, dtype=bool)
    in_targets[space.caller_vertices(np.unique(plan.vertices))] = True
    in_exemplar = np.zeros(n_in, dtype=bool)
    in_exemplar[space.caller_vertices(plan.exemplar.vertices)] = True
    moved = np.linalg.norm(a - b, axis=1) > 0
    result = a.copy()
    result[in_targets] = b[in_targets] + space.to_caller(field, fill=0.0)[in_targets]
    return result, moved & ~in_exemplar
