"""Helpers shared by the volume readers: file access, error wrapping, size checks before
allocating, bounded decompression, cursors over text + binary files, field choice."""
from __future__ import annotations

import bz2
import lzma
import os
import zlib
from pathlib import Path

import numpy as np

from ..memory import check_memory, format_bytes
from ..model import VolumeError, float32_scalars

#: Deflate (zlib, gzip) never expands data more than 1032:1 (RFC 1951: a 258-byte match costs at
#: least 2 bits), so ``n`` compressed bytes cannot hold more than ``1032 n`` raw bytes.
DEFLATE_MAX_RATIO = 1032
#: Bytes one value takes at least in a text file: a digit and a separator.
MIN_TEXT_BYTES = 2


def fail(path, message: str) -> VolumeError:
    """A :class:`VolumeError` whose message starts with the file name."""
    return VolumeError(f"{path}: {message}")


def printable(text, limit: int = 60) -> str:
    """``text`` (str or bytes) cut to ``limit`` characters with anything unprintable as '?'."""
    if isinstance(text, (bytes, bytearray, memoryview)):
        text = bytes(text).decode("latin-1")
    out = "".join(c if c.isprintable() and ord(c) < 127 else "?" for c in text[:limit])
    return out + ("..." if len(text) > limit else "")


def read_bytes(path) -> bytes:
    """The whole file, or a VolumeError naming it (missing, a directory, unreadable, larger than
    the memory available)."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            check_memory(p, size, f"reading the file ({format_bytes(size)})")
            return fh.read()
    except FileNotFoundError:
        raise fail(p, "no such file") from None
    except IsADirectoryError:
        raise fail(p, "is a directory, not a volume file") from None
    except OSError as exc:
        raise fail(p, f"cannot read ({exc.strerror or exc})") from None


def read_head(path, nbytes: int) -> bytes:
    """The first ``nbytes`` of the file, or a VolumeError naming it."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            return fh.read(nbytes)
    except FileNotFoundError:
        raise fail(p, "no such file") from None
    except IsADirectoryError:
        raise fail(p, "is a directory, not a volume file") from None
    except OSError as exc:
        raise fail(p, f"cannot read ({exc.strerror or exc})") from None


def file_size(path) -> int:
    try:
        return os.path.getsize(path)
    except FileNotFoundError:
        raise fail(path, "no such file") from None
    except OSError as exc:
        raise fail(path, f"cannot read ({exc.strerror or exc})") from None


def tokens_to_array(path, tokens, what: str, dtype=np.float64) -> np.ndarray:
    if not tokens:
        return np.zeros(0, dtype=dtype)
    try:
        arr = np.array(tokens, dtype="S").astype(np.float64)
    except (ValueError, TypeError, OverflowError):
        bad = next((t for t in tokens if not _is_number(t)), b"?")
        raise fail(path, f"{what}: {bad[:40]!r} is not a number") from None
    if np.issubdtype(np.dtype(dtype), np.integer):
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise fail(path, f"{what}: expected integers")
        info = np.iinfo(np.int64)
        if arr.size and (arr.min() < info.min or arr.max() > info.max):
            raise fail(path, f"{what}: integer out of range")
        return arr.astype(dtype)
    return arr.astype(dtype)


def index_values(path, values, what: str) -> np.ndarray:
    """int64 values of an index array (ascii arrays come as float64: they must be integers)."""
    a = np.asarray(values)
    if np.issubdtype(a.dtype, np.integer):
        return a.astype(np.int64)
    if a.size and (not np.all(np.isfinite(a)) or np.any(a != np.round(a)) or np.abs(a).max() > 2**62):
        raise fail(path, f"{what}: the values must be integers")
    return a.astype(np.int64)


def _is_number(tok: bytes) -> bool:
    try:
        float(tok)
        return True
    except ValueError:
        return False


def spatial_dims(path, dims) -> tuple[int, int, int]:
    d = tuple(int(x) for x in dims)
    if len(d) != 3 or min(d) < 1:
        raise fail(path, f"grid dimensions must be three positive integers, got {d}")
    if d[0] * d[1] * d[2] > 2**31 - 1:
        raise fail(path, f"grid {d[0]}x{d[1]}x{d[2]} has {d[0] * d[1] * d[2]:.3g} points, more than "
                         "32-bit indices address (2.1e9)")
    return d  # type: ignore[return-value]


def check_declared(path, count: float, what: str, holds: float, unit: str = "values") -> None:
    """Refuse a header count the file cannot hold: "header declares 2.1e9 points, the file holds
    at most 1.2e6" (``holds`` computed by the caller from the bytes left)."""
    if count > holds:
        raise fail(path, f"the header declares {_count(count)} {what}, the file can hold at most "
                         f"{_count(holds)} {unit} (truncated, or a corrupt count)")


def _count(n: float) -> str:
    n = float(n)
    return f"{n:,.0f}" if n < 1e7 else f"{n:.3g}"


def inflate(path, data: bytes, codec: str, expected: int, what: str, *, exact: bool = True) -> bytes:
    """Decompress ``data`` (``codec``: zlib, gzip, bz2 or lzma) that must give ``expected`` bytes
    (``exact``: no more either; otherwise what follows is ignored). Nothing beyond ``expected``
    is ever inflated, the memory is checked first, and deflate's 1032:1 limit refuses a declared
    size the compressed bytes cannot hold."""
    check_memory(path, expected, f"{what}: {format_bytes(expected)} of decompressed data")
    if codec in ("zlib", "gzip") and expected > DEFLATE_MAX_RATIO * len(data) + 64:
        raise fail(path, f"{what}: the header declares {format_bytes(expected)} of data, but "
                         f"{len(data):,} compressed bytes inflate to at most "
                         f"{format_bytes(DEFLATE_MAX_RATIO * len(data))}")
    makers = {"zlib": zlib.decompressobj, "gzip": lambda: zlib.decompressobj(wbits=31),
              "bz2": bz2.BZ2Decompressor, "lzma": lzma.LZMADecompressor}
    if codec not in makers:
        raise fail(path, f"{what}: unknown compression {codec!r}")
    limit = expected + 1  # one byte more than declared tells a stream that goes on
    out = bytearray()
    rest = bytes(data)
    try:
        while True:
            d = makers[codec]()
            out += d.decompress(rest, limit - len(out))
            if len(out) >= limit:
                break
            if not d.eof:
                if len(out) >= expected and not exact:
                    break
                raise fail(path, f"{what}: truncated compressed data (it inflates to {len(out):,} "
                                 f"bytes, the header declares {expected:,})")
            rest = d.unused_data
            # gzip and bzip2 files may be several streams end to end; anything else after the
            # stream is ignored
            if not rest or codec not in ("gzip", "bz2") or rest[:2] not in (b"\x1f\x8b", b"BZ"):
                break
    except VolumeError:
        raise
    except (zlib.error, lzma.LZMAError, OSError, EOFError, ValueError) as exc:
        raise fail(path, f"{what}: corrupt compressed data ({exc})") from None
    if len(out) > expected and exact:
        raise fail(path, f"{what}: the compressed data inflates to more than the "
                         f"{expected:,} bytes the header declares")
    if len(out) < expected:
        raise fail(path, f"{what}: the compressed data inflates to {len(out):,} bytes, the header "
                         f"declares {expected:,}")
    return bytes(out[:expected])


class ByteCursor:
    """A position in a bytes buffer for formats mixing text header lines and binary blocks."""

    def __init__(self, path, data: bytes, pos: int = 0):
        self.path, self.data, self.pos = path, data, pos

    def line(self) -> bytes | None:
        """The next non-blank line (stripped), or None at the end of the data."""
        while self.pos < len(self.data):
            end = self.data.find(b"\n", self.pos)
            if end < 0:
                end = len(self.data)
            raw = self.data[self.pos:end]
            self.pos = end + 1
            s = raw.strip()
            if s:
                return s
        return None

    def raw_line(self) -> bytes | None:
        """The next line, possibly blank (stripped), or None at the end."""
        if self.pos >= len(self.data):
            return None
        end = self.data.find(b"\n", self.pos)
        if end < 0:
            end = len(self.data)
        raw = self.data[self.pos:end]
        self.pos = end + 1
        return raw.strip()

    def ascii_values(self, count: int, what: str, dtype=np.float64) -> np.ndarray:
        if count == 0:
            return np.zeros(0, dtype=dtype)
        left = len(self.data) - self.pos
        check_declared(self.path, count, f"{what} values", (left + 1) // MIN_TEXT_BYTES)
        check_memory(self.path, count * 64, f"parsing {_count(count)} {what} values")
        parts = self.data[self.pos:].split(None, count)
        if len(parts) < count:
            raise fail(self.path, f"truncated {what}: expected {count} values, found {len(parts)}")
        rest = parts[count] if len(parts) > count else b""
        arr = tokens_to_array(self.path, parts[:count], what, dtype)
        self.pos = len(self.data) - len(rest)
        # leave the cursor at the start of the next line
        return arr

    def binary_values(self, count: int, dtype: np.dtype, what: str) -> np.ndarray:
        dtype = np.dtype(dtype)
        nbytes = count * dtype.itemsize
        if self.pos + nbytes > len(self.data):
            left = max(0, len(self.data) - self.pos)
            raise fail(
                self.path,
                f"truncated {what}: the header declares {_count(count)} values ({nbytes:,} bytes) "
                f"at offset {self.pos:,}, {left:,} bytes are left",
            )
        arr = np.frombuffer(self.data, dtype=dtype, count=count, offset=self.pos)
        self.pos += nbytes
        # a binary block is followed by a newline before the next keyword
        return arr


def choose_field(path, point_arrays, cell_arrays, field):
    """Pick the scalar array: ``field`` is a name, an index (point arrays then cell arrays, in file
    order) or None (the first one-component point array, else the first point array, else the
    first cell array). Arrays are ``(name, values)`` with values ``(count, components)``.

    Returns ``(kind, name, values)``, kind ``"point"`` or ``"cell"``.
    """
    names = [k for k, _ in point_arrays] + [k for k, _ in cell_arrays]
    tagged = [("point", k, v) for k, v in point_arrays] + [("cell", k, v) for k, v in cell_arrays]
    if not tagged:
        raise fail(path, "no point or cell data: nothing to use as the scalar field")
    if field is None:
        for kind, k, v in tagged:
            if kind == "point" and v.reshape(len(v), -1).shape[1] == 1:
                return kind, k, v
        return tagged[0]
    key = field
    if isinstance(field, str) and field.strip().lstrip("-").isdigit() and field not in names:
        key = int(field)
    if isinstance(key, (int, np.integer)):
        if not 0 <= int(key) < len(tagged):
            raise fail(path, f"field index {key} out of range: the file has {len(tagged)} arrays {names}")
        return tagged[int(key)]
    for t in tagged:
        if t[1] == key:
            return t
    raise fail(path, f"no data array named {field!r}; available: {names}")


def to_scalar(path, name: str, values: np.ndarray, count: int):
    """One value per element: the array itself or, for several components, its magnitude."""
    import warnings

    a = np.asarray(values)
    if a.size % max(count, 1) != 0 or a.shape[0] != count:
        raise fail(path, f"array {name!r} has {a.shape[0]} tuples, expected {count}")
    a = a.reshape(count, -1)
    if a.shape[1] == 1:
        return a[:, 0], name  # its own type: converted once, to float32, by the model
    a = a.astype(np.float64)
    warnings.warn(f"{path}: array {name!r} has {a.shape[1]} components; using its magnitude", stacklevel=3)
    return np.linalg.norm(a, axis=1), f"{name} (magnitude)"


def grid_cell_to_point(dims, cell_values: np.ndarray) -> np.ndarray:
    """Point values of a structured grid from cell values: the mean of the (up to 8) cells around
    each point (equal to volume weighting on a regular grid)."""
    nx, ny, nz = dims
    cx, cy, cz = max(nx - 1, 1), max(ny - 1, 1), max(nz - 1, 1)
    c = np.asarray(cell_values, dtype=np.float64).reshape(cz, cy, cx)
    acc = np.zeros((nz, ny, nx))
    cnt = np.zeros((nz, ny, nx))
    for dz in ((0, 1) if nz > 1 else (0,)):
        for dy in ((0, 1) if ny > 1 else (0,)):
            for dx in ((0, 1) if nx > 1 else (0,)):
                acc[dz:dz + cz, dy:dy + cy, dx:dx + cx] += c
                cnt[dz:dz + cz, dy:dy + cy, dx:dx + cx] += 1
    return (acc / cnt).ravel()


def finite_or_masked(path, scalars: np.ndarray, mask_nonfinite: bool) -> np.ndarray:
    """The scalars as checked float32 (:func:`..model.float32_scalars`): NaN, infinite and
    beyond-float32 values rejected, or (``mask_nonfinite``) replaced by the others' minimum."""
    return float32_scalars(scalars, str(path), mask_nonfinite=mask_nonfinite)


def grid_scalars(path, dims, point_arrays, cell_arrays, field, mask_nonfinite: bool):
    """The grid's point scalars from the chosen field: point data as is, cell data averaged to the
    points (with a warning); non-finite values rejected or masked. Returns (scalars, field name)."""
    import warnings

    nx, ny, nz = dims
    npts = nx * ny * nz
    ncells = max(nx - 1, 1) * max(ny - 1, 1) * max(nz - 1, 1)
    kind, fname, vals = choose_field(path, point_arrays, cell_arrays, field)
    if kind == "point":
        scalars, fname = to_scalar(path, fname, vals, npts)
    else:
        s, fname = to_scalar(path, fname, vals, ncells)
        warnings.warn(f"{path}: {fname!r} is cell data; averaged to the grid points", stacklevel=3)
        scalars = grid_cell_to_point(dims, s)
        fname = f"{fname} (cell data)"
    return finite_or_masked(path, scalars, mask_nonfinite), fname
