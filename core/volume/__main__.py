"""``python -m core.volume`` -- volume command line (thesis 3.4, 5).

Subcommands here: ``info PATH`` (one JSON object: vertices, tetrahedra, degenerate_removed,
reoriented, scalar_range, bbox, boundary_faces, grid_dims for grids, reduced_cells and
dropped_nodes when higher-order cells were reduced to their corners; a regular grid is not
tetrahedralized: its ``cells``, ``tetrahedra`` (5 per cell) and ``boundary_faces`` (the box's 6
quads) are computed, with ``spacing`` and ``origin``) and ``convert IN OUT``
(``.off`` / ``.npz`` / ``.vtu`` / ``.vtk`` out). Other modules add subcommands through the hook
``core.volume.cli_render.register(subparsers)``: each added parser sets
``set_defaults(func=handler)`` where ``handler(args) -> int`` returns the exit code; they may use
``core.volume.io.cli.add_load_arguments`` / ``load_from_args`` for the input options.
Errors print one line to stderr and exit with status 2.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import warnings

from .io import as_tet_volume
from .io.cli import add_load_arguments, join_option_values, load_from_args
from .model import CurvilinearVolume, RegularVolume, TetVolume, VolumeError


def _info(args) -> int:
    vol = load_from_args(args)
    d = {"path": str(args.path)}
    if isinstance(vol, RegularVolume):  # a grid stays a grid: counts computed, nothing split
        d["kind"] = "regular"
        d.update(vol.info())
    else:
        d["kind"] = "curvilinear" if isinstance(vol, CurvilinearVolume) else "tetrahedral"
        tv = vol if isinstance(vol, TetVolume) else as_tet_volume(vol, source=str(args.path))
        d.update(tv.info())
        if not isinstance(vol, TetVolume):
            d["grid_dims"] = list(vol.dims)
    print(json.dumps(d))
    return 0


def _convert(args) -> int:
    from .io import save_volume

    vol = load_from_args(args, tets=True)
    out = save_volume(vol, args.output)
    print(json.dumps({"input": str(args.path), "output": str(out), "vertices": vol.n_vertices,
                      "tetrahedra": vol.n_tets}))
    return 0


#: Subcommands of this module; any other (or ``--help``) also loads the render commands.
OWN_COMMANDS = ("info", "convert")


def build_parser(render_commands: bool = True) -> argparse.ArgumentParser:
    """The parser; ``render_commands=False`` leaves out ``cli_render``'s commands (and the renderer
    modules they import), which ``info`` and ``convert`` do not need."""
    parser = argparse.ArgumentParser(prog="python -m core.volume", description="VolSample volume tools")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    p = sub.add_parser("info", help="print a JSON summary of a volume")
    add_load_arguments(p)
    p.set_defaults(func=_info)
    p = sub.add_parser("convert", help="convert a volume to .off / .npz / .vtu / .vtk (tetrahedra)")
    add_load_arguments(p)
    p.add_argument("output", metavar="OUT", help="output file (.off, .npz, .vtu, .vtk)")
    p.set_defaults(func=_convert)
    # render / compare live in cli_render.py (the renderer engineers' module), when present
    if render_commands and importlib.util.find_spec(f"{__package__}.cli_render") is not None:
        try:
            from . import cli_render
        except ImportError as exc:
            print(f"warning: render commands unavailable ({exc})", file=sys.stderr)
        else:
            cli_render.register(sub)
    return parser


def main(argv=None) -> int:
    argv = join_option_values(sys.argv[1:] if argv is None else argv)
    first = next((a for a in argv if not a.startswith("-")), None)
    own = first in OWN_COMMANDS and not any(a in ("-h", "--help") for a in argv[:argv.index(first)])
    args = build_parser(render_commands=not own).parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            # one line per warning on stderr (showwarning is restored when the context exits)
            warnings.showwarning = lambda m, c, f, l, file=None, line=None: print(f"warning: {m}", file=sys.stderr)
            return int(args.func(args) or 0)
    except (VolumeError, OSError, ValueError, RuntimeError) as exc:
        # bad input, unreadable files, bad option values, no GL context (GLContextError),
        # shader errors: one line, exit status 2
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
