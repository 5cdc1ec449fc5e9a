"""Volume readers (core.volume.io): real files with their documented counts, synthetic files
written here with numpy/struct (independent writers) read back exactly, bad input, and a seeded
fuzz (test_fuzz.py) of corrupted real files is run in subprocesses."""
import base64
import gzip
import json
import os
import struct
import subprocess
import sys
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest

from core.volume.io import load_tet_volume, load_volume, save_volume
from core.volume.io.plot3d import default_q_path
from core.volume.model import CurvilinearVolume, RegularVolume, TetVolume, VolumeError, signed_volumes

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "sample_data"
PY = sys.executable


def quiet(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **k)


# ============================================================================ real data
def test_spx():
    v = load_volume(DATA / "spx.vtk")
    assert isinstance(v, TetVolume)
    assert (v.n_vertices, v.n_tets) == (2896, 12936)
    assert v.scalar_range[0] == 0.0 and abs(v.scalar_range[1] - 2.254) < 1e-6
    assert len(v.boundary_faces) == 2760
    assert v.reoriented == 0 and v.degenerate_removed == 0
    assert v.field_name == "scalars"


def test_tetramesh():
    v = load_volume(DATA / "tetraMesh.vtk")
    assert (v.n_vertices, v.n_tets) == (55, 160)
    assert np.all(signed_volumes(v.positions, v.tets) > 0)


def test_hexa_split_is_conforming():
    import meshio

    v = load_volume(DATA / "hexa.vtk")
    hexes = meshio.read(DATA / "hexa.vtk").cells_dict["hexahedron"]
    assert v.n_vertices == 12167
    assert v.n_tets == 6 * len(hexes)
    assert np.all(signed_volumes(v.positions, v.tets) > 0)
    # every interior triangle shared by exactly two tets (face_adjacency raises on > 2), and the
    # tet boundary is exactly the boundary quads of the hex mesh split by their min diagonal
    assert v.face_adjacency.shape == (v.n_tets, 4)
    faces = hexes[:, [[0, 4, 7, 3], [1, 2, 6, 5], [0, 1, 5, 4], [3, 7, 6, 2], [0, 3, 2, 1], [4, 5, 6, 7]]].reshape(-1, 4)
    key, inv, cnt = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True, return_counts=True)
    outer = faces[cnt[inv.reshape(-1)] == 1]
    expected = set()
    for q in outer.tolist():
        m = q.index(min(q))
        q = q[m:] + q[:m]
        expected.add(tuple(sorted((q[0], q[1], q[2]))))
        expected.add(tuple(sorted((q[0], q[2], q[3]))))
    got = {tuple(sorted(f)) for f in v.boundary_faces.tolist()}
    assert got == expected
    bbox_vol = np.prod(v.bbox[1] - v.bbox[0])
    assert np.isclose(signed_volumes(v.positions, v.tets).sum() / 6, bbox_vol, rtol=1e-5)


def test_blunt_fin():
    c = quiet(load_volume, DATA / "bluntfinxyz.bin")
    assert isinstance(c, CurvilinearVolume) and c.dims == (40, 32, 32)
    v = c.to_tets()
    assert v.n_vertices == 40960
    assert v.n_tets + v.degenerate_removed == 187395
    assert v.degenerate_removed == 77 and v.n_tets == 187318
    assert v.field_name == "density"
    assert abs(v.scalar_range[0] - 0.1926) < 1e-4 and abs(v.scalar_range[1] - 4.9775) < 1e-4
    assert default_q_path(DATA / "bluntfinxyz.bin").name == "bluntfinq.bin"
    # field by name and by index agree; momentum from the raw big-endian file
    raw = np.frombuffer((DATA / "bluntfinq.bin").read_bytes(), ">f4", 40960, 12 + 16 + 4 * 40960 * 1)
    for f in ("momentum-x", 1, "1"):
        m = quiet(load_volume, DATA / "bluntfinxyz.bin", field=f)
        assert np.array_equal(m.scalars, raw)
    x = np.frombuffer((DATA / "bluntfinxyz.bin").read_bytes(), ">f4", 40960, 12)
    assert np.array_equal(c.positions[:, 0], x)


def test_neghip_nhdr_and_raw():
    a = load_volume(DATA / "neghip.nhdr")
    b = load_volume(DATA / "neghip_66x66x66_uint8.raw", dims=(66, 66, 66), dtype="uint8")
    raw = np.fromfile(DATA / "neghip_66x66x66_uint8.raw", np.uint8)
    for v in (a, b):
        assert isinstance(v, RegularVolume) and v.dims == (66, 66, 66)
        assert np.array_equal(v.scalars, raw.astype(np.float32))
        assert v.spacing == (1.0, 1.0, 1.0)
    t = a.to_tets()  # once: 1.37 M tets
    assert t.n_tets == 65 ** 3 * 5 == 1373125
    assert t.degenerate_removed == 0 and t.reoriented == 0


# ============================================================================ .off
def test_off_read_write_roundtrip(tmp_path):
    p = np.array([[0, 0, 0, 1.5], [1, 0, 0, 2], [0, 1, 0, 3], [0, 0, 1, 4], [1, 1, 1, 5]])
    t = np.array([[0, 1, 2, 3], [1, 3, 2, 4]])
    f = tmp_path / "a.off"
    f.write_text("5 2\n" + "\n".join(" ".join(map(str, r)) for r in p) + "\n"
                 + "\n".join(" ".join(map(str, r)) for r in t) + "\n")
    v = load_volume(f)
    assert np.array_equal(v.positions, p[:, :3].astype(np.float32))
    assert np.array_equal(v.scalars, p[:, 3].astype(np.float32))
    assert v.n_tets == 2 and v.reoriented == 1  # the second tet is negatively oriented
    save_volume(v, tmp_path / "b.off")
    w = load_volume(tmp_path / "b.off")
    assert np.array_equal(w.positions, v.positions) and np.array_equal(w.tets, v.tets)
    assert np.array_equal(w.scalars, v.scalars) and w.reoriented == 0


@pytest.mark.parametrize("text, match", [
    ("5 2\n0 0 0 1\n", "truncated"),
    ("4 1\n0 0 0 1\n1 0 0 1\n0 1 0 1\n0 0 1 1\n0 1 2 4\n", "out of range"),
    ("4 1\n0 0 0 1\n1 0 0 1\n0 1 0 1\n0 0 1 1\n0 1 2 3\n7 7\n", "unexpected values"),
    ("4 1\n0 0 0 1\n1 0 0 x\n0 1 0 1\n0 0 1 1\n0 1 2 3\n", "non-number"),
    ("4 1\n0 0 0 1\n1 0 0 1\n0 1 0 1\n0 0 1 1\n0 1 2 2.5\n", "integers"),
    ("OFF\n4 1 0\n", "surface"),
    ("", "empty"),
])
def test_off_errors(tmp_path, text, match):
    f = tmp_path / "bad.off"
    f.write_text(text)
    with pytest.raises(VolumeError, match=match) as e:
        load_volume(f)
    assert str(f) in str(e.value)


def test_off_nan_scalars_need_mask(tmp_path):
    f = tmp_path / "nan.off"
    f.write_text("4 1\n0 0 0 nan\n1 0 0 1\n0 1 0 2\n0 0 1 3\n0 1 2 3\n")
    with pytest.raises(VolumeError, match="NaN"):
        load_volume(f)
    v = quiet(load_volume, f, mask_nonfinite=True)
    assert v.scalars[0] == 1.0


# ============================================================================ .vtu / .vtk unstructured
def _vtu(path, points, cells, point_data=None, cell_data=None):
    """A minimal ASCII VTU written by hand. cells: list of (vtk_type, connectivity list)."""
    conn = " ".join(str(i) for _, c in cells for i in c)
    offs = " ".join(str(x) for x in np.cumsum([len(c) for _, c in cells]))
    types = " ".join(str(t) for t, _ in cells)
    arr = lambda name, a: f'<DataArray type="Float64" Name="{name}" format="ascii">{" ".join(map(repr, map(float, a)))}</DataArray>'  # noqa: E731
    pd = "".join(arr(k, v) for k, v in (point_data or {}).items())
    cd = "".join(arr(k, v) for k, v in (cell_data or {}).items())
    path.write_text(
        '<?xml version="1.0"?><VTKFile type="UnstructuredGrid" version="0.1" byte_order="LittleEndian">'
        f'<UnstructuredGrid><Piece NumberOfPoints="{len(points)}" NumberOfCells="{len(cells)}">'
        f'<PointData>{pd}</PointData><CellData>{cd}</CellData>'
        f'<Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">{" ".join(map(repr, np.ravel(points).astype(float)))}</DataArray></Points>'
        f'<Cells><DataArray type="Int64" Name="connectivity" format="ascii">{conn}</DataArray>'
        f'<DataArray type="Int64" Name="offsets" format="ascii">{offs}</DataArray>'
        f'<DataArray type="UInt8" Name="types" format="ascii">{types}</DataArray></Cells>'
        '</Piece></UnstructuredGrid></VTKFile>'
    )


CUBE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)


def test_vtu_hex_and_tetra_with_fields(tmp_path):
    pts = np.vstack([CUBE, CUBE + [2, 0, 0], [[4, 0, 0]]])  # hex, hex (bigger below), tet
    pts[8:16] = CUBE * [1, 1, 3] + [2, 0, 0]  # second hex is 1 x 1 x 3
    cells = [(12, list(range(8))), (12, list(range(8, 16))), (10, [9, 8 + 1 + 1, 8 + 5, 16])]
    s = np.arange(17, dtype=float) * 0.5
    f = tmp_path / "m.vtu"
    _vtu(f, pts, cells, point_data={"s": s, "t": -s}, cell_data={"c": [1.0, 3.0, 5.0]})
    v = load_volume(f)
    assert v.n_vertices == 17 and v.n_tets == 6 + 6 + 1
    assert np.array_equal(v.scalars, s.astype(np.float32)) and v.field_name == "s"
    assert np.all(signed_volumes(v.positions, v.tets) > 0)
    assert np.isclose(signed_volumes(v.positions, v.tets).sum() / 6, 1 + 3 + 1 / 2, rtol=1e-6)
    assert np.array_equal(load_volume(f, field="t").scalars, -s.astype(np.float32))
    assert np.array_equal(load_volume(f, field=1).scalars, -s.astype(np.float32))
    with pytest.warns(UserWarning, match="cell data"):
        c = load_volume(f, field="c")
    # cell -> point, volume weighted: a vertex only in hex 0 gets 1, only in hex 1 gets 3;
    # vertex 9 (hex 1 of volume 3, value 3, and the tet of volume 1/2, value 5) gets
    # (3*3 + 5/2) / (3 + 1/2)
    assert c.scalars[0] == 1.0 and c.scalars[12] == 3.0
    assert np.isclose(c.scalars[9], (3 * 3 + 5 / 2) / (3 + 1 / 2))
    with pytest.raises(VolumeError, match="no data array named 'zz'"):
        load_volume(f, field="zz")
    with pytest.raises(VolumeError, match="out of range"):
        load_volume(f, field=9)


def test_vtu_wedge_pyramid_tetra10(tmp_path):
    # a unit cube as two wedges, one pyramid on top (apex at z = 2), one tetra10 beside
    p = np.vstack([CUBE, [[0.5, 0.5, 2.0]], [[3, 0, 0], [4, 0, 0], [3, 1, 0], [3, 0, 1]]])
    mids = [(p[a] + p[b]) / 2 for a, b in ((9, 10), (10, 11), (9, 11), (9, 12), (10, 12), (11, 12))]
    p = np.vstack([p, mids])
    cells = [(13, [0, 2, 1, 4, 6, 5]), (13, [0, 3, 2, 4, 7, 6]), (14, [4, 5, 6, 7, 8]),
             (24, [9, 10, 11, 12] + list(range(13, 19))), (5, [0, 1, 2])]  # + a skipped triangle
    f = tmp_path / "w.vtu"
    _vtu(f, p, cells, point_data={"s": np.arange(len(p))})
    with pytest.warns(UserWarning):
        v = load_volume(f)
    assert v.n_tets == 3 + 3 + 2 + 1
    assert v.n_vertices == 13  # the 6 mid-edge nodes of the tetra10 are unreferenced: dropped
    assert np.all(signed_volumes(v.positions, v.tets) > 0)
    assert np.isclose(signed_volumes(v.positions, v.tets).sum() / 6, 1 + 1 / 3 + 1 / 6)
    assert v.face_adjacency.shape == (9, 4)
    # the reduction is said: in the volume, a warning, and the CLI's info (JSON and a note)
    assert v.reduced_cells == {"tetra10": 1} and v.dropped_nodes == 6
    with pytest.warns(UserWarning, match=r"1 tetra10 cells reduced to their corner vertices \(6 nodes dropped"):
        load_volume(f)
    r = _cli("info", f)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["reduced_cells"] == {"tetra10": 1} and d["dropped_nodes"] == 6
    assert "tetra10" in r.stderr and "6 nodes dropped" in r.stderr


def test_vtu_write_roundtrip(tmp_path):
    v = load_volume(DATA / "spx.vtk")
    save_volume(v, tmp_path / "s.vtu")
    w = load_volume(tmp_path / "s.vtu")
    assert np.array_equal(w.positions, v.positions) and np.array_equal(w.tets, v.tets)
    assert np.array_equal(w.scalars, v.scalars)
    save_volume(v, tmp_path / "s.npz")
    z = load_volume(tmp_path / "s.npz")
    assert np.array_equal(z.tets, v.tets) and z.scalar_range == v.scalar_range
    # a VTU under another name is recognised by its content (or told by format=)
    import shutil

    shutil.copy(tmp_path / "s.vtu", tmp_path / "renamed")
    shutil.copy(tmp_path / "s.vtu", tmp_path / "renamed.xml")
    for other in (load_volume(tmp_path / "renamed"), load_volume(tmp_path / "renamed.xml", format="vtu")):
        assert np.array_equal(other.tets, v.tets) and np.array_equal(other.scalars, v.scalars)


def _legacy_ug(path, pts, cells, types, scalars=None):
    lines = ["# vtk DataFile Version 3.0", "t", "ASCII", "DATASET UNSTRUCTURED_GRID", f"POINTS {len(pts)} float"]
    lines += [" ".join(map(str, r)) for r in pts]
    lines += [f"CELLS {len(cells)} {sum(len(c) + 1 for c in cells)}"] + [" ".join(map(str, [len(c)] + list(c))) for c in cells]
    lines += [f"CELL_TYPES {len(cells)}"] + [str(t) for t in types]
    if scalars is not None:
        lines += [f"POINT_DATA {len(pts)}", "SCALARS s float 1", "LOOKUP_TABLE default"] + [str(x) for x in scalars]
    path.write_text("\n".join(lines) + "\n")


def test_vtk_unstructured_errors(tmp_path):
    pts = CUBE.tolist() + [[0.5, 0.5, 0.5], [0.5, 0.5, -1]]
    f = tmp_path / "a.vtk"
    _legacy_ug(f, pts, [[0, 1, 2, 3, 4, 5, 6, 7, 8, 9]], [15], np.arange(10))  # pentagonal prism
    with pytest.raises(VolumeError, match="unsupported cell type") as e:
        load_volume(f)
    assert str(f) in str(e.value)
    _legacy_ug(f, pts, [[0, 1, 2, 30]], [10], np.arange(10))
    with pytest.raises(VolumeError, match="out of range"):
        load_volume(f)
    _legacy_ug(f, pts, [[0, 1, 2, 3]], [10], None)
    with pytest.raises(VolumeError, match="no point or cell data"):
        load_volume(f)
    s = np.arange(10.0)
    s[3] = np.nan
    _legacy_ug(f, pts, [[0, 1, 3, 4]], [10], s)
    with pytest.raises(VolumeError, match="NaN"):
        quiet(load_volume, f)
    f.write_text("# vtk DataFile Version 3.0\nt\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 10 float\n0 0 0\n")
    with pytest.raises(VolumeError) as e:
        load_volume(f)
    assert str(f) in str(e.value)


# ============================================================================ legacy structured
def _legacy_structured(path, kind, dims, values, binary=False, points=None, origin=(0, 0, 0), spacing=(1, 1, 1)):
    head = f"# vtk DataFile Version 3.0\nsynthetic\n{'BINARY' if binary else 'ASCII'}\nDATASET {kind}\n"
    head += f"DIMENSIONS {dims[0]} {dims[1]} {dims[2]}\n"
    body = b""
    if kind == "STRUCTURED_POINTS":
        head += f"ORIGIN {origin[0]} {origin[1]} {origin[2]}\nSPACING {spacing[0]} {spacing[1]} {spacing[2]}\n"
    else:
        head += f"POINTS {len(points)} float\n"
        body += (points.astype(">f4").tobytes() + b"\n") if binary else (" ".join(map(repr, points.astype(np.float32).ravel().tolist())) + "\n").encode()
    tail = f"POINT_DATA {values.size}\nFIELD extra 1\nfoo 2 {values.size} float\n"
    extra = np.zeros(2 * values.size)
    tail_b = tail.encode() + ((extra.astype(">f4").tobytes() + b"\n") if binary else (" ".join("0" for _ in extra) + "\n").encode())
    sc = "SCALARS density short 1\nLOOKUP_TABLE default\n".encode()
    sc += (values.astype(">i2").tobytes() + b"\n") if binary else (" ".join(map(str, values.tolist())) + "\n").encode()
    path.write_bytes(head.encode() + body + tail_b + sc)


@pytest.mark.parametrize("binary", [False, True])
def test_legacy_structured_points_and_grid(tmp_path, binary):
    dims = (4, 3, 2)
    vals = (np.arange(24) * 37 - 300).astype(np.int16)
    f = tmp_path / "sp.vtk"
    _legacy_structured(f, "STRUCTURED_POINTS", dims, vals, binary, origin=(1, 2, 3), spacing=(0.5, 0.25, 2))
    v = load_volume(f)
    assert isinstance(v, RegularVolume) and v.dims == dims
    assert v.origin == (1, 2, 3) and v.spacing == (0.5, 0.25, 2)
    assert np.array_equal(v.scalars, vals.astype(np.float32)) and v.field_name == "density"
    assert load_tet_volume(f).n_tets == 5 * 3 * 2 * 1
    rng = np.random.default_rng(4)
    pts = RegularVolume(dims, (1, 1, 1), (0, 0, 0), vals).point_positions() + rng.uniform(-0.1, 0.1, (24, 3))
    g = tmp_path / "sg.vtk"
    _legacy_structured(g, "STRUCTURED_GRID", dims, vals, binary, points=pts)
    c = load_volume(g, field="density")
    assert isinstance(c, CurvilinearVolume)
    assert np.array_equal(c.positions, pts.astype(np.float32))
    assert np.array_equal(c.scalars, vals.astype(np.float32))
    assert np.all(quiet(load_volume, g, field="foo").scalars == 0)  # 2-component FIELD array -> magnitude
    data = g.read_bytes()
    g.write_bytes(data[: len(data) - 20])
    with pytest.raises(VolumeError, match="truncated") as e:
        load_volume(g)
    assert str(g) in str(e.value)


# ============================================================================ .vti
def _vti(path, values, *, fmt="ascii", compress=False, header="UInt32", order="LittleEndian",
         joint=True, origin=(0, 0, 0), spacing=(1, 1, 1), extent0=(0, 0, 0), block=64, b64_appended=False,
         dtype="f4", name="v"):
    nz, ny, nx = values.shape
    e = extent0
    ext = f"{e[0]} {e[0] + nx - 1} {e[1]} {e[1] + ny - 1} {e[2]} {e[2] + nz - 1}"
    end = "<" if order == "LittleEndian" else ">"
    hd = end + ("I" if header == "UInt32" else "Q")
    raw = values.astype(end + dtype).tobytes()
    xml_type = {"f4": "Float32", "f8": "Float64", "i2": "Int16", "u1": "UInt8"}[dtype]

    def payload():
        if not compress:
            return struct.pack(hd, len(raw)), raw
        blocks = [raw[i:i + block] for i in range(0, len(raw), block)]
        comp = [zlib.compress(b) for b in blocks]
        last = len(blocks[-1]) if len(blocks[-1]) != block else 0
        return struct.pack(end + ("I" if header == "UInt32" else "Q") * (3 + len(comp)), len(comp), block, last, *map(len, comp)), b"".join(comp)

    appended = b""
    if fmt == "ascii":
        da = f'<DataArray type="{xml_type}" Name="{name}" format="ascii">{" ".join(map(repr, values.ravel().tolist()))}</DataArray>'
    elif fmt == "binary":
        h, d = payload()
        text = base64.b64encode(h + d) if (joint and not compress) else base64.b64encode(h) + base64.b64encode(d)
        da = f'<DataArray type="{xml_type}" Name="{name}" format="binary">\n{text.decode()}\n</DataArray>'
    else:
        h, d = payload()
        da = f'<DataArray type="{xml_type}" Name="{name}" format="appended" offset="0"/>'
        appended = (base64.b64encode(h) + base64.b64encode(d)) if b64_appended else h + d
    comp = ' compressor="vtkZLibDataCompressor"' if compress else ""
    xml = (f'<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" byte_order="{order}" header_type="{header}"{comp}>\n'
           f'<ImageData WholeExtent="{ext}" Origin="{origin[0]} {origin[1]} {origin[2]}" Spacing="{spacing[0]} {spacing[1]} {spacing[2]}">\n'
           f'<Piece Extent="{ext}"><PointData Scalars="{name}">{da}</PointData><CellData/></Piece>\n</ImageData>\n')
    out = xml.encode()
    if fmt == "appended":
        out += f'<AppendedData encoding="{"base64" if b64_appended else "raw"}">\n_'.encode() + appended + b"\n</AppendedData>\n"
    out += b"</VTKFile>\n"
    path.write_bytes(out)


VTI_CASES = [
    dict(fmt="ascii"),
    dict(fmt="binary"),
    dict(fmt="binary", joint=False),
    dict(fmt="binary", header="UInt64"),
    dict(fmt="binary", compress=True),
    dict(fmt="binary", compress=True, header="UInt64", order="BigEndian"),
    dict(fmt="appended"),
    dict(fmt="appended", compress=True),
    dict(fmt="appended", compress=True, header="UInt64", block=100),
    dict(fmt="appended", compress=True, block=96),  # blocks divide the data: last block size 0
    dict(fmt="appended", b64_appended=True),
    dict(fmt="appended", b64_appended=True, compress=True, header="UInt64"),
    dict(fmt="appended", order="BigEndian", dtype="f8"),
    dict(fmt="binary", dtype="i2"),
]


@pytest.mark.parametrize("case", VTI_CASES, ids=lambda c: "-".join(f"{k}={v}" for k, v in c.items()))
def test_vti_encodings(tmp_path, case):
    rng = np.random.default_rng(5)
    vals = rng.normal(size=(3, 4, 8)).astype(np.float32) * 10  # (nz, ny, nx) = 96 values
    if case.get("dtype") == "i2":
        vals = np.round(vals).astype(np.float32)
    f = tmp_path / "v.vti"
    _vti(f, vals, origin=(1, 2, 3), spacing=(0.5, 1, 2), extent0=(2, 0, 1), **case)
    v = load_volume(f)
    assert isinstance(v, RegularVolume) and v.dims == (8, 4, 3)
    assert np.array_equal(v.scalars, vals.ravel())
    assert v.spacing == (0.5, 1, 2) and v.origin == (1 + 2 * 0.5, 2, 3 + 1 * 2)


def test_vti_corrupt_and_truncated(tmp_path):
    vals = np.arange(96, dtype=np.float32).reshape(3, 4, 8)
    f = tmp_path / "v.vti"
    _vti(f, vals, fmt="appended", compress=True)
    data = f.read_bytes()
    i = data.index(b'encoding="raw">\n_') + 17 + 4 * (3 + 6) + 3  # inside the first compressed block
    f.write_bytes(data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1:])
    with pytest.raises(VolumeError, match="compressed block 0: corrupt compressed data|inflates to") as e:
        load_volume(f)
    assert str(f) in str(e.value)
    f.write_bytes(data[: len(data) // 2])
    with pytest.raises(VolumeError):
        load_volume(f)
    _vti(f, vals, fmt="binary")
    f.write_text(f.read_text().replace('Name="v"', 'Name="v" NumberOfComponents="2"'))
    with pytest.raises(VolumeError, match="truncated|expected"):
        load_volume(f)


def test_sizes_are_checked_before_allocating(tmp_path, monkeypatch):
    """Every count a header declares is checked against the bytes the file can hold, a
    compressed block never inflates past its declared size, and the memory is checked first;
    the errors give the numbers (issue 17)."""
    import core.volume.memory as memory

    monkeypatch.setattr(memory, "available_memory", lambda: 200_000_000)
    vals = np.arange(64, dtype=np.float32).reshape(4, 4, 4)
    f = tmp_path / "v.vti"
    _vti(f, vals, fmt="appended", compress=True, block=256)
    good = f.read_bytes()
    f.write_bytes(good.replace(b'Extent="0 3 0 3 0 3"', b'Extent="0 1289 0 1289 0 1289"'))
    with pytest.raises(VolumeError, match=r'v\.vti: WholeExtent "0 1289 0 1289 0 1289" \(1290x1290x1290 = '
                                          r"2,146,689,000 points\): its arrays need at least 8\.3 MB, the file holds"):
        load_volume(f)
    f.write_bytes(good.replace(b'WholeExtent="0 3 0 3 0 3"', b'WholeExtent="0 1289 0 1289 0 1289"', 1))
    with pytest.raises(VolumeError, match=r"assembling 1 pieces into 1290x1290x1290 points needs 19\.3 GB, more "
                                          r"than the 200\.0 MB of memory available"):
        load_volume(f)
    # one block declared 256 bytes whose zlib stream inflates to 1 MB
    at = good.index(b'encoding="raw">\n_') + len(b'encoding="raw">\n_')
    bomb = zlib.compress(b"\0" * (1 << 20))
    f.write_bytes(good[:at] + struct.pack("<IIII", 1, 256, 0, len(bomb)) + bomb + b"\n</AppendedData>\n</VTKFile>\n")
    with pytest.raises(VolumeError, match="compressed block 0: the compressed data inflates to more than the 256 bytes"):
        load_volume(f)
    # an attached gzip NRRD whose sizes line declares 1024x1024x512 shorts
    n = tmp_path / "big.nrrd"
    _nrrd(n, np.zeros((4, 4, 4)), encoding="gzip")
    n.write_bytes(n.read_bytes().replace(b"sizes: 4 4 4", b"sizes: 1024 1024 512"))
    with pytest.raises(VolumeError, match=r"big\.nrrd: a 1024x1024x512 grid of short needs 3\.8 GB, more than the "
                                          r"200\.0 MB of memory available"):
        load_volume(n)
    monkeypatch.setattr(memory, "available_memory", lambda: 20_000_000_000)
    with pytest.raises(VolumeError, match=r"the header declares 1\.1 GB of data, but \d+ compressed bytes inflate "
                                          r"to at most"):
        load_volume(n)
    # a legacy VTK count larger than the file
    t = tmp_path / "t.vtk"
    t.write_text("# vtk DataFile Version 3.0\nt\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 99999999 float\n0 0 0\n")
    with pytest.raises(VolumeError, match=r"the header declares a POINTS count of 99,999,999, more than the \d+ "
                                          r"bytes of the file can hold"):
        load_volume(t)
    t.write_text("# vtk DataFile Version 3.0\nt\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 30 float\n0 0 0\n")
    with pytest.raises(VolumeError, match=r"the header declares 90 POINTS values, the file can hold at most 3 values"):
        load_volume(t)


# ============================================================================ NRRD
def _nrrd(path, values, *, dtype="<i2", encoding="raw", extra="", detached=False):
    nz, ny, nx = values.shape
    end = "little" if dtype[0] == "<" else "big"
    tname = {"i2": "short", "u1": "uchar", "f4": "float", "f8": "double"}[dtype[1:]]
    raw = values.astype(dtype).tobytes()
    if encoding == "gzip":
        raw = gzip.compress(raw)
    hdr = f"NRRD0004\n# comment\ntype: {tname}\ndimension: 3\nsizes: {nx} {ny} {nz}\nendian: {end}\nencoding: {encoding}\n{extra}"
    if detached:
        (path.parent / "data.bin").write_bytes(raw)
        path.write_text(hdr + "data file: data.bin\n")
    else:
        path.write_bytes((hdr + "\n").encode() + raw)


@pytest.mark.parametrize("kw", [
    dict(), dict(encoding="gzip"), dict(dtype=">i2"), dict(dtype="<f8", detached=True),
    dict(encoding="gzip", detached=True, dtype=">f4"),
])
def test_nrrd(tmp_path, kw):
    vals = (np.arange(60).reshape(3, 4, 5) * 11 - 200).astype(np.float32)
    f = tmp_path / ("v.nhdr" if kw.get("detached") else "v.nrrd")
    _nrrd(f, vals, extra="spacings: 0.5 2 3\nkey:=value\n", **kw)
    v = load_volume(f)
    assert isinstance(v, RegularVolume) and v.dims == (5, 4, 3)
    assert np.array_equal(v.scalars, vals.ravel()) and v.spacing == (0.5, 2, 3)


def test_nrrd_space_directions(tmp_path):
    vals = np.arange(24, dtype=np.float32).reshape(2, 3, 4)
    f = tmp_path / "d.nrrd"
    _nrrd(f, vals, dtype="<f4", extra="space: right-anterior-superior\nspace directions: (2,0,0) (0,3,0) (0,0,4)\nspace origin: (1,1,1)\n")
    v = load_volume(f)
    assert isinstance(v, RegularVolume) and v.spacing == (2, 3, 4) and v.origin == (1, 1, 1)
    _nrrd(f, vals, dtype="<f4", extra="space directions: (0,1,0) (1,0,0) (0,0,1)\n")
    c = load_volume(f)
    assert isinstance(c, CurvilinearVolume)
    assert np.allclose(c.positions[1], [0, 1, 0]) and np.allclose(c.positions[4], [1, 0, 0])


def test_nrrd_errors(tmp_path):
    vals = np.zeros((3, 4, 5), np.float32)
    f = tmp_path / "e.nrrd"
    _nrrd(f, vals, dtype="<f4")
    f.write_bytes(f.read_bytes()[:-10])
    with pytest.raises(VolumeError, match="truncated") as e:
        load_volume(f)
    assert str(f) in str(e.value)
    f.write_text("NRRD0004\ntype: float\ndimension: 2\nsizes: 3 4\nencoding: raw\n\n")
    with pytest.raises(VolumeError, match="3 axes"):
        load_volume(f)
    f.write_text("NRRD0004\ntype: quaternion\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n\n")
    with pytest.raises(VolumeError, match="unsupported type"):
        load_volume(f)
    vals[0, 0, 0] = np.inf
    _nrrd(f, vals, dtype="<f4")
    with pytest.raises(VolumeError, match="NaN or infinite"):
        load_volume(f)
    assert quiet(load_volume, f, mask_nonfinite=True).scalars[0] == 0


# ============================================================================ raw
def test_raw(tmp_path):
    vals = np.arange(2 * 3 * 4, dtype=np.float32) - 5
    f = tmp_path / "v.raw"
    vals.astype(">f4").tofile(f)
    v = load_volume(f, dims=(4, 3, 2), dtype="float32", endian="big", spacing=(1, 2, 3))
    assert v.dims == (4, 3, 2) and np.array_equal(v.scalars, vals) and v.spacing == (1, 2, 3)
    with pytest.raises(VolumeError, match="does not match") as e:
        load_volume(f, dims=(4, 3, 3), dtype="float32")
    assert str(f) in str(e.value)
    with pytest.raises(VolumeError, match="needs its dimensions"):
        load_volume(f)
    with pytest.raises(VolumeError, match="unsupported dtype"):
        load_volume(f, dims=(4, 3, 2), dtype="complex")


# ============================================================================ PLOT3D
def _rec(endian, payload, markers):
    if not markers:
        return payload
    m = struct.pack(endian + "i", len(payload))
    return m + payload + m


def _plot3d(tmp, grids, *, endian="<", markers=False, multi=False, precision=4, iblank=False, stem="g"):
    """grids: list of (dims, xyz (n,3), iblank (n,), q (5, n))."""
    fdt = endian + ("f4" if precision == 4 else "f8")
    xyz = b""
    q = b""
    if multi:
        xyz += _rec(endian, struct.pack(endian + "i", len(grids)), markers)
        q += _rec(endian, struct.pack(endian + "i", len(grids)), markers)
    dims = b"".join(struct.pack(endian + "3i", *g[0]) for g in grids)
    xyz += _rec(endian, dims, markers)
    q += _rec(endian, dims, markers)
    for dm, p, ib, qq in grids:
        rec = p.T.astype(fdt).tobytes() + (ib.astype(endian + "i4").tobytes() if iblank else b"")
        xyz += _rec(endian, rec, markers)
        q += _rec(endian, np.array([0.5, 1.0, 1e6, 2.0]).astype(fdt).tobytes(), markers)
        q += _rec(endian, qq.astype(fdt).tobytes(), markers)
    (tmp / f"{stem}xyz.bin").write_bytes(xyz)
    (tmp / f"{stem}q.bin").write_bytes(q)
    return tmp / f"{stem}xyz.bin"


def _grid(dims, seed, shift=0.0):
    rng = np.random.default_rng(seed)
    n = int(np.prod(dims))
    p = RegularVolume(dims, (1, 1, 1), (shift, 0, 0), np.zeros(n)).point_positions().astype(np.float64)
    p += rng.uniform(-0.1, 0.1, p.shape)
    return p, rng.uniform(0.5, 2.0, (5, n))


@pytest.mark.parametrize("endian", ["<", ">"])
@pytest.mark.parametrize("markers", [False, True])
def test_plot3d_single(tmp_path, endian, markers):
    dims = (4, 3, 5)
    p, q = _grid(dims, 6)
    f = _plot3d(tmp_path, [(dims, p, None, q)], endian=endian, markers=markers)
    v = load_volume(f, field="energy")
    assert isinstance(v, CurvilinearVolume) and v.dims == dims
    assert np.array_equal(v.positions, p.astype(np.float32))
    assert np.array_equal(v.scalars, q[4].astype(np.float32))
    assert np.array_equal(load_volume(f, field=2).scalars, q[2].astype(np.float32))
    m = load_volume(f, field="pressure").scalars
    expect = 0.4 * (q[4].astype(np.float32) - 0.5 * (q[1:4].astype(np.float32) ** 2).sum(0) / q[0].astype(np.float32))
    assert np.allclose(m, expect, rtol=1e-5)
    assert load_tet_volume(f).n_tets == 5 * 3 * 2 * 4


@pytest.mark.parametrize("markers", [False, True])
def test_plot3d_multigrid_iblank_float64(tmp_path, markers):
    d1, d2 = (3, 3, 3), (4, 2, 3)
    p1, q1 = _grid(d1, 7)
    p2, q2 = _grid(d2, 8, shift=5.0)
    ib1 = np.ones(27, np.int32)
    ib1[13] = 0  # centre point of a 3x3x3 grid: all 8 cells blanked
    ib2 = np.ones(24, np.int32)
    ib2[0] = 0  # a corner: one cell blanked
    f = _plot3d(tmp_path, [(d1, p1, ib1, q1), (d2, p2, ib2, q2)], endian="<", markers=markers,
                multi=True, precision=8, iblank=True)
    v = load_volume(f, field="density")
    assert isinstance(v, TetVolume)
    assert v.n_vertices == 27 + 24
    assert v.n_tets == 5 * (8 - 8) + 5 * (3 * 1 * 2 - 1)
    assert np.array_equal(v.positions, np.vstack([p1, p2]).astype(np.float32))
    assert np.array_equal(v.scalars, np.concatenate([q1[0], q2[0]]).astype(np.float32))
    g1 = load_volume(f, grid=1, field=3)
    assert isinstance(g1, CurvilinearVolume) and g1.dims == d2
    assert np.array_equal(g1.scalars, q2[3].astype(np.float32))
    assert np.array_equal(g1.iblank, ib2)
    with pytest.raises(VolumeError, match="grid 5 out of range"):
        load_volume(f, grid=5)


def test_plot3d_swapped_dims_are_refused_not_rendered_for_minutes(tmp_path):
    """The blunt fin's 40x32x32 header read as 32x40x32 (same point count): the grid folds over
    itself, so its cells overlap; it used to make ``render`` walk the reference rays for minutes.
    Now info and render refuse it at load with the reason."""
    xyz, q = (DATA / "bluntfinxyz.bin").read_bytes(), (DATA / "bluntfinq.bin").read_bytes()
    dims = np.frombuffer(xyz, ">i4", 3)
    swapped = dims[[1, 0, 2]].astype(">i4").tobytes()
    (tmp_path / "swxyz.bin").write_bytes(swapped + xyz[12:])
    (tmp_path / "swq.bin").write_bytes(swapped + q[12:])
    with pytest.raises(VolumeError, match=r"swxyz\.bin: the 32x40x32 grid folds over itself: .* tetrahedra "
                                          r"are oriented against the others"):
        quiet(load_tet_volume, tmp_path / "swxyz.bin")
    for cmd in (("info",), ("render", "--size", "32", "--out", tmp_path / "o.png")):
        r = _cli(cmd[0], tmp_path / "swxyz.bin", *cmd[1:])
        assert r.returncode == 2 and "folds over itself" in r.stderr and not (tmp_path / "o.png").exists()


def test_plot3d_errors(tmp_path):
    dims = (4, 3, 5)
    p, q = _grid(dims, 9)
    f = _plot3d(tmp_path, [(dims, p, None, q)], endian=">")
    data = f.read_bytes()
    f.write_bytes(data[:-100])
    with pytest.raises(VolumeError, match="PLOT3D xyz") as e:
        load_volume(f)
    assert str(f) in str(e.value)
    f.write_bytes(data)
    qf = tmp_path / "gq.bin"
    qd = qf.read_bytes()
    qf.write_bytes(qd[:12] + qd[12:40])
    with pytest.raises(VolumeError, match="PLOT3D q") as e:
        load_volume(f)
    assert str(qf) in str(e.value)
    qf.write_bytes(qd)
    with pytest.raises(VolumeError, match="unknown q field"):
        load_volume(f, field="vorticity")
    qf.unlink()
    with pytest.raises(VolumeError, match="no q file"):
        load_volume(f)


# ============================================================================ dispatch / CLI
def test_unknown_and_missing(tmp_path):
    with pytest.raises(VolumeError, match="no such file"):
        load_volume(tmp_path / "none.vtk")
    f = tmp_path / "x.dat"
    f.write_text("hello world\n")
    with pytest.raises(VolumeError, match="unknown volume format"):
        load_volume(f)
    g = tmp_path / "p.vtk"
    g.write_text("# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS 0 float\n")
    with pytest.raises(VolumeError, match="POLYDATA is not a volume"):
        load_volume(g)


def _cli(*args, cwd=ROOT):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([PY, "-m", "core.volume", *map(str, args)], capture_output=True, text=True, cwd=cwd, env=env, timeout=120)


def test_cli_info_convert_and_errors(tmp_path):
    r = _cli("info", DATA / "bluntfinxyz.bin", "--field", "density")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["vertices"] == 40960 and d["tetrahedra"] == 187318 and d["degenerate_removed"] == 77
    assert d["grid_dims"] == [40, 32, 32] and len(d["bbox"]) == 2 and "boundary_faces" in d
    r = _cli("convert", DATA / "tetraMesh.vtk", tmp_path / "t.off")
    assert r.returncode == 0, r.stderr
    v = load_volume(tmp_path / "t.off")
    assert (v.n_vertices, v.n_tets) == (55, 160)
    r = _cli("info", tmp_path / "missing.vtk")
    assert r.returncode == 2 and r.stdout == ""
    assert len(r.stderr.strip().splitlines()) == 1 and "missing.vtk" in r.stderr
    r = _cli("info", DATA / "neghip_66x66x66_uint8.raw", "--dims", "66,66,65")
    assert r.returncode == 2 and "does not match" in r.stderr
    # option values a reader refuses: one line naming the file, not argparse's usage text
    for dims, why in (("-66,66,66", "dims must be positive, got -66,66,66"), ("66,66", "dims must be three numbers"),
                      ("1,1,287496", "a grid of 1x1x287496 points has no cells")):
        r = _cli("info", DATA / "neghip_66x66x66_uint8.raw", "--dims", dims)
        assert r.returncode == 2 and r.stderr.startswith(f"error: {DATA / 'neghip_66x66x66_uint8.raw'}: "), r.stderr
        assert why in r.stderr and "usage" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    # a grid's info does not tetrahedralize it: the counts are computed
    r = _cli("info", DATA / "neghip.nhdr")
    d = json.loads(r.stdout)
    assert d["kind"] == "regular" and d["tetrahedra"] == 5 * 65 ** 3 and d["boundary_faces"] == 6
    assert d["cells"] == 65 ** 3 and d["grid_dims"] == [66, 66, 66]


# ============================================================================ fuzz
# The seeded fuzz of corrupted files runs in subprocesses with memory and time limits:
# tests/core/test_fuzz.py (corpus: fuzz_corpus.py, worker: fuzz_worker.py).


# ============================================================================ more grid variants
def test_xml_multipiece_vts_and_vtr(tmp_path):
    vals = np.arange(4 * 3 * 2, dtype=np.float64).reshape(2, 3, 4)  # (nz, ny, nx)
    arr = lambda a, n="s", nc=1: f'<DataArray type="Float64" Name="{n}" NumberOfComponents="{nc}" format="ascii">{" ".join(map(repr, np.ravel(a).tolist()))}</DataArray>'  # noqa: E731
    # two pieces splitting x at i = 1 (they share the plane i = 1)
    pieces = "".join(
        f'<Piece Extent="{x0} {x1} 0 2 0 1"><PointData>{arr(vals[:, :, x0:x1 + 1])}</PointData></Piece>'
        for x0, x1 in ((0, 1), (1, 3))
    )
    f = tmp_path / "m.vti"
    f.write_text('<VTKFile type="ImageData" version="1.0"><ImageData WholeExtent="0 3 0 2 0 1" Origin="0 0 0" '
                 f'Spacing="1 1 1">{pieces}</ImageData></VTKFile>')
    v = load_volume(f)
    assert v.dims == (4, 3, 2) and np.array_equal(v.scalars, vals.ravel().astype(np.float32))
    pts = RegularVolume((4, 3, 2), (1, 1, 1), (0, 0, 0), vals).point_positions() * [1, 2, 3]
    g = tmp_path / "m.vts"
    g.write_text('<VTKFile type="StructuredGrid" version="1.0"><StructuredGrid WholeExtent="0 3 0 2 0 1">'
                 f'<Piece Extent="0 3 0 2 0 1"><PointData>{arr(vals)}</PointData><Points>{arr(pts, "p", 3)}</Points>'
                 '</Piece></StructuredGrid></VTKFile>')
    c = load_volume(g)
    assert isinstance(c, CurvilinearVolume) and np.array_equal(c.positions, pts.astype(np.float32))
    h = tmp_path / "m.vtr"
    h.write_text('<VTKFile type="RectilinearGrid" version="1.0"><RectilinearGrid WholeExtent="0 3 0 2 0 1">'
                 f'<Piece Extent="0 3 0 2 0 1"><PointData>{arr(vals)}</PointData><Coordinates>'
                 f'{arr([0, 1, 3, 6], "x")}{arr([0, 1, 2], "y")}{arr([5, 7], "z")}</Coordinates></Piece>'
                 '</RectilinearGrid></VTKFile>')
    r = load_volume(h)
    assert isinstance(r, CurvilinearVolume)
    assert np.array_equal(r.positions[:4, 0], [0, 1, 3, 6]) and np.all(r.positions[12:, 2] == 7)


def test_legacy_cell_data_and_rectilinear(tmp_path):
    f = tmp_path / "c.vtk"
    f.write_text("# vtk DataFile Version 3.0\nc\nASCII\nDATASET RECTILINEAR_GRID\nDIMENSIONS 3 2 2\n"
                 "X_COORDINATES 3 float\n0 1 2\nY_COORDINATES 2 float\n0 1\nZ_COORDINATES 2 float\n0 1\n"
                 "CELL_DATA 2\nSCALARS c float\nLOOKUP_TABLE default\n2 4\n")
    with pytest.warns(UserWarning, match="cell data"):
        v = load_volume(f)
    assert isinstance(v, RegularVolume) and v.spacing == (1, 1, 1)
    # points on x = 0 touch only cell 0, x = 2 only cell 1, x = 1 both
    assert np.array_equal(v.values[0, 0], [2, 3, 4])


def test_cli_render_hook(monkeypatch):
    import importlib.machinery
    import types

    from core.volume import __main__ as cli

    mod = types.ModuleType("core.volume.cli_render")
    mod.__spec__ = importlib.machinery.ModuleSpec("core.volume.cli_render", None)

    def register(subparsers):
        p = subparsers.add_parser("render")
        p.add_argument("x")
        p.set_defaults(func=lambda args: 7)

    mod.register = register
    monkeypatch.setitem(sys.modules, "core.volume.cli_render", mod)
    import core.volume

    monkeypatch.setattr(core.volume, "cli_render", mod, raising=False)
    assert cli.main(["render", "a"]) == 7


# ============================================================================ VTK as the reference
def _vtk_image(vtk, dims=(7, 5, 4)):
    from vtk.util.numpy_support import numpy_to_vtk

    img = vtk.vtkImageData()
    img.SetDimensions(*dims)
    img.SetOrigin(1, 2, 3)
    img.SetSpacing(0.5, 1, 2)
    vals = np.random.default_rng(10).normal(size=int(np.prod(dims))).astype(np.float32)
    a = numpy_to_vtk(vals, deep=1)
    a.SetName("rho")
    img.GetPointData().SetScalars(a)
    return img, vals


@pytest.mark.parametrize("mode, comp, header, encode", [
    ("Ascii", None, 32, 0), ("Binary", None, 32, 0), ("Binary", "ZLib", 64, 0), ("Binary", "LZMA", 32, 0),
    ("Appended", None, 64, 0), ("Appended", "ZLib", 32, 0), ("Appended", "ZLib", 64, 1), ("Appended", "LZMA", 64, 0),
])
def test_vti_written_by_vtk(tmp_path, mode, comp, header, encode):
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import numpy_to_vtk

    img, vals = _vtk_image(vtk)
    vel = np.random.default_rng(12).normal(size=(len(vals), 3))
    va = numpy_to_vtk(vel, deep=1)
    va.SetName("vel")
    img.GetPointData().AddArray(va)  # a second array after the first in the appended block
    w = vtk.vtkXMLImageDataWriter()
    w.SetInputData(img)
    w.SetFileName(str(tmp_path / "v.vti"))
    getattr(w, f"SetDataModeTo{mode}")()
    getattr(w, f"SetCompressorTypeTo{comp or 'None'}")()
    getattr(w, f"SetHeaderTypeToUInt{header}")()
    w.SetEncodeAppendedData(encode)
    w.SetBlockSize(128)  # several compression blocks
    w.Write()
    v = load_volume(tmp_path / "v.vti")
    assert v.dims == (7, 5, 4) and v.origin == (1, 2, 3) and v.spacing == (0.5, 1, 2)
    assert np.array_equal(v.scalars, vals) and v.field_name == "rho"
    m = quiet(load_volume, tmp_path / "v.vti", field="vel")
    assert m.field_name == "vel (magnitude)"
    assert np.allclose(m.scalars, np.linalg.norm(vel, axis=1), rtol=1e-6)


@pytest.mark.parametrize("binary", [False, True])
def test_legacy_structured_written_by_vtk(tmp_path, binary):
    vtk = pytest.importorskip("vtk")
    img, vals = _vtk_image(vtk)
    w = vtk.vtkStructuredPointsWriter()
    w.SetInputData(img)
    w.SetFileName(str(tmp_path / "p.vtk"))
    w.SetFileTypeToBinary() if binary else w.SetFileTypeToASCII()
    w.Write()
    v = load_volume(tmp_path / "p.vtk")
    assert isinstance(v, RegularVolume) and v.dims == (7, 5, 4) and v.spacing == (0.5, 1, 2)
    # VTK's ASCII writer prints 6 significant digits; binary is exact
    assert np.allclose(v.scalars, vals, rtol=1e-5, atol=1e-6) and (not binary or np.array_equal(v.scalars, vals))
    sg = vtk.vtkStructuredGrid()
    sg.SetDimensions(7, 5, 4)
    pts = vtk.vtkPoints()
    rng = np.random.default_rng(11)
    p = RegularVolume((7, 5, 4), (1, 1, 1), (0, 0, 0), vals).point_positions() + rng.uniform(-0.1, 0.1, (140, 3))
    for q in p:
        pts.InsertNextPoint(*q)
    sg.SetPoints(pts)
    sg.GetPointData().SetScalars(img.GetPointData().GetScalars())
    w = vtk.vtkStructuredGridWriter()
    w.SetInputData(sg)
    w.SetFileName(str(tmp_path / "g.vtk"))
    w.SetFileTypeToBinary() if binary else w.SetFileTypeToASCII()
    w.Write()
    c = load_volume(tmp_path / "g.vtk")
    assert isinstance(c, CurvilinearVolume) and c.dims == (7, 5, 4)
    assert np.allclose(c.positions, p, atol=1e-5) and np.allclose(c.scalars, vals, rtol=1e-5, atol=1e-6)


def test_blunt_fin_and_neghip_match_vtk_readers():
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    r = vtk.vtkMultiBlockPLOT3DReader()
    r.SetXYZFileName(str(DATA / "bluntfinxyz.bin"))
    r.SetQFileName(str(DATA / "bluntfinq.bin"))
    r.SetScalarFunctionNumber(100)  # density
    r.Update()
    block = r.GetOutput().GetBlock(0)
    ours = quiet(load_volume, DATA / "bluntfinxyz.bin")
    d = [0, 0, 0]
    block.GetDimensions(d)
    assert tuple(d) == ours.dims
    assert np.array_equal(vtk_to_numpy(block.GetPoints().GetData()), ours.positions)
    assert np.array_equal(vtk_to_numpy(block.GetPointData().GetArray("Density")), ours.scalars)
    n = vtk.vtkNrrdReader()
    n.SetFileName(str(DATA / "neghip.nhdr"))
    n.Update()
    img = n.GetOutput()
    nv = load_volume(DATA / "neghip.nhdr")
    assert tuple(img.GetDimensions()) == nv.dims
    assert np.array_equal(vtk_to_numpy(img.GetPointData().GetScalars()).ravel().astype(np.float32), nv.scalars)


def test_vtk_reads_our_vtu(tmp_path):
    vtk = pytest.importorskip("vtk")
    v = load_volume(DATA / "hexa.vtk")
    save_volume(v, tmp_path / "h.vtu")
    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(str(tmp_path / "h.vtu"))
    r.Update()
    ug = r.GetOutput()
    assert ug.GetNumberOfPoints() == v.n_vertices and ug.GetNumberOfCells() == v.n_tets
    # VTK's own boundary extraction of our split sees only the outer hull: 22^2 quads * 6 * 2
    s = vtk.vtkDataSetSurfaceFilter()
    s.SetInputData(ug)
    s.Update()
    assert s.GetOutput().GetNumberOfCells() == 2 * 6 * 22 * 22


@pytest.mark.parametrize("writer", ["legacy", "legacy42", "legacy-binary", "xml"])
def test_vtk_reference_cells_split_positive(tmp_path, writer):
    """VTK's own reference cells (parametric coordinates fix its vertex order) come out as
    positively oriented tetrahedra filling VTK's cell volumes."""
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    ug = vtk.vtkUnstructuredGrid()
    pts = vtk.vtkPoints()
    ug.SetPoints(pts)
    shift = 0.0
    for cls in (vtk.vtkTetra, vtk.vtkHexahedron, vtk.vtkWedge, vtk.vtkPyramid):
        cell = cls()
        pc = cell.GetParametricCoords()
        n = cell.GetNumberOfPoints()
        ids = vtk.vtkIdList()
        for i in range(n):
            ids.InsertNextId(pts.InsertNextPoint(pc[3 * i] * 1.5 + shift, pc[3 * i + 1] * 0.8, pc[3 * i + 2] * 1.2))
        ug.InsertNextCell(cell.GetCellType(), ids)
        shift += 3.0
    s = vtk.vtkDoubleArray()
    s.SetName("s")
    for i in range(pts.GetNumberOfPoints()):
        s.InsertNextValue(float(i))
    ug.GetPointData().SetScalars(s)
    f = tmp_path / ("c.vtu" if writer == "xml" else "c.vtk")
    w = vtk.vtkXMLUnstructuredGridWriter() if writer == "xml" else vtk.vtkUnstructuredGridWriter()
    if writer == "legacy42":
        w.SetFileVersion(42)
    if writer == "legacy-binary":
        w.SetFileTypeToBinary()
    w.SetInputData(ug)
    w.SetFileName(str(f))
    w.Write()
    v = load_volume(f)
    assert v.reoriented == 0 and v.degenerate_removed == 0
    assert v.n_tets == 1 + 6 + 3 + 2
    sizes = vtk.vtkCellSizeFilter()
    sizes.SetInputData(ug)
    sizes.Update()
    expect = vtk_to_numpy(sizes.GetOutput().GetCellData().GetArray("Volume")).sum()
    assert np.isclose(signed_volumes(v.positions, v.tets).sum() / 6, expect, rtol=1e-6)
