"""``python -m core.sample build MESH --out SPACE.npz`` (thesis 4.1: build the dual space).

Prints one JSON line (vertices, faces, heightmap_s, zernike_s, region_s, total_s,
peak_memory_mb).  Errors: one line naming the file (or the parameter) on stderr, exit status 2;
parameters and the output folder are checked before the mesh is read.  An unexpected exception
is still one line (exit status 3; ``VOLSAMPLE_DEBUG=1`` prints the traceback).  The ``query`` and
``propagate`` subcommands come from ``core.sample.cli_edit.register(subparsers)``.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import traceback

from . import cli_edit


def _peak_memory_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def _build(args) -> int:
    from .dual_space import DualSpace, _validated
    from .mesh import MeshError, load_mesh

    try:
        _validated(args.mesh, args.radius, args.grid, args.order, args.threads)
        cli_edit.check_output(args.out)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        vertices, faces = load_mesh(args.mesh)
        space = DualSpace.build(vertices, faces, radius=args.radius, grid=args.grid,
                                order=args.order, threads=args.threads, name=args.mesh)
    except (MeshError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        space.save(args.out)
    except OSError as exc:
        print(f"error: {args.out}: cannot write dual space ({exc.strerror or exc})",
              file=sys.stderr)
        return 2
    t = space.timings
    print(json.dumps({"vertices": space.n_vertices, "faces": int(len(space.faces)),
                      "heightmap_s": round(t["heightmap_s"], 4),
                      "zernike_s": round(t["zernike_s"], 4),
                      "region_s": round(t["region_s"], 4), "total_s": round(t["total_s"], 4),
                      "peak_memory_mb": round(_peak_memory_mb(), 1)}))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m core.sample",
                                     description="SAMPLE similarity dual space (thesis ch. 4)")
    sub = parser.add_subparsers(dest="command", required=True)
    build = sub.add_parser("build", help="compute the dual space of a mesh")
    build.add_argument("mesh", help="triangle mesh: .obj, .ply, .stl or .off")
    build.add_argument("--out", required=True, help="output .npz")
    build.add_argument("--radius", type=float, default=0.025,
                       help="heightmap radius eps as a fraction of the bbox diagonal")
    build.add_argument("--grid", type=int, default=16, help="heightmap cells per side")
    build.add_argument("--order", type=int, default=8, help="Zernike order")
    build.add_argument("--threads", type=int, default=2, help="ray-casting threads")
    build.set_defaults(func=_build)
    cli_edit.register(sub)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except Exception as exc:  # never a traceback for the user: one line, naming the input
        if os.environ.get("VOLSAMPLE_DEBUG"):
            traceback.print_exc()
        print(f"error: {args.mesh}: unexpected {type(exc).__name__} in {args.command}: {exc}",
              file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
