"""Volume readers and writers (thesis 2.1, 3.4, 5): one module per format family.

* :func:`load_volume` -- dispatch by extension (or content) to the right reader; returns a
  :class:`TetVolume`, :class:`RegularVolume` or :class:`CurvilinearVolume` (or a TetVolume for
  multi-grid PLOT3D).
* :func:`load_tet_volume` -- the same, always converted to a :class:`TetVolume` (grids split
  5 tetrahedra per cell, :func:`..tetrahedralize.grid_to_tets`).
* :func:`save_volume` -- ``.off`` (HAPT), ``.npz``, ``.vtu`` / ``.vtk`` (unstructured tetrahedra).

Formats: HAPT ``.off``; legacy VTK ``.vtk`` (UNSTRUCTURED_GRID, STRUCTURED_POINTS,
STRUCTURED_GRID, RECTILINEAR_GRID); XML ``.vtu`` / ``.vti`` / ``.vts`` / ``.vtr``; PLOT3D xyz + q;
NRRD ``.nrrd`` / ``.nhdr``; raw (caller gives dims, dtype, endianness, spacing); ``.npz`` as
written by :func:`save_volume`. All parsed here (meshio only writes): every count a header
declares is checked against the bytes the file can hold and against the memory available before
anything is allocated; what is valid, refused or warned about: ``docs/volume_readers.md``.
Time series from numbered files: :mod:`.sequence`.

Options (keyword arguments, all optional): ``field`` (array name or index; PLOT3D: 0-4 or
density, momentum-x/y/z, energy), ``q`` (PLOT3D q file), ``grid`` (PLOT3D grid index),
``dims``, ``dtype``, ``endian``, ``spacing``, ``origin``, ``header_bytes`` (raw),
``mask_nonfinite`` (replace NaN/Inf scalars by the minimum instead of failing), ``name``,
``format`` (force one of :data:`FORMATS`).
Every failure is a :class:`VolumeError` whose message starts with the file name.
"""
from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from ..model import CurvilinearVolume, RegularVolume, TetVolume, VolumeError
from ._common import fail, read_head

FORMATS = ("off", "vtk", "vtu", "xml", "nrrd", "raw", "plot3d", "npz")
_EXT = {
    ".off": "off", ".vtk": "vtk", ".vtu": "vtu", ".vti": "xml", ".vts": "xml", ".vtr": "xml",
    ".nrrd": "nrrd", ".nhdr": "nrrd", ".raw": "raw", ".npz": "npz", ".xyz": "plot3d",
    ".p3d": "plot3d", ".x": "plot3d", ".g": "plot3d", ".grd": "plot3d",
}


def detect_format(path, **options) -> str:
    """The reader to use for ``path``: ``options['format']``, the extension, then the content."""
    path = Path(path)
    fmt = options.get("format")
    if fmt:
        if fmt not in FORMATS:
            raise fail(path, f"unknown format {fmt!r} (one of {', '.join(FORMATS)})")
        return fmt
    ext = path.suffix.lower()
    if ext in _EXT:
        return _EXT[ext]
    if options.get("dims") is not None:
        return "raw"
    if options.get("q") is not None or "xyz" in path.name.lower():
        return "plot3d"
    head = read_head(path, 512)
    h = head.lstrip()
    if h.lower().startswith(b"# vtk datafile"):
        return "vtk"
    if h.startswith(b"<?xml") or h.startswith(b"<VTKFile"):
        return "xml" if b'type="UnstructuredGrid"' not in head else "vtu"
    if h.startswith(b"NRRD000"):
        return "nrrd"
    if head.startswith(b"PK"):
        return "npz"
    first = h.split(b"\n", 1)[0].split()
    if len(first) == 2 and all(w.isdigit() for w in first):
        return "off"
    if b"\0" in head:
        return "plot3d"
    raise fail(path, "unknown volume format (give a known extension or format=...)")


#: The keyword options :func:`load_volume` understands (``q_path`` is an alias of ``q``).
OPTIONS = ("field", "q", "grid", "dims", "dtype", "endian", "spacing", "origin", "header_bytes",
           "mask_nonfinite", "name", "format")


def load_volume(path, **options):
    """Load ``path`` with the reader its extension/content calls for (see the module docstring)."""
    path = Path(path)
    if "q_path" in options:
        q = options.pop("q_path")
        options.setdefault("q", q)
    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        raise fail(path, f"unknown load option(s) {unknown} (known: {', '.join(OPTIONS)})")
    fmt = detect_format(path, **options)
    field = options.get("field")
    mask = bool(options.get("mask_nonfinite", False))
    name = options.get("name")
    if fmt == "off":
        from .off import read_off

        return read_off(path, mask_nonfinite=mask, name=name)
    if fmt == "vtk":
        from .structured import STRUCTURED_KINDS, legacy_dataset_kind, read_legacy_structured

        kind = legacy_dataset_kind(path)
        if kind in STRUCTURED_KINDS:
            return read_legacy_structured(path, field=field, mask_nonfinite=mask, name=name)
        if kind != "UNSTRUCTURED_GRID":
            raise fail(path, f"legacy VTK dataset {kind} is not a volume (UNSTRUCTURED_GRID, STRUCTURED_POINTS, STRUCTURED_GRID or RECTILINEAR_GRID)")
        from .vtk import read_unstructured

        return read_unstructured(path, field=field, mask_nonfinite=mask, name=name, file_format="vtk")
    if fmt == "vtu":
        from .vtk import read_unstructured

        return read_unstructured(path, field=field, mask_nonfinite=mask, name=name, file_format="vtu")
    if fmt == "xml":
        from .vti import read_xml_structured

        return read_xml_structured(path, field=field, mask_nonfinite=mask, name=name)
    if fmt == "nrrd":
        from .nrrd import read_nrrd

        return read_nrrd(path, mask_nonfinite=mask, name=name)
    if fmt == "raw":
        from .raw import read_raw

        raw_opts = {k: options[k] for k in ("dtype", "endian", "spacing", "origin", "header_bytes") if options.get(k) is not None}
        return read_raw(path, dims=options.get("dims"), mask_nonfinite=mask, name=name, **raw_opts)
    if fmt == "plot3d":
        from .plot3d import read_plot3d

        return read_plot3d(path, options.get("q"), field=field, grid=options.get("grid"),
                           mask_nonfinite=mask, name=name)
    return read_npz(path)


def load_tet_volume(path, **options) -> TetVolume:
    """:func:`load_volume`, converting grids to tetrahedra (5 per cell, alternating parity)."""
    vol = load_volume(path, **options)
    return as_tet_volume(vol, source=str(path))


def as_tet_volume(vol, source: str | None = None) -> TetVolume:
    if isinstance(vol, TetVolume):
        return vol
    if isinstance(vol, (RegularVolume, CurvilinearVolume)):
        try:
            return vol.to_tets()
        except VolumeError as exc:
            msg = str(exc)
            where = source or vol.source
            if where and not msg.startswith(str(where)):
                raise VolumeError(f"{where}: {msg}") from None
            raise
    raise VolumeError(f"{source or ''}: cannot convert {type(vol).__name__} to tetrahedra")


# ---------------------------------------------------------------------------- npz / save
def _check_npz_sizes(path: Path) -> None:
    """Each array's header (shape and type) against the bytes its zip member holds and the
    memory available, before numpy allocates it."""
    from numpy.lib import format as npy

    from ..memory import check_memory, format_bytes

    total = 0
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            if not info.filename.endswith(".npy"):
                continue
            with zf.open(info) as fh:
                try:
                    version = npy.read_magic(fh)
                    read_header = {(1, 0): npy.read_array_header_1_0, (2, 0): npy.read_array_header_2_0}[version]
                    shape, _, dtype = read_header(fh)
                except Exception:  # numpy parses the header as a Python literal: any error means corrupt
                    raise fail(path, f"{info.filename}: corrupt .npy header (not the shape and type "
                                     "numpy writes)") from None
            need = int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
            if need > info.file_size:
                raise fail(path, f"{info.filename}: its header declares shape {shape} of {dtype} "
                                 f"({format_bytes(need)}), the archive holds {format_bytes(info.file_size)}")
            total += need
    check_memory(path, total, f"its arrays ({format_bytes(total)})")


def read_npz(path) -> TetVolume:
    """A TetVolume saved by :func:`save_volume` as ``.npz``."""
    path = Path(path)
    try:
        _check_npz_sizes(path)
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("positions", "tets", "scalars") if k not in z.files]
            if missing:
                raise fail(path, f"missing arrays {missing} (expected positions, tets, scalars)")
            pos, tets, s = z["positions"], z["tets"], z["scalars"]
            rng = tuple(float(x) for x in z["scalar_range"]) if "scalar_range" in z.files else None
            fname = str(z["field_name"]) if "field_name" in z.files else None
            nm = str(z["name"]) if "name" in z.files else path.stem
    except VolumeError:
        raise
    except FileNotFoundError:
        raise fail(path, "no such file") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError, KeyError,
            NotImplementedError, TypeError) as exc:
        raise fail(path, f"not a valid .npz volume: {str(exc) or type(exc).__name__}") from None
    if rng is not None and len(rng) != 2:
        raise fail(path, "scalar_range must have two values")
    return TetVolume.from_arrays(pos, tets, s, name=nm, source=str(path), field_name=fname or None,
                                 scalar_range=rng)


def save_volume(volume, path) -> Path:
    """Write a volume (grids are converted to tetrahedra) as ``.off``, ``.npz``, ``.vtu`` or ``.vtk``."""
    path = Path(path)
    tv = as_tet_volume(volume)
    ext = path.suffix.lower()
    if ext == ".off":
        from .off import write_off

        write_off(path, tv)
    elif ext == ".npz":
        np.savez_compressed(
            path, positions=tv.positions, tets=tv.tets, scalars=tv.scalars,
            scalar_range=np.array(tv.scalar_range, dtype=np.float64),
            field_name=np.array(tv.field_name or ""), name=np.array(tv.name),
        )
    elif ext in (".vtu", ".vtk"):
        from .vtk import write_unstructured

        write_unstructured(path, tv)
    else:
        raise fail(path, f"cannot write {ext or 'files without an extension'}: use .off, .npz, .vtu or .vtk")
    return path


__all__ = ["OPTIONS", "load_volume", "load_tet_volume", "save_volume", "detect_format", "as_tet_volume", "read_npz", "FORMATS"]
