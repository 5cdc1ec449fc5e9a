"""``python -m core.sample query|propagate`` (thesis 4.1 dual-space queries, 4.2 applications).

query MESH SPACE.npz --vertex I [--threshold T | --k K] [--region-radius R]
    prints one JSON line: the non-overlapping similar region centres (caller vertex, cleaned
    vertex, dual distance).
propagate MESH SPACE.npz --vertex I --apply uv|crater|edit [--edited EDITED] [--threshold T | --k K]
    [--region-radius R] [--out OUT.obj]
    writes the mesh (caller's vertex order and faces) with the propagated UVs (vt lines, disc
    coordinates mapped to [0, 1]: (uv + 1) / 2; faces outside every region have no vt) or the
    displaced vertices, and prints one JSON line (regions, alphas, time_s).

Vertex indices are the caller's (the input file's); they go through the dual space's
vertex_map.  --region-radius is a fraction of the bounding-box diagonal (like build's --radius;
default: the dual space's own radius, i.e. the exemplar region is the heightmap disc).  Without
--threshold or --k the threshold is the dual space's documented default (DualSpace.default_threshold).
Errors: one line naming the file on stderr, exit status 2.
"""
from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

__all__ = ["register", "write_obj", "check_output", "check_arguments"]


def register(subparsers) -> None:
    """Add the ``query`` and ``propagate`` subcommands to the ``python -m core.sample`` parser."""
    for name, helptext in (("query", "similar, non-overlapping regions of a vertex (JSON)"),
                           ("propagate", "propagate a UV map, a crater or an edit to similar regions")):
        p = subparsers.add_parser(name, help=helptext)
        p.add_argument("mesh", help="the triangle mesh the dual space was built from")
        p.add_argument("space", help="dual space .npz from `build`")
        p.add_argument("--vertex", type=int, required=True, help="exemplar vertex (file index)")
        g = p.add_mutually_exclusive_group()
        g.add_argument("--threshold", type=float, help="dual distance threshold tau")
        g.add_argument("--k", type=int, help="number of most similar non-overlapping regions")
        p.add_argument("--region-radius", type=float, default=None,
                       help="exemplar region radius, fraction of the bbox diagonal (default: the space's)")
        if name == "propagate":
            p.add_argument("--apply", choices=("uv", "crater", "edit"), required=True)
            p.add_argument("--edited", help="the mesh after editing the exemplar (same topology), for --apply edit")
            p.add_argument("--method", choices=("mvc", "xatlas"), default="mvc", help="UV method for --apply uv")
            p.add_argument("--crater-radius", type=float, default=0.75,
                           help="crater radius as a fraction of the region radius")
            p.add_argument("--depth", type=float, default=0.3,
                           help="crater extrusion along the normal, fraction of the region radius (negative digs in)")
            p.add_argument("--out", required=True, help="output .obj")
            p.set_defaults(func=_propagate)
        else:
            p.set_defaults(func=_query)


def check_output(path) -> None:
    """ValueError unless ``path`` can be written: its folder exists and is writable, and it is
    not a folder (checked before any work)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise ValueError(f"{path}: is a folder, not an output file")
    if not os.path.isdir(folder):
        raise ValueError(f"{path}: the output folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise ValueError(f"{path}: the output folder {folder} is not writable")


def _finite(value, flag, low=None, high=None, low_open=False):
    if value is None:
        return
    ok = np.isfinite(value) and (low is None or (value > low if low_open else value >= low)) and (
        high is None or value <= high)
    if not ok:
        lo = "" if low is None else ("(" if low_open else "[") + f"{low:g}"
        hi = "" if high is None else f"{high:g}]"
        where = f" in {lo or '(-inf'}, {hi or 'inf)'}" if (low is not None or high is not None) else ""
        raise ValueError(f"{flag} must be a finite number{where}, got {value}")


def check_arguments(args) -> None:
    """The query/propagate parameters, checked before any file is read (ValueError naming the
    parameter)."""
    _finite(args.threshold, "--threshold", 0.0)
    if args.k is not None and args.k < 1:
        raise ValueError(f"--k must be at least 1, got {args.k}")
    _finite(args.region_radius, "--region-radius", 0.0, 1.0, low_open=True)
    if getattr(args, "apply", None) is not None:
        _finite(args.crater_radius, "--crater-radius", 0.0, 1.0, low_open=True)
        _finite(args.depth, "--depth")
        if args.apply == "edit" and not args.edited:
            raise ValueError("--apply edit needs --edited EDITED_MESH")
        check_output(args.out)


def _fail(msg, path=None) -> int:
    """One line on stderr, naming the file when the message does not already."""
    text = str(msg)
    if path is not None and str(path) not in text:
        text = f"{path}: {text}"
    print(f"error: {text}", file=sys.stderr)
    return 2


def _load(args):
    from .dual_space import DualSpace
    from .mesh import load_mesh

    vertices, faces = load_mesh(args.mesh)
    space = DualSpace.load(args.space, vertices, faces)
    n_in = len(space.vertex_map)
    if not 0 <= args.vertex < n_in:
        raise ValueError(f"{args.mesh}: vertex {args.vertex} out of range (the file has {n_in} vertices)")
    cleaned = int(space.vertex_map[args.vertex])
    if cleaned < 0:
        raise ValueError(f"{args.mesh}: vertex {args.vertex} is not used by any face")
    diag = float(np.linalg.norm(space.vertices.max(axis=0) - space.vertices.min(axis=0)))
    radius = space.eps if args.region_radius is None else float(args.region_radius) * diag
    return vertices, faces, space, cleaned, radius


def _regions(space, cleaned, radius, args):
    from .query import similar_regions

    if args.k is None and args.threshold is None:
        return similar_regions(space, cleaned, threshold=space.default_threshold(cleaned), region_radius=radius)
    return similar_regions(space, cleaned, threshold=args.threshold, k=args.k, region_radius=radius)


def _region_json(space, res):
    return [{"vertex": int(space.source_vertex[c]), "cleaned_vertex": int(c), "distance": float(d)}
            for c, d in zip(res.centres, res.distances)]


def _query(args) -> int:
    from .mesh import MeshError

    try:
        check_arguments(args)
        t0 = time.perf_counter()
        _, _, space, cleaned, radius = _load(args)
        t1 = time.perf_counter()
        res = _regions(space, cleaned, radius, args)
        t2 = time.perf_counter()
    except (MeshError, ValueError, FileNotFoundError) as exc:
        return _fail(exc, args.mesh)
    print(json.dumps({"vertex": args.vertex, "region_radius": radius, "regions": _region_json(space, res),
                      "load_s": round(t1 - t0, 4), "query_s": round(t2 - t1, 4)}))
    return 0


def write_obj(path, vertices, faces, uv=None) -> None:
    """Write an OBJ: v lines, vt lines for the vertices with finite UVs (texture coordinates), and
    faces with v/vt where all three corners have UVs, plain v elsewhere.  Positions are written
    with 17 significant digits (they read back exactly: a mesh 1e8 from the origin keeps its
    millimetres)."""
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    lines = ["# VolSample SAMPLE propagation"]
    lines += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in V]
    if uv is None:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    else:
        uv = np.asarray(uv, dtype=np.float64)
        has = np.all(np.isfinite(uv), axis=1)
        vt_index = -np.ones(len(V), dtype=np.int64)
        vt_index[has] = np.arange(int(has.sum()))
        lines += [f"vt {a:.9g} {b:.9g}" for a, b in uv[has]]
        for a, b, c in F:
            if has[a] and has[b] and has[c]:
                lines.append(f"f {a + 1}/{vt_index[a] + 1} {b + 1}/{vt_index[b] + 1} {c + 1}/{vt_index[c] + 1}")
            else:
                lines.append(f"f {a + 1} {b + 1} {c + 1}")
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def _propagate(args) -> int:
    from .detail import propagate_crater, propagate_edit
    from .mesh import MeshError, load_mesh
    from .parameterize import ParameterizationError, propagate_parameterization
    from .propagate import PropagationError, exemplar_region

    try:
        check_arguments(args)
        vertices, faces, space, cleaned, radius = _load(args)
        if args.apply == "edit":
            ev, ef = load_mesh(args.edited)
            if ev.shape != vertices.shape or not np.array_equal(ef, faces):
                raise ValueError(f"{args.edited}: the edited mesh must have the topology of {args.mesh} "
                                 f"({len(ev)} vs {len(vertices)} vertices)")
        t0 = time.perf_counter()
        res = _regions(space, cleaned, radius, args)
        t1 = time.perf_counter()
        exemplar = exemplar_region(space, cleaned, radius=radius)
        uv = None
        new_vertices = np.asarray(vertices, dtype=np.float64)
        if args.apply == "uv":
            uv_clean, plan = propagate_parameterization(space, exemplar, res.centres, method=args.method)
            uv = space.to_caller((uv_clean + 1.0) / 2.0)
        else:
            if args.apply == "crater":
                _, disp, plan = propagate_crater(space, exemplar, res.centres, radius=args.crater_radius * radius,
                                                 depth=args.depth * radius)
            else:
                edited_clean = np.array(space.vertices, dtype=np.float64)
                ok = space.vertex_map >= 0
                edited_clean[space.vertex_map[ok]] = ev[ok]
                _, disp, plan = propagate_edit(space, exemplar, res.centres, edited_clean)
            new_vertices = new_vertices + space.to_caller(disp, fill=0.0)
        t2 = time.perf_counter()
        write_obj(args.out, new_vertices, faces, uv)
    except (MeshError, ValueError, FileNotFoundError, PropagationError, ParameterizationError) as exc:
        return _fail(exc, args.mesh)
    except OSError as exc:
        return _fail(f"{args.out}: cannot write ({exc.strerror or exc})")
    print(json.dumps({"vertex": args.vertex, "apply": args.apply, "region_radius": radius,
                      "regions": _region_json(space, res),
                      "alphas_deg": [round(float(a), 3) for a in np.rad2deg(plan.alphas)],
                      "exemplar_vertices": int(len(exemplar.vertices)),
                      "affected_vertices": int(len(exemplar.vertices) + len(plan.vertices)),
                      "query_s": round(t1 - t0, 4), "time_s": round(t2 - t1, 4), "out": os.fspath(args.out)}))
    return 0
