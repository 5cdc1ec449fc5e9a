"""NRRD volumes: attached ``.nrrd`` and detached ``.nhdr`` headers (thesis 5: the "neghip" grid).

Supported: ``type`` (all NRRD scalar type spellings), ``dimension`` 3 (or 4 with a leading axis
of size 1), ``sizes``, ``endian``, ``encoding`` raw / gzip / bzip2 / ascii (text) / hex,
``spacings``, ``space directions`` + ``space origin`` (axis-aligned positive directions give a
:class:`RegularVolume`, anything else a :class:`CurvilinearVolume`), ``axis mins``, ``byte skip``
(including -1: data at the end of the file), ``line skip``, ``data file`` as a single file, a
``%d`` format with ``min max step`` or ``LIST``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..memory import check_memory
from ..model import CurvilinearVolume, RegularVolume
from ._common import (MIN_TEXT_BYTES, check_declared, fail, finite_or_masked, inflate, printable, read_bytes,
                      tokens_to_array)

NRRD_TYPES = {}
for _names, _code in (
    (("signed char", "int8", "int8_t"), "i1"),
    (("uchar", "unsigned char", "uint8", "uint8_t"), "u1"),
    (("short", "short int", "signed short", "signed short int", "int16", "int16_t"), "i2"),
    (("ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t"), "u2"),
    (("int", "signed int", "int32", "int32_t"), "i4"),
    (("uint", "unsigned int", "uint32", "uint32_t"), "u4"),
    (("longlong", "long long", "long long int", "signed long long", "signed long long int", "int64", "int64_t"), "i8"),
    (("ulonglong", "unsigned long long", "unsigned long long int", "uint64", "uint64_t"), "u8"),
    (("float",), "f4"),
    (("double",), "f8"),
):
    for _n in _names:
        NRRD_TYPES[_n] = _code


def _vector(path, text: str, what: str):
    t = text.strip()
    if t == "none":
        return None
    if not (t.startswith("(") and t.endswith(")")):
        raise fail(path, f"{what}: expected a vector like (1,0,0), got {text[:60]!r}")
    try:
        v = [float(x) for x in t[1:-1].split(",")]
    except ValueError:
        raise fail(path, f"{what}: bad vector {text[:60]!r}") from None
    return v


def parse_header(path, data: bytes) -> tuple[dict, int]:
    """(fields, offset of the data after the blank line) of an NRRD header."""
    if not data.startswith(b"NRRD000"):
        raise fail(path, "not an NRRD file (must start with 'NRRD000x')")
    fields: dict[str, str] = {}
    pos = 0
    first = True
    while True:
        end = data.find(b"\n", pos)
        if end < 0:
            line, nxt = data[pos:], len(data)
        else:
            line, nxt = data[pos:end], end + 1
        pos = nxt
        line = line.rstrip(b"\r")
        if first:
            first = False
            continue
        if line == b"":
            break
        if line.startswith(b"#"):
            if pos >= len(data):
                break
            continue
        text = line.decode("latin-1")
        if ":=" in text:  # key/value pairs
            if pos >= len(data):
                break
            continue
        if ": " not in text and not text.endswith(":"):
            if printable(text) != text[:60]:
                raise fail(path, f"binary data in the header at byte {pos - len(line) - 1:,} (is the blank "
                                 "line that ends the header missing?)")
            raise fail(path, f"malformed header line {text[:60]!r}")
        key, _, value = text.partition(":")
        fields[key.strip().lower()] = value.strip()
        if pos >= len(data):
            break
    return fields, pos


def read_nrrd(path, *, mask_nonfinite: bool = False, name: str | None = None, **_ignored):
    """Read ``.nrrd`` / ``.nhdr`` into a :class:`RegularVolume` (or :class:`CurvilinearVolume`)."""
    path = Path(path)
    data = read_bytes(path)
    f, data_start = parse_header(path, data)
    for req in ("type", "dimension", "sizes", "encoding"):
        if req not in f:
            raise fail(path, f"missing required field {req!r}")
    tname = f["type"].lower()
    if tname not in NRRD_TYPES:
        raise fail(path, f"unsupported type {f['type']!r}")
    try:
        ndim = int(f["dimension"])
        sizes = [int(x) for x in f["sizes"].split()]
    except ValueError:
        raise fail(path, f"bad dimension/sizes: {f['dimension']!r} / {f['sizes']!r}") from None
    if len(sizes) != ndim:
        raise fail(path, f"sizes has {len(sizes)} values, dimension is {ndim}")
    if any(s < 1 for s in sizes):
        raise fail(path, f"sizes must be positive, got {sizes}")
    lead = 0
    if ndim == 4 and sizes[0] == 1:
        lead = 1
    elif ndim != 3:
        raise fail(path, f"a scalar volume needs 3 axes (dimension 3), got dimension {ndim} with sizes {sizes}")
    dims = tuple(sizes[lead:])
    count = int(np.prod(sizes, dtype=np.int64))
    if count > 2**31 - 1 or any(x > 2**31 - 1 for x in sizes):
        raise fail(path, f"sizes {' '.join(map(str, sizes))} give {float(np.prod(sizes, dtype=np.float64)):.3g} "
                         "values, more than 32-bit indices address (2.1e9)")
    code = NRRD_TYPES[tname]
    endian = f.get("endian", "little").lower()
    if endian not in ("little", "big"):
        raise fail(path, f"endian must be little or big, got {endian!r}")
    dtype = np.dtype(("<" if endian == "little" else ">") + code)
    enc = f["encoding"].lower()

    # ---- the data bytes
    datafile = f.get("data file", f.get("datafile"))
    try:
        line_skip = int(f.get("line skip", f.get("lineskip", "0")))
        byte_skip = int(f.get("byte skip", f.get("byteskip", "0")))
    except ValueError:
        raise fail(path, "bad line skip / byte skip") from None
    if line_skip < 0 or byte_skip < -1:
        raise fail(path, f"bad line skip {line_skip} / byte skip {byte_skip}")
    if datafile is None:
        if data_start > len(data) or (data_start == len(data) and count > 0):
            raise fail(path, "no data after the header (and no 'data file' field)")
        sources = [(path, data[data_start:])]
    else:
        names = _data_files(path, datafile, data, data_start)
        sources = [(p, read_bytes(p)) for p in names]
    raw_parts = []
    for src, blob in sources:
        at = 0
        for _ in range(line_skip):
            nl = blob.find(b"\n", at)
            if nl < 0:
                raise fail(src, f"line skip {line_skip} goes past the end of the data")
            at = nl + 1
        blob = blob[at:] if at else blob
        if byte_skip == -1:
            if enc != "raw":
                raise fail(path, "byte skip -1 is only allowed with raw encoding")
            need = count * dtype.itemsize // len(sources)
            if len(blob) < need:
                raise fail(src, f"truncated data: the header declares {need:,} bytes, the data holds {len(blob):,}")
            blob = blob[len(blob) - need:]
        elif enc not in ("gzip", "gz", "bzip2", "bz2"):
            blob = blob[byte_skip:]
        raw_parts.append((src, blob))

    if enc not in ("raw", "gzip", "gz", "bzip2", "bz2", "ascii", "text", "txt", "hex"):
        raise fail(path, f"unsupported encoding {f['encoding']!r}")
    # what the sizes line declares must fit in memory (the scalars as float32, plus the data)
    check_memory(path, count * (4 + 1) + (count * dtype.itemsize if enc != "raw" else 0),
                 f"a {'x'.join(map(str, sizes))} grid of {tname}")
    values = []
    per_file = count * dtype.itemsize // len(raw_parts)
    for src, blob in raw_parts:
        if enc in ("gzip", "gz", "bzip2", "bz2"):
            codec = "gzip" if enc.startswith("g") else "bz2"
            skip = max(byte_skip, 0)
            blob = inflate(src, blob, codec, skip + per_file, f"{enc} data", exact=False)[skip:]
            values.append(blob)
        elif enc == "raw":
            values.append(blob)
        elif enc in ("ascii", "text", "txt"):
            check_declared(src, count // len(raw_parts), "values (ascii encoding)",
                           (len(blob) + 1) // MIN_TEXT_BYTES)
            values.append(blob)
        elif enc == "hex":
            hexchars = b"".join(blob.split())
            try:
                values.append(bytes.fromhex(hexchars.decode("latin-1")))
            except ValueError:
                raise fail(src, "corrupt hex data") from None
    if enc in ("ascii", "text", "txt"):
        tokens = b" ".join(values).replace(b",", b" ").split()
        if len(tokens) < count:
            raise fail(path, f"truncated: expected {count} values, found {len(tokens)}")
        arr = tokens_to_array(path, tokens[:count], "ascii data")
    else:
        blob = b"".join(values)
        need = count * dtype.itemsize
        if len(blob) < need:
            raise fail(path if datafile is None else sources[0][0],
                       f"truncated data: the header declares sizes {' '.join(map(str, sizes))} of {tname} "
                       f"({need:,} bytes), the data holds {len(blob):,} bytes")
        arr = np.frombuffer(blob, dtype, count)
    scalars = finite_or_masked(path, arr, mask_nonfinite)

    # ---- geometry
    spacings = [1.0, 1.0, 1.0]
    origin = np.zeros(3)
    directions = None
    if "spacings" in f:
        sp = f["spacings"].split()[lead:]
        try:
            vals = [float(x) for x in sp]
        except ValueError:
            raise fail(path, f"bad spacings {f['spacings']!r}") from None
        if len(vals) != 3:
            raise fail(path, f"spacings needs {ndim} values")
        spacings = [v if np.isfinite(v) else 1.0 for v in vals]
    if "axis mins" in f or "axismins" in f:
        mins = f.get("axis mins", f.get("axismins")).split()[lead:]
        try:
            m = [float(x) for x in mins]
        except ValueError:
            raise fail(path, "bad axis mins") from None
        if len(m) == 3:
            origin = np.array([v if np.isfinite(v) else 0.0 for v in m])
    if "space directions" in f:
        parts = f["space directions"].split()
        vecs = [_vector(path, p, "space directions") for p in parts]
        vecs = [v for v in vecs if v is not None]
        if len(vecs) != 3 or any(len(v) != len(vecs[0]) for v in vecs) or len(vecs[0]) != 3:
            raise fail(path, f"space directions must give three 3-D vectors, got {f['space directions'][:80]!r}")
        directions = np.array(vecs, dtype=np.float64)  # row a = step along axis a
        if not np.all(np.isfinite(directions)):
            raise fail(path, "space directions are not finite")
    if "space origin" in f:
        o = _vector(path, f["space origin"], "space origin")
        if o is None or len(o) != 3 or not all(np.isfinite(o)):
            raise fail(path, f"space origin must be a 3-D vector, got {f['space origin'][:60]!r}")
        origin = np.array(o)
    nm = name or path.stem
    if directions is None or (np.allclose(directions, np.diag(np.diag(directions))) and np.all(np.diag(directions) > 0)):
        if directions is not None:
            spacings = list(np.diag(directions))
        if min(spacings) <= 0:
            raise fail(path, f"spacings must be positive, got {spacings}")
        return RegularVolume(dims, tuple(spacings), tuple(float(x) for x in origin), scalars, name=nm,
                             source=str(path), field_name=f.get("content", "scalar"))
    if abs(np.linalg.det(directions)) < 1e-300:
        raise fail(path, "space directions are degenerate")
    nx, ny, nz = dims
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    ijk = np.stack([i.ravel(), j.ravel(), k.ravel()], axis=1).astype(np.float64)
    pts = origin + ijk @ directions
    return CurvilinearVolume(dims, pts, scalars, name=nm, source=str(path), field_name=f.get("content", "scalar"))


def _data_files(path: Path, spec: str, data: bytes, data_start: int) -> list[Path]:
    base = path.parent
    words = spec.split()
    if not words:
        raise fail(path, "empty 'data file' field")
    if words[0] == "LIST":
        rest = data[data_start:].decode("latin-1").split()
        if not rest:
            raise fail(path, "'data file: LIST' without file names after the header")
        return [base / w for w in rest]
    if "%" in words[0] and len(words) >= 4:
        try:
            lo, hi, step = int(words[1]), int(words[2]), int(words[3])
        except ValueError:
            raise fail(path, f"bad 'data file' format {spec!r}") from None
        if step == 0 or (hi - lo) / step < 0 or abs((hi - lo) // step) > 100000:
            raise fail(path, f"bad 'data file' range {spec!r}")
        try:
            return [base / (words[0] % i) for i in range(lo, hi + (1 if step > 0 else -1), step)]
        except (TypeError, ValueError):
            raise fail(path, f"bad 'data file' format {spec!r}") from None
    return [base / spec]
