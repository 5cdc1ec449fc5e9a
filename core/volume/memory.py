"""How much memory this process may still allocate, and the check every reader makes before it
allocates what a file's header declares (issue 17: inside Blender an allocation the machine cannot
hold brings the out-of-memory killer, which takes Blender and the user's unsaved work with it).

:func:`available_memory` is the smaller of

* what the machine can still give: Linux ``MemAvailable + SwapFree`` (``/proc/meminfo``), Windows
  the commit charge still available (``GlobalMemoryStatusEx``), elsewhere the physical memory;
* what this process's limits leave: the soft ``RLIMIT_AS`` minus the address space already mapped
  and the soft ``RLIMIT_DATA`` minus the data already mapped (POSIX, where set).

:func:`check_memory` raises :class:`VolumeError` with both numbers when an allocation would not fit.
"""
from __future__ import annotations

import os
import sys

from .errors import VolumeError

#: Peak bytes per tetrahedron of building a :class:`TetVolume` and its boundary (the index array,
#: signed volumes, longest edges, the gathered corner coordinates, the 4 sorted faces per
#: tetrahedron and their lexsort), measured on 9.1M tetrahedra: 3.2 GB.
TET_BYTES = 360


def _proc_kb(path: str, keys) -> dict:
    out = {}
    try:
        with open(path) as fh:
            for line in fh:
                k, _, v = line.partition(":")
                if k in keys:
                    out[k] = int(v.split()[0]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return out


def _machine_available() -> int | None:
    if sys.platform.startswith("linux"):
        m = _proc_kb("/proc/meminfo", ("MemAvailable", "SwapFree"))
        if "MemAvailable" in m:
            return m["MemAvailable"] + m.get("SwapFree", 0)
    if sys.platform == "win32":
        try:
            import ctypes

            class _Status(ctypes.Structure):
                _fields_ = [("dwLength", ctypes.c_ulong), ("dwMemoryLoad", ctypes.c_ulong),
                            ("ullTotalPhys", ctypes.c_ulonglong), ("ullAvailPhys", ctypes.c_ulonglong),
                            ("ullTotalPageFile", ctypes.c_ulonglong), ("ullAvailPageFile", ctypes.c_ulonglong),
                            ("ullTotalVirtual", ctypes.c_ulonglong), ("ullAvailVirtual", ctypes.c_ulonglong),
                            ("ullAvailExtendedVirtual", ctypes.c_ulonglong)]

            st = _Status()
            st.dwLength = ctypes.sizeof(_Status)
            if ctypes.windll.kernel32.GlobalMemoryStatusEx(ctypes.byref(st)):
                return int(min(st.ullAvailPageFile, st.ullAvailVirtual))
        except (AttributeError, OSError, ValueError):
            return None
        return None
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def _limits_left() -> int | None:
    try:
        import resource
    except ImportError:  # Windows
        return None
    left = None
    status = _proc_kb("/proc/self/status", ("VmSize", "VmData"))
    for limit, used_key in ((getattr(resource, "RLIMIT_AS", None), "VmSize"),
                            (getattr(resource, "RLIMIT_DATA", None), "VmData")):
        if limit is None:
            continue
        try:
            soft, _ = resource.getrlimit(limit)
        except (OSError, ValueError):
            continue
        if soft == resource.RLIM_INFINITY or soft < 0:
            continue
        room = soft - status.get(used_key, 0)
        left = room if left is None else min(left, room)
    return None if left is None else max(left, 0)


def available_memory() -> int | None:
    """Bytes this process can still allocate (see the module docstring), or None if unknown."""
    values = [v for v in (_machine_available(), _limits_left()) if v is not None]
    return min(values) if values else None


def format_bytes(n: float) -> str:
    """'11.8 GB' (powers of 1000, as file managers show sizes)."""
    n = float(n)
    for unit in ("bytes", "kB", "MB", "GB", "TB"):
        if abs(n) < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1000.0
    return f"{n:.1f} TB"


def check_memory(source, nbytes: float, what: str) -> None:
    """Raise :class:`VolumeError` (naming ``source``) if ``nbytes`` do not fit in the memory
    available: "<what> needs 11.8 GB, more than the 3.1 GB of memory available"."""
    avail = available_memory()
    if avail is not None and nbytes > avail:
        where = f"{source}: " if source else ""
        raise VolumeError(f"{where}{what} needs {format_bytes(nbytes)}, more than the "
                          f"{format_bytes(avail)} of memory available")
