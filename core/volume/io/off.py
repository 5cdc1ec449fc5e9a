"""HAPT's ``.off`` tetrahedral format (thesis 3.4; the original HAPT/PTINT code's input).

Text: ``nV nT``, then ``nV`` lines ``x y z s``, then ``nT`` lines ``i0 i1 i2 i3`` (0-based).
Lines starting with ``#`` are comments (ignored when reading, never written).
"""
from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from ..model import TetVolume
from ._common import MIN_TEXT_BYTES, check_declared, fail, read_bytes

_COMMENT = re.compile(rb"#[^\n]*")


def read_off(path, *, mask_nonfinite: bool = False, name: str | None = None) -> TetVolume:
    """Read a HAPT ``.off`` file into a :class:`TetVolume` (validated by ``from_arrays``)."""
    path = Path(path)
    data = read_bytes(path)
    if b"#" in data:
        data = _COMMENT.sub(b"", data)
    head = data.split(None, 2)
    if len(head) < 2:
        raise fail(path, "empty or truncated .off file: expected 'nV nT' on the first line")
    if head[0].upper() in (b"OFF", b"COFF", b"NOFF", b"4OFF"):
        raise fail(path, "this is a Geomview surface OFF file, not HAPT's tetrahedral .off")
    try:
        nv, nt = int(head[0]), int(head[1])
    except ValueError:
        raise fail(path, f"first line must be 'nV nT' (two integers), got {data[:40]!r}") from None
    if nv <= 0 or nt <= 0:
        raise fail(path, f"bad counts nV={nv} nT={nt} (both must be positive)")
    body = head[2] if len(head) > 2 else b""
    expected = 4 * nv + 4 * nt
    check_declared(path, expected, f"values ({nv:,} vertices and {nt:,} tetrahedra, 4 numbers each)",
                   (len(body) + 1) // MIN_TEXT_BYTES)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        values = np.fromstring(body, dtype=np.float64, sep=" ")
    if values.size != expected:
        tokens = body.split()
        if len(tokens) < expected:
            raise fail(
                path,
                f"truncated: expected {4 * nv} vertex values and {4 * nt} indices "
                f"({expected} numbers), found {len(tokens)}",
            )
        if len(tokens) > expected:
            raise fail(path, f"{len(tokens) - expected} unexpected values after the last tetrahedron")
        for i, tok in enumerate(tokens):
            try:
                float(tok)
            except ValueError:
                what = "vertex" if i < 4 * nv else "tetrahedron"
                raise fail(path, f"{what} line has a non-number {tok[:30]!r}") from None
        raise fail(path, "malformed numbers")
    verts = values[: 4 * nv].reshape(nv, 4)
    idx = values[4 * nv:].reshape(nt, 4)
    if not np.all(np.isfinite(idx)) or np.any(idx != np.round(idx)):
        raise fail(path, "tetrahedron indices must be integers")
    if idx.min() < 0 or idx.max() >= nv:
        raise fail(
            path,
            f"tetrahedron vertex index out of range: indices span [{int(idx.min())}, "
            f"{int(idx.max())}], there are {nv} vertices (0-based)",
        )
    if not np.all(np.isfinite(verts[:, :3])):
        raise fail(path, "vertex coordinates contain NaN or infinite values")
    return TetVolume.from_arrays(
        verts[:, :3], idx.astype(np.int64), verts[:, 3], name=name or path.stem,
        source=str(path), field_name="scalar", mask_nonfinite=mask_nonfinite,
    )


def write_off(path, volume: TetVolume) -> None:
    """Write ``volume`` as HAPT ``.off`` (positions and scalars with 9 significant digits)."""
    path = Path(path)
    p = np.asarray(volume.positions, dtype=np.float64)
    s = np.asarray(volume.scalars, dtype=np.float64)
    t = np.asarray(volume.tets, dtype=np.int64)
    with open(path, "w") as fh:
        fh.write(f"{len(p)} {len(t)}\n")
        np.savetxt(fh, np.column_stack([p, s]), fmt="%.9g")
        np.savetxt(fh, t, fmt="%d")
