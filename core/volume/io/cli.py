"""Command-line helpers shared by ``python -m core.volume`` subcommands (info, convert, and the
render/compare commands of ``core.volume.cli_render``): the input options and loading from them."""
from __future__ import annotations

import argparse

from ..model import VolumeError


def _triple(kind):
    def parse(text):
        parts = [p for p in text.replace("x", ",").split(",") if p.strip()]
        if len(parts) != 3:
            raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}")
        try:
            return tuple(kind(p) for p in parts)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}") from None

    return parse


def add_load_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``PATH`` and the reader options (--q, --field, --grid, --dims, --dtype, --endian,
    --spacing, --origin, --header-bytes, --mask-nonfinite, --format) to ``parser``."""
    parser.add_argument("path", metavar="PATH", help="volume file")
    g = parser.add_argument_group("input options")
    g.add_argument("--q", metavar="QFILE", help="PLOT3D q file (default: the name with 'q' for 'xyz')")
    g.add_argument("--field", metavar="NAME|N", help="data array by name or index (PLOT3D: 0-4, density, momentum-x/y/z, energy)")
    g.add_argument("--grid", type=int, metavar="N", help="PLOT3D grid index of a multi-grid file")
    g.add_argument("--dims", type=_triple(int), metavar="X,Y,Z", help="raw volume dimensions")
    g.add_argument("--dtype", metavar="T", help="raw volume value type (uint8, int16, float32, ...)")
    g.add_argument("--endian", choices=("little", "big"), help="raw volume byte order")
    g.add_argument("--spacing", type=_triple(float), metavar="X,Y,Z", help="raw volume spacing")
    g.add_argument("--origin", type=_triple(float), metavar="X,Y,Z", help="raw volume origin")
    g.add_argument("--header-bytes", type=int, metavar="N", help="raw volume: bytes to skip")
    g.add_argument("--mask-nonfinite", action="store_true", help="replace NaN/Inf scalars by the minimum")
    g.add_argument("--format", help="force a reader: off, vtk, vtu, xml, nrrd, raw, plot3d, npz")


def load_options(args: argparse.Namespace) -> dict:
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


__all__ = ["add_load_arguments", "load_options", "load_from_args", "VolumeError"]
