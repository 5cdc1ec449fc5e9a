"""The DataArrays of VTK XML files (``.vti``, ``.vts``, ``.vtr``, ``.vtu``): the XML tree and the
decoding of each array, whatever its encoding. Our own decoder: xml.etree + base64 + zlib/lzma +
numpy. The grids and meshes are assembled from these arrays by :mod:`.vti` and :mod:`.vtk`.

Encodings: ``format="ascii"``; ``format="binary"`` (inline base64, header and data encoded
together or separately); ``format="appended"`` with ``<AppendedData encoding="raw">`` (raw bytes
after ``_``) or ``encoding="base64"``. Compression: none, ``vtkZLibDataCompressor`` or
``vtkLZMADataCompressor`` with VTK's block header ``[nblocks, block_size, last_block_size,
compressed sizes...]``. ``header_type`` UInt32 (default) or UInt64; ``byte_order``
Little/BigEndian. Sizes are checked before anything is allocated (:meth:`XMLReader.check_fits`,
:meth:`XMLReader.decode`: a compressed block never inflates past its declared size).
"""
from __future__ import annotations

import base64
import binascii
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..memory import check_memory, format_bytes
from ._common import DEFLATE_MAX_RATIO, MIN_TEXT_BYTES, fail, inflate, tokens_to_array

__all__ = ["XML_TYPES", "XMLReader"]

XML_TYPES = {
    "Int8": "i1", "UInt8": "u1", "Int16": "i2", "UInt16": "u2", "Int32": "i4", "UInt32": "u4",
    "Int64": "i8", "UInt64": "u8", "Float32": "f4", "Float64": "f8", "Char": "i1", "UChar": "u1",
}
_B64_STRIP = re.compile(rb"\s+")


class XMLReader:
    """The XML tree of a VTK XML file and the decoding of its DataArrays."""

    def __init__(self, path: Path, data: bytes):
        self.path = path
        self.file_size = len(data)
        self.appended = memoryview(b"")
        self.appended_b64 = False
        start = data.find(b"<AppendedData")
        if start >= 0:
            tag_end = data.find(b">", start)
            if tag_end < 0:
                raise fail(path, "truncated <AppendedData> tag")
            tag = data[start:tag_end + 1]
            under = data.find(b"_", tag_end)
            if under < 0:
                raise fail(path, "AppendedData without the '_' marker")
            end = data.rfind(b"</AppendedData>")
            if end < under:
                raise fail(path, "truncated appended data (no </AppendedData>)")
            m = re.search(rb'encoding\s*=\s*"([^"]*)"', tag)
            enc = m.group(1).decode("latin-1") if m else "raw"
            if enc not in ("raw", "base64"):
                raise fail(path, f"unknown AppendedData encoding {enc!r}")
            self.appended_b64 = enc == "base64"
            if self.appended_b64:
                self.appended = memoryview(_B64_STRIP.sub(b"", data[under + 1:end]))
            else:
                self.appended = memoryview(data)[under + 1:end]
            if data.rfind(b"</VTKFile>") < end:
                raise fail(path, "truncated: no </VTKFile> after the appended data")
            xml_text = data[:tag_end + 1] + b"</AppendedData></VTKFile>"
        else:
            xml_text = data
        try:
            self.root = ET.fromstring(xml_text)
        except ET.ParseError as exc:
            raise fail(path, f"malformed XML ({exc})") from None
        if self.root.tag != "VTKFile":
            raise fail(path, f"not a VTK XML file (root element <{self.root.tag}>)")
        bo = self.root.get("byte_order", "LittleEndian")
        if bo not in ("LittleEndian", "BigEndian"):
            raise fail(path, f"unknown byte_order {bo!r}")
        self.endian = "<" if bo == "LittleEndian" else ">"
        ht = self.root.get("header_type", "UInt32")
        if ht not in ("UInt32", "UInt64"):
            raise fail(path, f"unsupported header_type {ht!r} (UInt32 or UInt64)")
        self.header = np.dtype(self.endian + ("u4" if ht == "UInt32" else "u8"))
        comp = self.root.get("compressor", "")
        if comp in ("", None):
            self.codec = None
        elif comp == "vtkZLibDataCompressor":
            self.codec = "zlib"
        elif comp == "vtkLZMADataCompressor":
            self.codec = "lzma"
        else:
            raise fail(path, f"unsupported compressor {comp!r} (zlib and lzma are supported)")

    # ------------------------------------------------------------------ decoding
    def _b64(self, text, what: str) -> bytes:
        try:
            return base64.b64decode(text, validate=True)
        except (binascii.Error, ValueError):
            raise fail(self.path, f"{what}: corrupt base64 data") from None

    def _split_b64(self, text, header_bytes: int, body_bytes, what: str) -> tuple[bytes, bytes]:
        """Decode a header and the payload after it from base64 text that may run on (appended
        data holds the next arrays too). VTK encodes header and payload separately (the header
        padded with '='); a single stream for both is accepted as well. ``body_bytes(head)``
        gives the payload length from the decoded header."""
        hc = 4 * math.ceil(header_bytes / 3)
        if len(text) < hc:
            raise fail(self.path, f"{what}: truncated base64 header")
        head = self._b64(text[:hc], what)[:header_bytes]
        nbody = body_bytes(head)
        if header_bytes % 3 == 0 or bytes(text[hc - 1:hc]) == b"=":  # separate streams
            bc = 4 * math.ceil(nbody / 3)
            if len(text) < hc + bc:
                raise fail(self.path, f"{what}: truncated base64 data (the header declares {nbody:,} "
                                      f"bytes, {len(text) - hc:,} base64 characters are left)")
            return head, self._b64(text[hc:hc + bc], what)[:nbody]
        tc = 4 * math.ceil((header_bytes + nbody) / 3)
        if len(text) < tc:
            raise fail(self.path, f"{what}: truncated base64 data (the header declares {nbody:,} "
                                  f"bytes, {len(text) - hc:,} base64 characters are left)")
        allb = self._b64(text[:tc], what)
        return allb[:header_bytes], allb[header_bytes:header_bytes + nbody]

    def _blocks_header(self, raw: bytes, what: str, need: int) -> tuple[int, int, int]:
        hs = self.header.itemsize
        if len(raw) < 3 * hs:
            raise fail(self.path, f"{what}: truncated compression header")
        nb, bs, last = (int(x) for x in np.frombuffer(raw, self.header, 3))
        total = bs * nb if last == 0 else bs * (nb - 1) + last
        if nb > self.file_size // hs or last > bs or total != need:
            raise fail(
                self.path,
                f"{what}: the compression header declares {nb:,} blocks of {bs:,} bytes (last "
                f"{last:,}), the array needs {need:,} bytes",
            )
        return nb, bs, last

    def decode(self, payload, b64: bool, dtype: np.dtype, count: int, what: str) -> np.ndarray:
        """``count`` values of ``dtype`` (a read-only array of that type) from a binary payload."""
        hs = self.header.itemsize
        need = count * dtype.itemsize
        check_memory(self.path, 2 * need, f"{what}: {count:,} values")
        if self.codec is None:
            def body_bytes(head):
                if len(head) < hs:
                    raise fail(self.path, f"{what}: truncated data header")
                nbytes = int(np.frombuffer(head, self.header, 1)[0])
                if nbytes < need:
                    raise fail(self.path, f"{what}: the data header declares {nbytes:,} bytes, the "
                                          f"array needs {need:,}")
                return nbytes

            if b64:
                head, body = self._split_b64(payload, hs, body_bytes, what)
            else:
                head = bytes(payload[:hs])
                body = payload[hs:hs + body_bytes(head)]
            if len(body) < need:
                raise fail(self.path, f"{what}: truncated: {len(body):,} bytes present, the array "
                                      f"needs {need:,}")
            raw = body[:need]
        else:
            first = self._b64(payload[: 4 * hs], what) if b64 else bytes(payload[: 3 * hs])  # 3 words
            nb, bs, last = self._blocks_header(first, what, need)
            hbytes = (3 + nb) * hs

            def sizes_of(head):
                if len(head) < hbytes:
                    raise fail(self.path, f"{what}: truncated compression header ({nb:,} blocks declared)")
                return np.frombuffer(head, self.header, nb, offset=3 * hs).astype(np.int64)

            if b64:
                head, body = self._split_b64(payload, hbytes, lambda h: int(sizes_of(h).sum()), what)
            else:
                head = bytes(payload[:hbytes])
                body = payload[hbytes:hbytes + int(sizes_of(head).sum())]
            sizes = sizes_of(head)
            if sizes.sum() > len(body):
                raise fail(self.path, f"{what}: truncated: the header declares {int(sizes.sum()):,} "
                                      f"compressed bytes, {len(body):,} are present")
            chunks, pos = [], 0
            for i, sz in enumerate(sizes):
                want = last if (i == nb - 1 and last) else bs
                chunks.append(inflate(self.path, body[pos:pos + int(sz)], self.codec, want,
                                      f"{what}: compressed block {i}"))
                pos += int(sz)
            raw = b"".join(chunks)
        return np.frombuffer(raw, dtype, count)

    def min_bytes(self, el: ET.Element, tuples: int) -> float:
        """The fewest bytes of the file that can hold this DataArray's ``tuples`` tuples."""
        t = XML_TYPES.get(el.get("type"), "u1")
        try:
            nc = max(int(el.get("NumberOfComponents", "1")), 1)
        except ValueError:
            nc = 1
        count = tuples * nc
        fmt = el.get("format", "ascii")
        if fmt == "ascii":
            return count * MIN_TEXT_BYTES - 1
        nbytes = count * np.dtype(t).itemsize
        if self.codec == "zlib":
            nbytes /= DEFLATE_MAX_RATIO
        elif self.codec == "lzma":
            nbytes = 0  # no useful bound: the memory check applies
        if fmt == "binary" or self.appended_b64:
            nbytes *= 4 / 3
        return nbytes

    def array(self, el: ET.Element, tuples: int, what: str) -> tuple[str, np.ndarray]:
        """(name, values (tuples, components)) of a DataArray; values keep the array's own type
        (ascii: float64)."""
        name = el.get("Name", "")
        label = f"{what} {name!r}" if name else what
        t = el.get("type")
        if t not in XML_TYPES:
            raise fail(self.path, f"{label}: unsupported DataArray type {t!r}")
        dtype = np.dtype(self.endian + XML_TYPES[t])
        try:
            nc = int(el.get("NumberOfComponents", "1"))
        except ValueError:
            raise fail(self.path, f"{label}: bad NumberOfComponents {el.get('NumberOfComponents')!r}") from None
        if not 1 <= nc <= 64:
            raise fail(self.path, f"{label}: bad NumberOfComponents {nc}")
        count = tuples * nc
        fmt = el.get("format", "ascii")
        if fmt == "ascii":
            text = (el.text or "").encode("latin-1", "replace")
            if count > (len(text) + 1) // MIN_TEXT_BYTES:
                raise fail(self.path, f"{label}: expected {count:,} ascii values, the element holds "
                                      f"{len(text):,} characters")
            tokens = text.split()
            if len(tokens) < count:
                raise fail(self.path, f"{label}: expected {count:,} ascii values, found {len(tokens):,}")
            vals = tokens_to_array(self.path, tokens[:count], label)
        elif fmt == "binary":
            text = _B64_STRIP.sub(b"", (el.text or "").encode("latin-1", "replace"))
            vals = self.decode(text, True, dtype, count, label)
        elif fmt == "appended":
            try:
                off = int(el.get("offset", ""))
            except ValueError:
                raise fail(self.path, f"{label}: appended DataArray without a valid offset") from None
            if off < 0 or off >= len(self.appended):
                raise fail(self.path, f"{label}: appended offset {off:,} outside the appended data "
                                      f"({len(self.appended):,} bytes)")
            vals = self.decode(self.appended[off:], self.appended_b64, dtype, count, label)
        else:
            raise fail(self.path, f"{label}: unknown DataArray format {fmt!r}")
        return name, vals.reshape(tuples, nc)

    def check_fits(self, arrays, what: str) -> None:
        """``arrays``: ``[(DataArray element, tuples)]``. Refuse counts the file cannot hold."""
        need = sum(self.min_bytes(el, n) for el, n in arrays)
        if need > self.file_size:
            raise fail(self.path, f"{what}: its arrays need at least {format_bytes(need)}, the file "
                                  f"holds {format_bytes(self.file_size)} (truncated, or a corrupt count)")
