"""A seeded corpus of corrupted volume files (issue 17), built from the files in ``sample_data/``.

Sources: every sample file as it is (legacy VTK unstructured grids, the PLOT3D xyz + q pair, the
detached NRRD header and its raw data, the raw file with its dimensions given as options) and the
same data written here in the other formats the readers take (HAPT .off, .vtu with appended
zlib-compressed and inline base64 data, .vti appended / base64 / ascii, attached NRRD gzip and
raw, legacy STRUCTURED_POINTS, STRUCTURED_GRID and binary UNSTRUCTURED_GRID, .npz). The writers here
use numpy, struct, zlib and base64 only, never the readers under test.

Mutations of each source, all from one seeded generator (the same corpus on every run):

* truncations: empty, inside the header, anywhere;
* byte flips: 1-8 random bytes, half of the time inside the header;
* header edits: a number of the header (counts, dimensions, extents, sizes, offsets, spacings,
  compressed-block sizes, PLOT3D dims) replaced by 0, negative, huge, NaN, infinite or
  float32-overflowing values, or two dimensions swapped (same product);
* value edits: coordinates and scalars set to NaN, 1e30, 3e38, 1e39;
* option edits for raw files (negative, huge or wrong dimensions; wrong type);
* decompression bombs: compressed blocks that inflate to far more than the file declares or
  than memory holds.

A case is ``{"id", "source", "mutation", "files": {name: path}, "load": path, "options": {...}}``;
:func:`write_corpus` writes every case into its own folder (unchanged companion files are
hard-linked or copied once).
"""
from __future__ import annotations

import base64
import gzip
import json
import os
import re
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SEED = 17
ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "sample_data"

INT_EDITS = ["0", "-1", "-7", "1", "2147483647", "4294967297", "99999999999", "1290", "-2147483648"]
FLOAT_EDITS = ["nan", "inf", "-inf", "1e30", "3e38", "-3e38", "1e39", "0", "-1"]
NUMBER = re.compile(rb"(?<![A-Za-z_.\d])[-+]?(?:\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?)")


@dataclass
class Source:
    """One file set: ``files`` (name -> bytes), the mutated ``target``, the file to ``load``
    and its load options; ``header`` = bytes of the target that are header (text) rather than
    data, ``text`` = whether numbers in the data part are text too."""

    name: str
    files: dict
    target: str
    load: str
    options: dict = field(default_factory=dict)
    header: int = 1024
    text: bool = False
    binary_kind: str = ""  # "plot3d-xyz", "plot3d-q", "raw", "xml-appended", ""


# ---------------------------------------------------------------------------- writers
def _fmt(values) -> str:
    return " ".join(repr(float(v)) if isinstance(v, float) else str(v) for v in np.ravel(values).tolist())


def write_off(positions, tets, scalars) -> bytes:
    lines = [f"{len(positions)} {len(tets)}"]
    lines += [f"{x!r} {y!r} {z!r} {s!r}" for (x, y, z), s in zip(positions.tolist(), scalars.tolist())]
    lines += [" ".join(map(str, t)) for t in tets.tolist()]
    return ("\n".join(lines) + "\n").encode()


def _xml_blocks(raw: bytes, header: str, compress: bool, block: int = 4096) -> bytes:
    h = "<" + ("I" if header == "UInt32" else "Q")
    if not compress:
        return struct.pack(h, len(raw)) + raw
    blocks = [raw[i:i + block] for i in range(0, len(raw), block)] or [b""]
    comp = [zlib.compress(b) for b in blocks]
    last = len(blocks[-1]) if len(blocks[-1]) != block else 0
    return struct.pack("<" + h[1] * (3 + len(comp)), len(comp), block, last, *map(len, comp)) + b"".join(comp)


class _XML:
    """Collects DataArrays of a VTK XML file (ascii, inline base64 'binary' or appended)."""

    def __init__(self, mode: str, header: str = "UInt32", compress: bool = False, b64_appended: bool = False):
        self.mode, self.header, self.compress, self.b64 = mode, header, compress, b64_appended
        self.appended = b""

    def array(self, name, values, xml_type, dtype, ncomp=1) -> str:
        v = np.ascontiguousarray(values, dtype=dtype)
        attrs = f'type="{xml_type}" Name="{name}" NumberOfComponents="{ncomp}"'
        if self.mode == "ascii":
            return f'<DataArray {attrs} format="ascii">{_fmt(v)}</DataArray>'
        blob = _xml_blocks(v.tobytes(), self.header, self.compress)
        if self.mode == "binary":
            if self.compress:  # VTK encodes the header and the data separately
                hb = (3 + int(struct.unpack_from("<I" if self.header == "UInt32" else "<Q", blob)[0])) * (4 if self.header == "UInt32" else 8)
                text = base64.b64encode(blob[:hb]) + base64.b64encode(blob[hb:])
            else:
                text = base64.b64encode(blob)
            return f'<DataArray {attrs} format="binary">{text.decode()}</DataArray>'
        offset = len(self.appended)
        self.appended += base64.b64encode(blob) if self.b64 else blob
        return f'<DataArray {attrs} format="appended" offset="{offset}"/>'

    def file(self, kind: str, body: str) -> bytes:
        comp = ' compressor="vtkZLibDataCompressor"' if self.compress else ""
        head = (f'<?xml version="1.0"?>\n<VTKFile type="{kind}" version="1.0" byte_order="LittleEndian" '
                f'header_type="{self.header}"{comp}>\n{body}\n')
        if self.mode != "appended":
            return (head + "</VTKFile>\n").encode()
        enc = "base64" if self.b64 else "raw"
        return head.encode() + f'<AppendedData encoding="{enc}">\n_'.encode() + self.appended + b"\n</AppendedData>\n</VTKFile>\n"


def write_vtu(positions, cells, cell_type: int, point_scalars, cell_scalars=None, **xml) -> bytes:
    x = _XML(**xml)
    n, m = len(positions), len(cells)
    k = cells.shape[1]
    pd = f'<PointData Scalars="s">{x.array("s", point_scalars, "Float32", "<f4")}</PointData>'
    cd = "" if cell_scalars is None else f'<CellData>{x.array("c", cell_scalars, "Float64", "<f8")}</CellData>'
    pts = f'<Points>{x.array("Points", positions, "Float32", "<f4", 3)}</Points>'
    cl = ("<Cells>" + x.array("connectivity", cells.ravel(), "Int64", "<i8")
          + x.array("offsets", np.arange(1, m + 1) * k, "Int64", "<i8")
          + x.array("types", np.full(m, cell_type), "UInt8", "u1") + "</Cells>")
    body = (f'<UnstructuredGrid><Piece NumberOfPoints="{n}" NumberOfCells="{m}">{pd}{cd}{pts}{cl}</Piece>'
            "</UnstructuredGrid>")
    return x.file("UnstructuredGrid", body)


def write_vti(values, spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0), **xml) -> bytes:
    x = _XML(**xml)
    nz, ny, nx = values.shape
    ext = f"0 {nx - 1} 0 {ny - 1} 0 {nz - 1}"
    body = (f'<ImageData WholeExtent="{ext}" Origin="{_fmt(origin)}" Spacing="{_fmt(spacing)}">'
            f'<Piece Extent="{ext}"><PointData Scalars="v">{x.array("v", values.ravel(), "Float32", "<f4")}'
            "</PointData></Piece></ImageData>")
    return x.file("ImageData", body)


def write_nrrd(values, *, encoding="raw", endian="little", spacings=(1.0, 1.0, 1.0)) -> bytes:
    nz, ny, nx = values.shape
    raw = values.astype(("<" if endian == "little" else ">") + "i2").tobytes()
    if encoding == "gzip":
        raw = gzip.compress(raw, compresslevel=6, mtime=0)
    hdr = (f"NRRD0004\n# written by the fuzz corpus\ntype: short\ndimension: 3\nsizes: {nx} {ny} {nz}\n"
           f"spacings: {_fmt(spacings)}\nendian: {endian}\nencoding: {encoding}\n\n")
    return hdr.encode() + raw


def write_legacy_structured_points(values, spacing=(1.0, 1.0, 1.0)) -> bytes:
    nz, ny, nx = values.shape
    head = (f"# vtk DataFile Version 3.0\nneghip\nBINARY\nDATASET STRUCTURED_POINTS\nDIMENSIONS {nx} {ny} {nz}\n"
            f"ORIGIN 0 0 0\nSPACING {_fmt(spacing)}\nPOINT_DATA {values.size}\nSCALARS neghip unsigned_char 1\n"
            "LOOKUP_TABLE default\n")
    return head.encode() + values.astype("u1").tobytes() + b"\n"


def write_legacy_structured_grid(dims, points, scalars) -> bytes:
    head = (f"# vtk DataFile Version 3.0\nblunt fin\nBINARY\nDATASET STRUCTURED_GRID\n"
            f"DIMENSIONS {dims[0]} {dims[1]} {dims[2]}\nPOINTS {len(points)} float\n")
    body = points.astype(">f4").tobytes() + f"\nPOINT_DATA {len(scalars)}\nSCALARS density float 1\nLOOKUP_TABLE default\n".encode()
    return head.encode() + body + scalars.astype(">f4").tobytes() + b"\n"


def write_legacy_unstructured_binary(positions, tets, scalars) -> bytes:
    n, m = len(positions), len(tets)
    head = f"# vtk DataFile Version 3.0\nspx\nBINARY\nDATASET UNSTRUCTURED_GRID\nPOINTS {n} float\n"
    cells = np.column_stack([np.full(m, 4), tets]).astype(">i4")
    out = head.encode() + positions.astype(">f4").tobytes() + f"\nCELLS {m} {5 * m}\n".encode()
    out += cells.tobytes() + f"\nCELL_TYPES {m}\n".encode() + np.full(m, 10, ">i4").tobytes()
    out += f"\nPOINT_DATA {n}\nSCALARS scalars float 1\nLOOKUP_TABLE default\n".encode()
    return out + scalars.astype(">f4").tobytes() + b"\n"


def write_npz(positions, tets, scalars) -> bytes:
    """An uncompressed ``.npz`` with the arrays ``save_volume`` writes (numpy's own writer)."""
    import io

    buf = io.BytesIO()
    np.savez(buf, positions=positions.astype(np.float32), tets=tets.astype(np.int32),
             scalars=scalars.astype(np.float32), scalar_range=np.array([scalars.min(), scalars.max()]),
             field_name=np.array("scalars"), name=np.array("spx"))
    return buf.getvalue()


# ---------------------------------------------------------------------------- sources
def _legacy_ascii_arrays(text: bytes):
    """Points, cells (with their sizes), types and the first point scalars of a legacy ASCII
    unstructured grid (a tiny parser for the corpus; the samples have one cell type)."""
    words = text.split()
    i = words.index(b"POINTS")
    n = int(words[i + 1])
    pts = np.array(words[i + 3:i + 3 + 3 * n], dtype=float).reshape(n, 3)
    j = words.index(b"CELLS")
    m, size = int(words[j + 1]), int(words[j + 2])
    flat = np.array(words[j + 3:j + 3 + size], dtype=np.int64)
    k = int(flat[0])
    cells = flat.reshape(m, k + 1)[:, 1:]
    s = words.index(b"LOOKUP_TABLE")
    scal = np.array(words[s + 2:s + 2 + n], dtype=float)
    return pts, cells, scal


def sources() -> list[Source]:
    """The file sets the corpus mutates (see the module docstring)."""
    d = {n: (DATA / n).read_bytes() for n in ("spx.vtk", "tetraMesh.vtk", "hexa.vtk", "bluntfinxyz.bin",
                                              "bluntfinq.bin", "neghip.nhdr", "neghip_66x66x66_uint8.raw")}
    out = [
        Source("spx.vtk", {"spx.vtk": d["spx.vtk"]}, "spx.vtk", "spx.vtk", header=400, text=True),
        Source("tetraMesh.vtk", {"tetraMesh.vtk": d["tetraMesh.vtk"]}, "tetraMesh.vtk", "tetraMesh.vtk",
               header=200, text=True),
        Source("hexa.vtk", {"hexa.vtk": d["hexa.vtk"]}, "hexa.vtk", "hexa.vtk", header=300, text=True),
        Source("bluntfinxyz.bin", {"bluntfinxyz.bin": d["bluntfinxyz.bin"], "bluntfinq.bin": d["bluntfinq.bin"]},
               "bluntfinxyz.bin", "bluntfinxyz.bin", header=12, binary_kind="plot3d-xyz"),
        Source("bluntfinq.bin", {"bluntfinxyz.bin": d["bluntfinxyz.bin"], "bluntfinq.bin": d["bluntfinq.bin"]},
               "bluntfinq.bin", "bluntfinxyz.bin", header=28, binary_kind="plot3d-q"),
        Source("neghip.nhdr", {"neghip.nhdr": d["neghip.nhdr"], "neghip_66x66x66_uint8.raw": d["neghip_66x66x66_uint8.raw"]},
               "neghip.nhdr", "neghip.nhdr", header=len(d["neghip.nhdr"]), text=True),
        Source("neghip.raw", {"neghip_66x66x66_uint8.raw": d["neghip_66x66x66_uint8.raw"]},
               "neghip_66x66x66_uint8.raw", "neghip_66x66x66_uint8.raw",
               options={"dims": [66, 66, 66], "dtype": "uint8"}, header=0, binary_kind="raw"),
    ]
    # the same data in the other formats
    pts, tets, scal = _legacy_ascii_arrays(d["tetraMesh.vtk"])
    spx_pts, spx_tets, spx_s = _legacy_ascii_arrays(d["spx.vtk"])
    hx_pts, hx_cells, hx_s = _legacy_ascii_arrays(d["hexa.vtk"])
    neg = np.frombuffer(d["neghip_66x66x66_uint8.raw"], np.uint8).reshape(66, 66, 66)
    small = np.ascontiguousarray(neg[1:65:4, 1:65:4, 1:65:4])  # 16^3
    xyz = np.frombuffer(d["bluntfinxyz.bin"], ">f4", 3 * 40960, 12).reshape(3, 32, 32, 40)
    q = np.frombuffer(d["bluntfinq.bin"], ">f4", 40960, 28).reshape(32, 32, 40)
    sub = (slice(None, None, 3), slice(None, None, 3), slice(None, None, 4))
    bf_pts = np.stack([c[sub].ravel() for c in xyz], axis=1)
    bf_dims = (xyz[0][sub].shape[2], xyz[0][sub].shape[1], xyz[0][sub].shape[0])
    gen = {
        "tetraMesh.off": (write_off(pts, tets, scal), 40, True, ""),
        "spx.vtu": (write_vtu(spx_pts, spx_tets, 10, spx_s, mode="appended", compress=True), 1500, False, "xml-appended"),
        "hexa.vtu": (write_vtu(hx_pts[:2000], hx_cells[(hx_cells < 2000).all(axis=1)], 12, hx_s[:2000],
                               np.arange(int((hx_cells < 2000).all(axis=1).sum())) * 0.5,
                               mode="binary", header="UInt64"), 600, False, ""),
        "neghip.vti": (write_vti(small.astype(np.float32), (4.0, 4.0, 4.0), mode="appended", compress=True),
                       700, False, "xml-appended"),
        "neghip64.vti": (write_vti(small.astype(np.float32), mode="appended", compress=True, header="UInt64",
                                   b64_appended=True), 700, False, "xml-appended"),
        "neghip_ascii.vti": (write_vti(small.astype(np.float32), mode="ascii"), 500, True, ""),
        "neghip.nrrd": (write_nrrd(small.astype(np.int16), encoding="gzip"), 160, False, ""),
        "neghip_be.nrrd": (write_nrrd(small.astype(np.int16), endian="big", spacings=(0.5, 0.5, 2.0)), 160, False, ""),
        "neghip_sp.vtk": (write_legacy_structured_points(small), 180, False, ""),
        "bluntfin_sg.vtk": (write_legacy_structured_grid(bf_dims, bf_pts, q[sub].ravel()), 120, False, ""),
        "spx_binary.vtk": (write_legacy_unstructured_binary(spx_pts, spx_tets, spx_s), 100, False, ""),
        "spx.npz": (write_npz(spx_pts, spx_tets, spx_s), 400, False, ""),
    }
    for name, (blob, header, text, kind) in gen.items():
        out.append(Source(name, {name: blob}, name, name, header=header, text=text, binary_kind=kind))
    return out


# ---------------------------------------------------------------------------- mutations
def _replace(blob: bytes, start: int, end: int, new: bytes) -> bytes:
    return blob[:start] + new + blob[end:]


def _numbers(blob: bytes, lo: int, hi: int):
    return [m.span() for m in NUMBER.finditer(blob, lo, hi)]


_KEYWORD_LINE = re.compile(rb"^[A-Z_]{3,}[ \t][^\n]{0,200}$", re.M)


def _header_spans(src: Source, blob: bytes):
    """Spans of the numbers a header declares: legacy VTK keyword lines (counts, dimensions,
    spacing), NRRD field lines, the .off counts, VTK XML tag attributes."""
    name = src.name
    if name.endswith((".vtu", ".vti")):
        tags_end = blob.find(b"<AppendedData")
        spans = _numbers(blob, 0, tags_end if tags_end > 0 else len(blob))
        return [s for s in spans if blob.rfind(b"<", 0, s[0]) > blob.rfind(b">", 0, s[0])]
    if name.endswith(".vtk"):
        spans = []
        for m in _KEYWORD_LINE.finditer(blob):
            if m.group(0).split()[0] in (b"DATASET", b"LOOKUP_TABLE") and len(m.group(0).split()) < 3:
                continue
            spans += _numbers(blob, m.start(), m.end())
        return spans
    if name.endswith(".off"):
        return _numbers(blob, 0, blob.find(b"\n"))
    if name.endswith(".npz"):  # the shapes in the .npy headers of an uncompressed archive
        spans = []
        for m in re.finditer(rb"'shape': \(([^)]*)\)", blob):
            spans += _numbers(blob, m.start(1), m.end(1))
        return spans
    return _numbers(blob, 0, min(src.header, len(blob)))


def _header_edits(src: Source, blob: bytes, rng, count: int):
    """Header numbers replaced by hostile values, and dimensions swapped."""
    out = []
    if src.binary_kind == "plot3d-xyz" or src.binary_kind == "plot3d-q":
        dims = np.frombuffer(blob, ">i4", 3).copy()
        for label, new in (("dims swapped 0<->1", dims[[1, 0, 2]]), ("dims swapped 0<->2", dims[[2, 1, 0]]),
                           ("dims huge", [2147483647, dims[1], dims[2]]), ("dims negative", [dims[0], -dims[1], dims[2]]),
                           ("dims zero", [dims[0], dims[1], 0]), ("dims 1x1x1", [1, 1, 1]),
                           ("dims 2x2x1", [2, 2, 1]), ("dims 1290^3", [1290, 1290, 1290])):
            out.append((f"header: {label}", np.asarray(new, ">i4").tobytes() + blob[12:]))
        return out[:count]
    if src.binary_kind == "xml-appended":  # the compression header of the first appended array
        at = blob.index(b"_", blob.index(b"<AppendedData")) + 1
        b64 = b'encoding="base64"' in blob[blob.index(b"<AppendedData"):at]
        if not b64:
            hs = 8 if b'header_type="UInt64"' in blob[:400] else 4
            fmt = "<" + ("Q" if hs == 8 else "I")
            nb, bs, last = (struct.unpack_from(fmt, blob, at + i * hs)[0] for i in range(3))
            for label, word, value in (("nblocks huge", 0, 2**31 - 1), ("block size 1000^3", 1, 4 * 10**9 // max(nb, 1)),
                                       ("last block huge", 2, 2**31), ("compressed size huge", 3, 2**31 - 1),
                                       ("block size zero", 1, 0)):
                if hs == 4 and value >= 2**32:
                    value = 2**32 - 1
                out.append((f"header: {label}", _replace(blob, at + word * hs, at + (word + 1) * hs, struct.pack(fmt, value))))
    # the sizes of the blow-ups: a grid header claiming 1290^3 points
    for pattern, new in ((rb'WholeExtent="[^"]*"', b'WholeExtent="0 1289 0 1289 0 1289"'),
                         (rb"sizes: [^\n]*", b"sizes: 1290 1290 1290"),
                         (rb"DIMENSIONS [^\n]*", b"DIMENSIONS 1290 1290 1290")):
        m = re.search(pattern, blob[:4000])
        if m:
            out.append((f"header: {m.group(0).decode()} -> {new.decode()}", _replace(blob, *m.span(), new)))
    spans = [s for s in _header_spans(src, blob) if s[1] - s[0] < 24]
    # two different integers on one line swapped (dimensions: same product)
    for a, b in spans:
        line_end = blob.find(b"\n", b)
        nxt = [s for s in spans if s[0] > b and (line_end < 0 or s[0] < line_end)]
        if nxt and blob[a:b] != blob[nxt[0][0]:nxt[0][1]] and b"." not in blob[a:b] + blob[nxt[0][0]:nxt[0][1]]:
            c, e = nxt[0]
            out.append((f"header: {blob[a:b].decode()} and {blob[c:e].decode()} swapped",
                        blob[:a] + blob[c:e] + blob[b:c] + blob[a:b] + blob[e:]))
            break
    if spans:
        for _ in range(max(0, count - len(out))):
            a, b = spans[int(rng.integers(len(spans)))]
            tok = blob[a:b]
            pool = FLOAT_EDITS + INT_EDITS if (b"." in tok or b"e" in tok.lower()) else INT_EDITS + FLOAT_EDITS[:6]
            new = pool[int(rng.integers(len(pool)))].encode()
            out.append((f"header: {tok.decode()!s} at {a} -> {new.decode()}", _replace(blob, a, b, new)))
    return out[:count]


def _value_edits(src: Source, blob: bytes, rng, count: int):
    """Coordinates / scalars in the data part set to NaN or float32-overflowing values."""
    out = []
    values = [b"nan", b"1e30", b"3e38", b"1e39", b"-3e38"]
    if src.binary_kind.startswith("plot3d"):
        n = (len(blob) - src.header) // 4
        for v in (np.nan, 1e30, 3e38, -3e38, np.inf):
            b = bytearray(blob)
            for _ in range(int(rng.integers(1, 4))):
                i = src.header + 4 * int(rng.integers(n))
                b[i:i + 4] = np.array(v, ">f4").tobytes()
            out.append((f"value: {v}", bytes(b)))
        return out[:count]
    if src.text:
        header = set(_header_spans(src, blob))
        spans = [s for s in _numbers(blob, min(src.header, len(blob)), len(blob)) if s not in header]
        if src.name.endswith(".vti"):
            spans = [s for s in spans if blob.rfind(b"<", 0, s[0]) < blob.rfind(b">", 0, s[0])]
        for _ in range(count):
            if not spans:
                break
            picks = sorted({spans[int(rng.integers(len(spans)))] for _ in range(int(rng.integers(1, 4)))}, reverse=True)
            v = values[int(rng.integers(len(values)))]
            b = blob
            for a, e in picks:  # from the end, so earlier spans stay valid
                b = _replace(b, a, e, v)
            out.append((f"value: {len(picks)} numbers -> {v.decode()}", b))
    return out[:count]


BOMB_BYTES = 1 << 30
_DEFLATE: list = []


def _deflate_bomb(wrapper: str) -> bytes:
    """A zlib (``'zlib'``) or gzip (``'gzip'``) stream of :data:`BOMB_BYTES` zero bytes (~4.7 MB),
    deflated once per process."""
    if not _DEFLATE:
        z = zlib.compressobj(1, zlib.DEFLATED, -15)
        chunk = b"\0" * (1 << 24)
        crc = adler = None
        parts = []
        for _ in range(BOMB_BYTES >> 24):
            parts.append(z.compress(chunk))
            crc = zlib.crc32(chunk, crc or 0)
            adler = zlib.adler32(chunk, 1 if adler is None else adler)
        parts.append(z.flush())
        _DEFLATE.extend([b"".join(parts), crc, adler])
    raw, crc, adler = _DEFLATE
    if wrapper == "zlib":
        return b"\x78\x01" + raw + struct.pack(">I", adler)
    return b"\x1f\x8b\x08\x00\x00\x00\x00\x00\x00\xff" + raw + struct.pack("<II", crc, BOMB_BYTES & 0xFFFFFFFF)


def _bomb(src: Source, blob: bytes) -> list:
    """Compressed data that inflates to 1 GiB (declared as such where the format declares sizes)."""
    big = BOMB_BYTES
    if src.name == "neghip.nrrd":
        payload = _deflate_bomb("gzip")
        head = blob[:blob.index(b"\n\n") + 2].replace(b"sizes: 16 16 16", b"sizes: 1024 1024 512")
        return [("bomb: gzip data inflating to 1 GiB", head + payload)]
    if src.name == "neghip.vti":
        payload = _deflate_bomb("zlib")
        at = blob.index(b"_", blob.index(b"<AppendedData")) + 1
        header = struct.pack("<IIII", 1, big, 0, len(payload))
        head = blob[:at].replace(b'WholeExtent="0 15 0 15 0 15"', b'WholeExtent="0 1023 0 1023 0 255"')
        head = head.replace(b'Extent="0 15 0 15 0 15"', b'Extent="0 1023 0 1023 0 255"')
        return [("bomb: one zlib block inflating to 1 GiB", head + header + payload + b"\n</AppendedData>\n</VTKFile>\n"),
                ("bomb: block declared 4 KiB inflating to 1 GiB",
                 head.replace(b"0 1023 0 1023 0 255", b"0 15 0 15 0 15") + struct.pack("<IIII", 1, 16384, 0, len(payload))
                 + payload + b"\n</AppendedData>\n</VTKFile>\n")]
    return []


def mutations(src: Source, rng, *, truncations=4, flips=6, edits=7, values=3) -> list:
    """``[(label, bytes)]`` corrupted variants of ``src``'s target (see the module docstring)."""
    blob = src.files[src.target]
    out = [("truncated to 0 bytes", b"")]
    head = max(src.header, 16)
    for i in range(truncations - 1):
        n = int(rng.integers(1, min(head, len(blob)))) if i == 0 else int(rng.integers(1, len(blob)))
        out.append((f"truncated to {n} bytes", blob[:n]))
    for _ in range(flips):
        b = bytearray(blob)
        where = []
        for _ in range(int(rng.integers(1, 9))):
            limit = min(len(b), head) if rng.random() < 0.5 else len(b)
            i = int(rng.integers(limit))
            b[i] = int(rng.integers(256))
            where.append(i)
        out.append((f"bytes flipped at {sorted(where)}", bytes(b)))
    out += _header_edits(src, blob, rng, edits)
    out += _value_edits(src, blob, rng, values)
    out += _bomb(src, blob)
    return out


def option_edits(src: Source) -> list:
    """Wrong load options for a raw file: ``[(label, options)]``."""
    if src.binary_kind != "raw":
        return []
    return [("option: dims negative", {**src.options, "dims": [66, 66, -66]}),
            ("option: dims zero", {**src.options, "dims": [66, 0, 66]}),
            ("option: dims 1290^3", {**src.options, "dims": [1290, 1290, 1290]}),
            ("option: dims swapped", {**src.options, "dims": [66, 33, 132]}),
            ("option: dims 1x1x1", {**src.options, "dims": [1, 1, 287496]}),
            ("option: dtype float32", {**src.options, "dtype": "float32", "dims": [33, 66, 33]}),
            ("option: spacing 3e38", {**src.options, "spacing": [3e38, 1, 1]}),
            ("option: origin 1e30, spacing 1", {**src.options, "origin": [1e30, 0, 0]})]


def write_corpus(folder: Path, *, seed: int = SEED, bombs: bool = True) -> list[dict]:
    """Write every case into ``folder/<id>/`` and return the case list (JSON-serialisable)."""
    folder = Path(folder)
    rng = np.random.default_rng(seed)
    originals = folder / "originals"
    originals.mkdir(parents=True, exist_ok=True)
    cases = []
    for src in sources():
        for name, blob in src.files.items():
            p = originals / src.name / name
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(blob)
        variants = [(label, blob, src.options) for label, blob in mutations(src, rng)
                    if bombs or not label.startswith("bomb")]
        variants += [(label, src.files[src.target], opts) for label, opts in option_edits(src)]
        variants.insert(0, ("unchanged", src.files[src.target], src.options))
        for label, blob, opts in variants:
            cid = f"{len(cases):04d}"
            d = folder / cid
            d.mkdir()
            files = {}
            for name in src.files:
                p = d / name
                if name == src.target:
                    p.write_bytes(blob)
                else:
                    try:
                        os.link(originals / src.name / name, p)
                    except OSError:
                        p.write_bytes(src.files[name])
                files[name] = str(p)
            cases.append({"id": cid, "source": src.name, "mutation": label, "files": files,
                          "load": str(d / src.load), "options": dict(opts)})
    (folder / "cases.json").write_text(json.dumps(cases, indent=1))
    return cases


# ---------------------------------------------------------------------------- running
def run_cases(cases, command, *, env=None, workers=2, batch=20, case_seconds=20.0, log=None,
              exits=None, startup_seconds=120.0) -> dict:
    """Run ``cases`` through worker processes (``command``, reading JSON lines on stdin, printing
    ``{"start": id}`` then a result with ``outcome`` per case), ``batch`` cases per process and
    ``workers`` processes at a time. A worker that dies mid-case gives that case the outcome
    ``hang`` (killed by its alarm or by the watchdog), ``blowup`` (killed by SIGKILL: the kernel's
    out-of-memory killer) or ``crash`` (any other death: a native abort, a segfault); the rest of
    its batch runs in a new worker. ``env``: a dict, or a function giving each process its own.
    ``exits``: a list that gets ``{"returncode", "alive"}`` per process (``alive``: it printed
    ``{"alive": true}`` after its last case). Returns ``{id: result}``."""
    import signal
    import subprocess
    import threading
    from concurrent.futures import ThreadPoolExecutor

    results: dict = {}
    lock = threading.Lock()

    def run(chunk):
        todo = list(chunk)
        while todo:
            text = "".join(json.dumps(c) + "\n" for c in todo)
            proc = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True, cwd=ROOT,
                                    env=env() if callable(env) else env)
            try:
                out, err = proc.communicate(text, timeout=case_seconds * len(todo) + startup_seconds)
                watchdog = False
            except subprocess.TimeoutExpired:
                proc.kill()
                out, err = proc.communicate()
                watchdog = True
            current, done, alive = None, {}, False
            for line in out.splitlines():
                try:
                    d = json.loads(line)
                except ValueError:
                    continue
                if not isinstance(d, dict):
                    continue
                if d.get("alive"):
                    alive = True
                elif "start" in d:
                    current = d["start"]
                elif "outcome" in d:
                    done[d["id"]] = d
                    current = None
            rc = proc.returncode
            if exits is not None:
                with lock:
                    exits.append({"returncode": rc, "alive": alive})
            if current is None and not watchdog and rc != 0 and len(done) < len(todo):
                current = next(c["id"] for c in todo if c["id"] not in done)  # died before starting
            if current is not None:
                if watchdog or rc == -signal.SIGALRM:
                    outcome = "hang"
                elif rc == -signal.SIGKILL:
                    outcome = "blowup"
                else:
                    outcome = "crash"
                done[current] = {"id": current, "outcome": outcome, "returncode": rc,
                                 "message": (err or "").strip()[-600:]}
            with lock:
                results.update(done)
                if log is not None:
                    for r in done.values():
                        log(r)
            todo = [c for c in todo if c["id"] not in done]
            if current is None and todo:  # the worker stopped without a reason: do not loop
                for c in todo:
                    results[c["id"]] = {"id": c["id"], "outcome": "crash", "returncode": rc,
                                        "message": (err or "").strip()[-600:]}
                todo = []

    chunks = [cases[i:i + batch] for i in range(0, len(cases), batch)]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(run, chunks))
    return results


# ---------------------------------------------------------------------------- checking
#: Mutations every reader must refuse through a size check (the issue's blow-ups).
SIZE_REFUSALS = ("bomb", "1290 1290", "1289", "1290^3")


def summarize(cases, results, bad_outcomes, path) -> tuple:
    """``(outcome counts, [one line per bad case])``; the summary is written to ``path`` (JSON)
    and its counts printed."""
    import collections

    counts = collections.Counter(r["outcome"] for r in results.values())
    by_id = {c["id"]: c for c in cases}
    bad = [f"{by_id[k]['source']} / {by_id[k]['mutation']}: {r['outcome']}: {r.get('message', '')[:300]}"
           for k, r in sorted(results.items()) if r["outcome"] in bad_outcomes]
    summary = {"cases": len(cases), "outcomes": dict(counts), "bad": bad}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(summary, indent=1))
    print(json.dumps({"cases": len(cases), "outcomes": dict(counts)}))
    return counts, bad


def unexpected(cases, results, *, unchanged: str, refused: str) -> list:
    """Cases whose outcome is not the one their mutation calls for: every unchanged source gives
    ``unchanged``, every size-check mutation (:data:`SIZE_REFUSALS`) gives ``refused``."""
    out = []
    for c in cases:
        r = results[c["id"]]
        want = unchanged if c["mutation"] == "unchanged" else (
            refused if any(k in c["mutation"] for k in SIZE_REFUSALS) else None)
        if want is not None and r["outcome"] != want:
            out.append((c["source"], c["mutation"], r))
    return out
