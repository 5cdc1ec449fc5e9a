"""Command-line helpers shared by ``python -m core.volume`` subcommands (info, convert, and the
render/compare commands of ``core.volume.cli_render``): the input options and loading from them."""
from __future__ import annotations

import argparse

from ..model import VolumeError


#: Options whose value may start with '-' (a negative number): ``--dims -66,66,66`` is read as
#: ``--dims=-66,66,66`` so that the reader says what is wrong instead of argparse's usage text.
VALUE_OPTIONS = ("--dims", "--spacing", "--origin", "--header-bytes", "--grid")


def join_option_values(argv):
    """``[..., '--dims', '-66,66,66', ...]`` -> ``[..., '--dims=-66,66,66', ...]``."""
    out, i = [], 0
    argv = list(argv)
    while i < len(argv):
        a = argv[i]
        if a in VALUE_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-") and argv[i + 1][1:2].isdigit():
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def add_load_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``PATH`` and the reader options (--q, --field, --grid, --dims, --dtype, --endian,
    --spacing, --origin, --header-bytes, --mask-nonfinite, --format) to ``parser``."""
    parser.add_argument("path", metavar="PATH", help="volume file")
    g = parser.add_argument_group("input options")
    g.add_argument("--q", metavar="QFILE", help="PLOT3D q file (default: the name with 'q' for 'xyz')")
    g.add_argument("--field", metavar="NAME|N", help="data array by name or index (PLOT3D: 0-4, density, momentum-x/y/z, energy)")
    g.add_argument("--grid", metavar="N", help="PLOT3D grid index of a multi-grid file")
    g.add_argument("--dims", metavar="X,Y,Z", help="raw volume dimensions")
    g.add_argument("--dtype", metavar="T", help="raw volume value type (uint8, int16, float32, ...)")
    g.add_argument("--endian", choices=("little", "big"), help="raw volume byte order")
    g.add_argument("--spacing", metavar="X,Y,Z", help="raw volume spacing")
    g.add_argument("--origin", metavar="X,Y,Z", help="raw volume origin")
    g.add_argument("--header-bytes", metavar="N", help="raw volume: bytes to skip")
    g.add_argument("--mask-nonfinite", action="store_true", help="replace NaN/Inf scalars by the minimum")
    g.add_argument("--format", help="force a reader: off, vtk, vtu, xml, nrrd, raw, plot3d, npz")


def load_options(args: argparse.Namespace) -> dict:
    """The reader options of ``args``, as text: the readers parse --dims, --spacing, --origin,
    --header-bytes and --grid, so a malformed value is a VolumeError naming the file."""
    keys = ("q", "field", "grid", "dims", "dtype", "endian", "spacing", "origin", "header_bytes", "format")
    opts = {k: getattr(args, k) for k in keys if getattr(args, k, None) is not None}
    if getattr(args, "mask_nonfinite", False):
        opts["mask_nonfinite"] = True
    return opts


def load_from_args(args: argparse.Namespace, *, tets: bool = False):
    """Load ``args.path`` with the options of :func:`add_load_arguments` (as tets if asked)."""
    from . import load_tet_volume, load_volume

    if tets:
        return load_tet_volume(args.path, **load_options(args))
    return load_volume(args.path, **load_options(args))


__all__ = ["add_load_arguments", "load_options", "load_from_args", "join_option_values", "VolumeError"]
