"""PLOT3D whole-grid ``xyz`` + ``q`` files (thesis 5: the NASA "blunt fin" curvilinear grid).

Layouts read (3-D, whole format, binary unformatted):

* single grid ``ni nj nk | x | y | z [| iblank]`` or multi-grid
  ``ngrid | (ni nj nk) * ngrid | per grid: x y z [iblank]``;
* ``q``: same dims header, then per grid ``mach alpha Re time | density, momentum x/y/z, energy``;
* float32 or float64 values, int32 header and iblank, little or big endian,
  with or without Fortran sequential record markers (4-byte lengths around each record).

The layout is detected, not guessed: every combination is tried and kept only if the header is
sane and the file size matches exactly (record markers must equal the record lengths). A file
with trailing bytes shorter than one grid array is accepted with a warning when nothing matches
exactly. The q file's grid dims must equal the xyz file's.
"""
from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..memory import TET_BYTES, check_memory
from ..model import CurvilinearVolume, TetVolume, VolumeError, check_not_folded, signed_volumes
from ..tetrahedralize import grid_to_tets
from ._common import fail, finite_or_masked, read_bytes

#: q-file field names (index 0-4) and accepted aliases; derived fields use gamma = 1.4.
Q_FIELDS = ["density", "momentum-x", "momentum-y", "momentum-z", "energy"]
_ALIASES = {
    "density": 0, "rho": 0,
    "momentum-x": 1, "x-momentum": 1, "momentum_x": 1, "rhou": 1, "u-momentum": 1,
    "momentum-y": 2, "y-momentum": 2, "momentum_y": 2, "rhov": 2, "v-momentum": 2,
    "momentum-z": 3, "z-momentum": 3, "momentum_z": 3, "rhow": 3, "w-momentum": 3,
    "energy": 4, "e": 4, "stagnation-energy": 4, "rhoe": 4,
    "velocity-magnitude": "velocity-magnitude", "speed": "velocity-magnitude",
    "pressure": "pressure", "p": "pressure",
}
GAMMA = 1.4


@dataclass
class _Layout:
    endian: str
    markers: bool
    multi: bool
    precision: int
    iblank: bool
    dims: list  # per grid (ni, nj, nk)
    data_offsets: list  # per grid byte offset of the first array
    trailing: int


def _ints(data: bytes, offset: int, count: int, endian: str):
    if offset + 4 * count > len(data):
        return None
    return np.frombuffer(data, endian + "i4", count, offset).astype(np.int64)


def _sane_dims(dims, size: int) -> bool:
    return all(1 <= d <= size for dm in dims for d in dm) and all(
        dm[0] * dm[1] * dm[2] * 4 <= size for dm in dims
    )


def _headers(data: bytes, endian: str, markers: bool, multi: bool):
    """(dims list, offset after the dims header) or None for this interpretation."""
    size = len(data)
    pos = 0
    if markers:
        if multi:
            h = _ints(data, 0, 3, endian)
            if h is None or h[0] != 4 or h[2] != 4:
                return None
            ng = int(h[1])
            pos = 12
        else:
            ng = 1
        if not 1 <= ng <= size // 12:
            return None
        h = _ints(data, pos, 1, endian)
        if h is None or h[0] != 12 * ng:
            return None
        d = _ints(data, pos + 4, 3 * ng, endian)
        t = _ints(data, pos + 4 + 12 * ng, 1, endian)
        if d is None or t is None or t[0] != 12 * ng:
            return None
        pos += 8 + 12 * ng
    else:
        if multi:
            h = _ints(data, 0, 1, endian)
            if h is None:
                return None
            ng = int(h[0])
            if not 1 <= ng <= size // 12:
                return None
            pos = 4
        else:
            ng = 1
        d = _ints(data, pos, 3 * ng, endian)
        if d is None:
            return None
        pos += 12 * ng
    dims = [tuple(int(x) for x in d[3 * g:3 * g + 3]) for g in range(ng)]
    if not _sane_dims(dims, size):
        return None
    return dims, pos


def _detect(path, data: bytes, kind: str, grid_dims=None) -> _Layout:
    """Find the layout of an xyz (``kind='xyz'``) or q (``kind='q'``) file."""
    size = len(data)
    exact, loose = [], []
    for markers in (True, False):
        for endian in (">", "<"):
            for multi in (False, True):
                h = _headers(data, endian, markers, multi)
                if h is None:
                    continue
                dims, pos0 = h
                if grid_dims is not None and dims != grid_dims:
                    continue
                for precision in (4, 8):
                    for iblank in ((False, True) if kind == "xyz" else (False,)):
                        pos = pos0
                        offsets = []
                        ok = True
                        for dm in dims:
                            n = dm[0] * dm[1] * dm[2]
                            # xyz: one record per grid (x, y, z [, iblank]); q: a record of 4
                            # header reals (mach, alpha, Re, time), then the 5 fields
                            records = ([(n * (3 * precision + (4 if iblank else 0)), True)] if kind == "xyz"
                                       else [(4 * precision, False), (5 * n * precision, True)])
                            for rec, keep in records:
                                if markers:
                                    m = _ints(data, pos, 1, endian)
                                    if m is None or m[0] != rec:
                                        ok = False
                                        break
                                    pos += 4
                                if keep:
                                    offsets.append(pos)
                                pos += rec
                                if markers:
                                    m = _ints(data, pos, 1, endian)
                                    if m is None or m[0] != rec:
                                        ok = False
                                        break
                                    pos += 4
                            if not ok:
                                break
                            if pos > size:
                                ok = False
                                break
                        if not ok or pos > size:
                            continue
                        lay = _Layout(endian, markers, multi, precision, iblank, dims, offsets, size - pos)
                        if pos == size:
                            exact.append(lay)
                        elif size - pos < min(d[0] * d[1] * d[2] for d in dims) * precision:
                            loose.append(lay)
    if exact:
        return exact[0]
    if loose:
        lay = min(loose, key=lambda lay: lay.trailing)
        warnings.warn(f"{path}: {lay.trailing} trailing bytes after the PLOT3D {kind} data ignored", stacklevel=3)
        return lay
    seen = []
    for endian, label in ((">", "big-endian"), ("<", "little-endian")):
        for off in (0, 4):  # without / with a leading record marker
            d = _ints(data, off, 3, endian)
            if d is not None and tuple(d) not in [x for x, _ in seen]:
                seen.append((tuple(int(v) for v in d), label))
    heads = "; ".join(f"{'x'.join(map(str, d))} ({label})" for d, label in seen[:2])
    raise fail(
        path,
        f"not a PLOT3D {kind} file, or truncated or corrupt: no layout (single/multi-grid, float32/64, "
        f"{'with/without iblank, ' if kind == 'xyz' else ''}little/big endian, with/without Fortran "
        f"record markers) matches its {size:,} bytes"
        + (f" with the xyz file's grid dims {' '.join('x'.join(map(str, g)) for g in grid_dims)}"
           if grid_dims is not None else "")
        + (f"; its header reads as dims {heads}" if heads else ""),
    )


def default_q_path(xyz_path) -> Path:
    """The sibling q file: the last 'xyz' in the file name replaced by 'q'."""
    p = Path(xyz_path)
    nm = p.name
    i = nm.lower().rfind("xyz")
    if i < 0:
        raise fail(p, "cannot derive the q file name (no 'xyz' in the name): pass q=...")
    return p.with_name(nm[:i] + "q" + nm[i + 3:])


def _field_key(path, field):
    if field is None:
        return 0
    if isinstance(field, (int, np.integer)):
        k = int(field)
    elif isinstance(field, str) and re.fullmatch(r"\s*-?\d+\s*", field):
        k = int(field)
    elif isinstance(field, str) and field.strip().lower() in _ALIASES:
        return _ALIASES[field.strip().lower()]
    else:
        raise fail(path, f"unknown q field {field!r}: use 0-4 or one of {Q_FIELDS + ['velocity-magnitude', 'pressure']}")
    if not 0 <= k < 5:
        raise fail(path, f"q field index {k} out of range 0-4 ({', '.join(Q_FIELDS)})")
    return k


def _field_name(key) -> str:
    return Q_FIELDS[key] if isinstance(key, int) else key


def read_plot3d_grids(xyz_path, q_path=None, *, field=None):
    """Low level: per grid ``(dims, positions (n,3) float64, iblank or None, scalars float64,
    freestream dict)`` and the field name."""
    xyz_path = Path(xyz_path)
    xdata = read_bytes(xyz_path)
    xl = _detect(xyz_path, xdata, "xyz")
    qp = Path(q_path) if q_path is not None else default_q_path(xyz_path)
    if q_path is None and not qp.exists():
        raise fail(xyz_path, f"no q file: the default sibling {qp.name} does not exist (pass q=...)")
    qdata = read_bytes(qp)
    ql = _detect(qp, qdata, "q", grid_dims=xl.dims)
    key = _field_key(qp, field)
    grids = []
    xdt = np.dtype(xl.endian + ("f4" if xl.precision == 4 else "f8"))
    qdt = np.dtype(ql.endian + ("f4" if ql.precision == 4 else "f8"))
    for g, dm in enumerate(xl.dims):
        n = dm[0] * dm[1] * dm[2]
        off = xl.data_offsets[g]
        xyz = np.frombuffer(xdata, xdt, 3 * n, off).reshape(3, n).T.astype(np.float64)
        ib = None
        if xl.iblank:
            ib = np.frombuffer(xdata, xl.endian + "i4", n, off + 3 * n * xl.precision).astype(np.int32)
        qoff = ql.data_offsets[g]
        fs_off = qoff - 4 * ql.precision - (8 if ql.markers else 0)
        fs = np.frombuffer(qdata, qdt, 4, fs_off).astype(np.float64)
        q = np.frombuffer(qdata, qdt, 5 * n, qoff).reshape(5, n).astype(np.float64)
        if isinstance(key, int):
            s = q[key]
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                mom2 = q[1] ** 2 + q[2] ** 2 + q[3] ** 2
                if key == "velocity-magnitude":
                    s = np.sqrt(mom2) / q[0]
                else:
                    s = (GAMMA - 1.0) * (q[4] - 0.5 * mom2 / q[0])
        if not np.all(np.isfinite(xyz)):
            raise fail(xyz_path, f"grid {g}: coordinates contain NaN or infinite values")
        freestream = dict(zip(("mach", "alpha", "reynolds", "time"), (float(v) for v in fs)))
        grids.append((tuple(dm), xyz, ib, s, freestream))
    return grids, _field_name(key), qp


def read_plot3d(
    xyz_path, q_path=None, *, field=None, grid=None, mask_nonfinite: bool = False,
    name: str | None = None, q=None, **_ignored,
):
    """Read a PLOT3D xyz + q pair.

    * one grid (or ``grid=k``): a :class:`CurvilinearVolume` (with ``iblank`` if present);
    * several grids and ``grid=None``: one :class:`TetVolume` with every grid split into
      tetrahedra (grids are not stitched: shared block faces keep duplicate vertices).

    ``field``: 0-4 or density, momentum-x/y/z, energy (also velocity-magnitude, pressure).
    ``q`` is an alias of ``q_path``.
    """
    xyz_path = Path(xyz_path)
    if q_path is None:
        q_path = q
    grids, fname, qp = read_plot3d_grids(xyz_path, q_path, field=field)
    nm = name or xyz_path.stem
    if grid is not None:
        try:
            gi = int(grid)
        except (TypeError, ValueError):
            raise fail(xyz_path, f"grid must be an integer, got {grid!r}") from None
        if not 0 <= gi < len(grids):
            raise fail(xyz_path, f"grid {gi} out of range: the file has {len(grids)} grids")
        grids = [grids[gi]]
    if len(grids) == 1:
        dims, xyz, ib, s, fs = grids[0]
        s = finite_or_masked(qp, s, mask_nonfinite)
        used = s if ib is None else s[ib != 0]
        rng = (float(used.min()), float(used.max())) if used.size else None
        return CurvilinearVolume(dims, xyz, s, scalar_range=rng, name=nm, source=str(xyz_path),
                                 field_name=fname, iblank=ib)
    pos_parts, tet_parts, s_parts, rng_parts = [], [], [], []
    offset = 0
    n_tets = sum(5 * max(d[0] - 1, 0) * max(d[1] - 1, 0) * max(d[2] - 1, 0) for d, *_ in grids)
    check_memory(xyz_path, n_tets * TET_BYTES, f"{len(grids)} grids split into {n_tets:,} tetrahedra")
    for g, (dims, xyz, ib, s, fs) in enumerate(grids):
        s = finite_or_masked(qp, s, mask_nonfinite)
        try:
            t = grid_to_tets(dims, iblank=ib)
        except VolumeError as exc:
            raise fail(xyz_path, f"grid {g}: {exc}") from None
        vol6 = signed_volumes(xyz, t)
        live = vol6 != 0
        check_not_folded(int(np.count_nonzero(vol6[live] < 0)), int(np.count_nonzero(live)), dims,
                         f"{xyz_path}: grid {g}")
        pos_parts.append(xyz)
        tet_parts.append(t.astype(np.int64) + offset)
        s_parts.append(s)
        used = s if ib is None else s[ib != 0]
        if used.size:
            rng_parts.append((used.min(), used.max()))
        offset += len(xyz)
    tets = np.concatenate(tet_parts)
    if len(tets) == 0:
        raise fail(xyz_path, "every cell of every grid is blanked")
    rng = (float(min(r[0] for r in rng_parts)), float(max(r[1] for r in rng_parts))) if rng_parts else None
    return TetVolume.from_arrays(
        np.concatenate(pos_parts), tets, np.concatenate(s_parts), name=nm, source=str(xyz_path),
        field_name=fname, scalar_range=rng,
    )
