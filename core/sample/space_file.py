"""The saved dual space (thesis 4.1's descriptors kept beside a .blend): format 2, an
uncompressed .npz of the arrays in :data:`SAVED` and a JSON ``meta`` record.

Reading trusts nothing in the file: every member's header (dtype, order, shape, declared size
against the stored size) is checked before its data is read, so a lying or corrupted file gives a
:class:`DualSpaceFileError` naming the file and what is wrong, never a large allocation; an
earlier format asks for a rebuild. :class:`~.dual_space.DualSpace` ``save``/``load`` use it.
"""
from __future__ import annotations

import json
import zipfile

import numpy as np

from .zernike import zernike_indices

FORMAT_VERSION = 2
_FORMAT_NAME = "volsample-dual-space"


class DualSpaceFileError(ValueError):
    """A dual space file that cannot be used: the message names the file and what is wrong
    (not an archive, an older format, missing or inconsistent arrays)."""


# saved arrays: name -> (allowed dtypes on disk, dtype in memory, shape with symbolic sizes)
SAVED = {
    "vertices": (("<f8",), np.float64, ("N", 3)),
    "faces": (("<i4", "<i8"), np.int64, ("F", 3)),
    "vertex_map": (("<i4", "<i8"), np.int64, ("N_in",)),
    "source_vertex": (("<i4", "<i8"), np.int64, ("N",)),
    "normals": (("<f4",), np.float32, ("N", 3)),
    "tangent_u": (("<f4",), np.float32, ("N", 3)),
    "tangent_v": (("<f4",), np.float32, ("N", 3)),
    "descriptors": (("<f4", "<f2"), np.float32, ("N", "K")),
}


def index_dtype(n):
    return np.int32 if n < np.iinfo(np.int32).max else np.int64


# ---------------------------------------------------------------------- reading a space file
_UNICODE = "a unicode string"


def _read_member(zf, member, path, allowed, shape=None, limit=None):
    """One .npy member of the archive, its header checked before any data is read: dtype in
    ``allowed`` (dtype strings, or ``_UNICODE`` for any little-endian unicode string), C order, the declared size within the member's stored size (a
    lying header cannot make us allocate), ``shape`` (ints, or None for any) when given."""
    info = zf.getinfo(member)
    name = member[:-4]
    with zf.open(info) as fh:
        try:
            version = np.lib.format.read_magic(fh)
            reader = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                      else np.lib.format.read_array_header_2_0)
            declared, fortran, dtype = reader(fh)
        except (ValueError, OSError, SyntaxError, EOFError) as exc:
            raise DualSpaceFileError(f"{path}: array {name!r} has a corrupted header ({exc})") \
                from None
        ok = (dtype.str.startswith("<U") if allowed is _UNICODE else dtype.str in allowed)
        if not ok or fortran:
            expected = allowed if allowed is _UNICODE else " or ".join(allowed)
            raise DualSpaceFileError(f"{path}: array {name!r} is {dtype.str}"
                                     f"{' (Fortran order)' if fortran else ''}, expected "
                                     f"{expected}")
        if shape is not None and (len(declared) != len(shape)
                                  or any(d != s for d, s in zip(declared, shape) if s is not None)):
            raise DualSpaceFileError(f"{path}: array {name!r} has shape {declared}, expected "
                                     f"{tuple('?' if s is None else s for s in shape)}")
        nbytes = int(np.prod(declared, dtype=np.int64)) * dtype.itemsize
        if nbytes > info.file_size or (limit is not None and nbytes > limit):
            raise DualSpaceFileError(f"{path}: array {name!r} declares {nbytes} bytes but the "
                                     f"file holds {info.file_size} (truncated or corrupted)")
        out = np.empty(declared, dtype=dtype)
        try:
            got = fh.readinto(memoryview(out.reshape(-1).view(np.uint8))) if nbytes else 0
        except (zipfile.BadZipFile, OSError, EOFError) as exc:
            raise DualSpaceFileError(f"{path}: array {name!r} cannot be read ({exc})") from None
        if got != nbytes:
            raise DualSpaceFileError(f"{path}: array {name!r} is truncated ({got} of {nbytes} "
                                     "bytes)")
    return out


def read_space_file(path, max_grid: int, max_order: int):
    """(meta dict, arrays dict in memory dtypes) of a format-2 file, everything validated."""
    try:
        zf = zipfile.ZipFile(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such dual space file") from None
    except IsADirectoryError:
        raise DualSpaceFileError(f"{path}: is a folder, not a dual space file") from None
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise DualSpaceFileError(f"{path}: not a dual space file (not an .npz archive: {exc})") \
            from None
    with zf:
        members = {m[:-4]: m for m in zf.namelist() if m.endswith(".npy")}
        if "meta" not in members:
            if "params" in members:  # format 1: params = [eps, radius, grid, order, version]
                try:
                    params = _read_member(zf, members["params"], path, ("<f8",), (5,))
                    version = int(params[4])
                except (DualSpaceFileError, ValueError, OverflowError):
                    version = 1
                raise DualSpaceFileError(
                    f"{path}: dual space format {version} (an earlier VolSample, with per-vertex "
                    f"heightmaps) is not read by this version (format {FORMAT_VERSION}); "
                    "rebuild the similarity space")
            raise DualSpaceFileError(f"{path}: not a dual space file (no 'meta' record)")
        raw = _read_member(zf, members["meta"], path, _UNICODE, (), limit=1 << 24)
        try:
            meta = json.loads(str(raw[()]))
            assert isinstance(meta, dict)
        except (ValueError, AssertionError):
            raise DualSpaceFileError(f"{path}: the 'meta' record is not valid JSON") from None
        if meta.get("format") != _FORMAT_NAME:
            raise DualSpaceFileError(f"{path}: not a dual space file (format "
                                     f"{meta.get('format')!r})")
        if meta.get("version") != FORMAT_VERSION:
            raise DualSpaceFileError(f"{path}: dual space format {meta.get('version')!r} is not "
                                     f"supported (expected {FORMAT_VERSION}); rebuild it")
        meta = _check_meta(meta, path, max_grid, max_order)
        missing = [k for k in SAVED if k not in members]
        if missing:
            raise DualSpaceFileError(f"{path}: dual space file lacks {', '.join(missing)}")
        sizes = {"K": len(zernike_indices(meta["order"]))}
        arrays = {}
        for key in ("vertices", "faces", "vertex_map", "source_vertex", "normals", "tangent_u",
                    "tangent_v", "descriptors"):
            allowed, dtype, symbolic = SAVED[key]
            shape = tuple(sizes.get(s) if isinstance(s, str) else s for s in symbolic)
            a = _read_member(zf, members[key], path, allowed, shape)
            for s, d in zip(symbolic, a.shape):
                if isinstance(s, str):
                    sizes.setdefault(s, d)
            arrays[key] = a.astype(dtype, copy=False)
    _check_arrays(arrays, sizes, path)
    return meta, arrays


def _check_meta(meta, path, max_grid, max_order):
    try:
        out = dict(meta)
        out["eps"] = float(meta["eps"])
        out["radius"] = float(meta["radius"])
        out["grid"] = int(meta["grid"])
        out["order"] = int(meta["order"])
        out["spacing"] = float(meta["spacing"])
        out["sampling"] = str(meta["sampling"])
        out["mesh_hash"] = str(meta["mesh_hash"])
        out["timings"] = dict(meta.get("timings") or {})
        out["report"] = dict(meta.get("report") or {})
    except (KeyError, TypeError, ValueError) as exc:
        raise DualSpaceFileError(f"{path}: the 'meta' record is incomplete ({exc})") from None
    if not (np.isfinite(out["eps"]) and out["eps"] > 0 and 0 < out["radius"] < 1
            and 2 <= out["grid"] <= max_grid and 0 <= out["order"] <= max_order
            and out["sampling"] in ("surface", "vertex") and 0 < out["spacing"] <= 1):
        raise DualSpaceFileError(f"{path}: the 'meta' record has invalid parameters (eps "
                                 f"{out['eps']}, radius {out['radius']}, grid {out['grid']}, "
                                 f"order {out['order']}, sampling {out['sampling']!r})")
    return out


def _check_arrays(a, sizes, path):
    n, n_in = sizes["N"], sizes["N_in"]
    if n == 0:
        raise DualSpaceFileError(f"{path}: the dual space has no vertices")
    problems = []
    if len(a["faces"]) and (a["faces"].min() < 0 or a["faces"].max() >= n):
        problems.append("face indices out of range")
    if n_in and (a["vertex_map"].min() < -1 or a["vertex_map"].max() >= n):
        problems.append("vertex_map out of range")
    if a["source_vertex"].min() < 0 or a["source_vertex"].max() >= max(n_in, 1):
        problems.append("source_vertex out of range")
    for key in ("vertices", "normals", "tangent_u", "tangent_v", "descriptors"):
        if not np.all(np.isfinite(a[key])):
            problems.append(f"non-finite {key}")
    if problems:
        raise DualSpaceFileError(f"{path}: inconsistent dual space ({'; '.join(problems)})")
