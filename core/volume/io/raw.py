"""Headerless raw volumes: the caller gives dims, dtype, endianness, spacing (thesis 5: the
VolVis regular datasets such as neghip are distributed this way). Values are x fastest.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..memory import check_memory
from ..model import RegularVolume, VolumeError
from ._common import fail, file_size, finite_or_masked

RAW_TYPES = {
    "uint8": "u1", "int8": "i1", "uint16": "u2", "int16": "i2", "uint32": "u4", "int32": "i4",
    "uint64": "u8", "int64": "i8", "float32": "f4", "float64": "f8",
    "uchar": "u1", "char": "i1", "ushort": "u2", "short": "i2", "uint": "u4", "int": "i4",
    "float": "f4", "double": "f8", "u1": "u1", "i1": "i1", "u2": "u2", "i2": "i2", "u4": "u4",
    "i4": "i4", "f4": "f4", "f8": "f8", "u8": "u8", "i8": "i8",
}


def parse_triple(text, what: str, cast=float) -> tuple:
    """'66,66,66' or (66, 66, 66) -> a 3-tuple."""
    if isinstance(text, str):
        parts = [p for p in text.replace("x", ",").replace(" ", ",").split(",") if p]
    else:
        parts = list(text)
    try:
        vals = tuple(cast(p) for p in parts)
    except (TypeError, ValueError):
        raise VolumeError(f"{what} must be three numbers, got {text!r}") from None
    if len(vals) != 3:
        raise VolumeError(f"{what} must be three numbers, got {text!r}")
    return vals


def read_raw(
    path, *, dims, dtype="uint8", endian: str = "little", spacing=(1.0, 1.0, 1.0),
    origin=(0.0, 0.0, 0.0), header_bytes: int = 0, mask_nonfinite: bool = False,
    name: str | None = None, **_ignored,
) -> RegularVolume:
    """Read a raw grid of ``dims = (nx, ny, nz)`` values of ``dtype`` (x fastest).

    The file must hold exactly ``header_bytes + nx*ny*nz*itemsize`` bytes (a clear error names
    the expected and actual sizes otherwise).
    """
    path = Path(path)
    if dims is None:
        raise fail(path, "a raw volume needs its dimensions (dims=(nx, ny, nz) / --dims X,Y,Z)")
    try:
        d = parse_triple(dims, "dims", int)
        sp = parse_triple(spacing, "spacing", float)
        org = parse_triple(origin, "origin", float)
    except VolumeError as exc:
        raise fail(path, str(exc)) from None
    if min(d) < 1:
        raise fail(path, f"dims must be positive, got {d[0]},{d[1]},{d[2]}")
    try:
        header_bytes = int(header_bytes or 0)
    except (TypeError, ValueError):
        raise fail(path, f"header bytes must be an integer, got {header_bytes!r}") from None
    if header_bytes < 0:
        raise fail(path, f"header bytes must be 0 or more, got {header_bytes}")
    if min(sp) <= 0 or not all(np.isfinite(sp)):
        raise fail(path, f"spacing must be positive, got {sp}")
    key = str(dtype).lower()
    if key not in RAW_TYPES:
        raise fail(path, f"unsupported dtype {dtype!r} (one of {sorted(set(RAW_TYPES))})")
    if endian not in ("little", "big"):
        raise fail(path, f"endian must be 'little' or 'big', got {endian!r}")
    dt = np.dtype(("<" if endian == "little" else ">") + RAW_TYPES[key])
    count = d[0] * d[1] * d[2]
    need = header_bytes + count * dt.itemsize
    if count > 2**31 - 1:
        raise fail(path, f"dims {d[0]}x{d[1]}x{d[2]} give {count:.3g} values, more than 32-bit "
                         "indices address (2.1e9)")
    size = file_size(path)
    if size != need:
        raise fail(
            path,
            f"size {size} bytes does not match {d[0]}x{d[1]}x{d[2]} {dt.name}"
            + (f" + {header_bytes} header bytes" if header_bytes else "")
            + f" = {need} bytes" + (" (truncated)" if size < need else ""),
        )
    check_memory(path, count * (dt.itemsize + 4 + 1), f"a {d[0]}x{d[1]}x{d[2]} grid of {dt.name}")
    try:
        arr = np.fromfile(path, dtype=dt, count=count, offset=header_bytes)
    except OSError as exc:
        raise fail(path, f"cannot read ({exc.strerror or exc})") from None
    if arr.size != count:
        raise fail(path, f"truncated: read {arr.size} of {count} values")
    scalars = finite_or_masked(path, arr, mask_nonfinite)
    return RegularVolume(d, sp, org, scalars, name=name or path.stem, source=str(path), field_name="scalar")
