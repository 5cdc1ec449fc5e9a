"""Helpers shared by the volume readers: file access, error wrapping, dtype names, cursors."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..model import VolumeError


def fail(path, message: str) -> VolumeError:
    """A :class:`VolumeError` whose message starts with the file name."""
    return VolumeError(f"{path}: {message}")


def read_bytes(path) -> bytes:
    """The whole file, or a VolumeError naming it (missing, a directory, unreadable)."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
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
        raise fail(path, f"grid {d} is too large")
    return d  # type: ignore[return-value]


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
            raise fail(
                self.path,
                f"truncated {what}: needs {nbytes} bytes at offset {self.pos}, "
                f"{max(0, len(self.data) - self.pos)} left",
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
    a = a.reshape(count, -1).astype(np.float64)
    if a.shape[1] == 1:
        return a[:, 0], name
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
    """Reject NaN/Inf scalars, or (``mask_nonfinite``) replace them by the finite minimum."""
    import warnings

    s = np.asarray(scalars, dtype=np.float64)
    fin = np.isfinite(s)
    if fin.all():
        return s
    bad = int(np.count_nonzero(~fin))
    if not mask_nonfinite or not fin.any():
        raise fail(path, f"{bad} scalar values are NaN or infinite"
                   + ("" if mask_nonfinite else " (ask to mask them to load anyway)"))
    warnings.warn(f"{path}: {bad} non-finite scalars masked to the minimum", stacklevel=3)
    s = s.copy()
    s[~fin] = s[fin].min()
    return s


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
