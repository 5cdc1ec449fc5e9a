"""HAPT's visibility sort (thesis 3.4, Fig. 3.13: the sort decoupled from the projection).

The cells are ordered back to front by their centroid's depth, computed in float32 and sorted
by a two-pass 16-bit radix sort (:func:`depth_order`), or by MPVONC (``sort='exact'``,
:func:`core.volume.visibility.mpvonc_order`). :class:`core.render.hapt.HaptRenderer` reuses an
order while the view does not change.
"""
from __future__ import annotations

import numpy as np

from ..volume.camera import dot_rows
from .errors import HaptError

SORTS = ("centroid", "exact")


def sort_cells(volume, camera, sort: str) -> np.ndarray:
    """Back-to-front cell order of ``volume`` for ``camera`` by the visibility module's
    ``'centroid'`` or ``'exact'`` (MPVONC) order."""
    from ..volume import visibility

    if sort == "centroid":
        order = visibility.centroid_order(volume, camera)
    elif sort == "exact":
        order = visibility.mpvonc_order(volume, camera)
        if isinstance(order, tuple):
            order = order[0]
    else:
        raise HaptError(f"sort must be one of {SORTS}, got {sort!r}")
    return np.asarray(order, dtype=np.int64)


def depth_order(key: np.ndarray) -> np.ndarray:
    """Indices sorting the float32 ``key`` ascending, stable: an LSD radix sort on the key's
    bits (the IEEE trick: flip the sign bit of non-negative values, all bits of negative ones,
    and the uint32 patterns order like the floats), two stable 16-bit passes, each a numpy
    radix sort. Same result as ``np.argsort(key, kind='stable')`` (keys must not be NaN),
    2-4x faster on 187K keys."""
    key = np.ascontiguousarray(key, dtype=np.float32) + np.float32(0.0)  # -0.0 -> +0.0
    if len(key) == 0:
        return np.zeros(0, dtype=np.int32)
    raw = key.view(np.uint32)
    bits = np.where(raw >> 31 != 0, ~raw, raw | np.uint32(0x80000000))
    lo = (bits & 0xFFFF).astype(np.uint16)
    hi = (bits >> 16).astype(np.uint16)
    first = np.argsort(lo, kind="stable")
    second = np.argsort(hi[first], kind="stable")
    return first[second].astype(np.int32)


def centroid_order_fast(centroids: np.ndarray, camera) -> np.ndarray:
    """Back-to-front centroid order (thesis 3.4, Fig. 3.13: the decoupled sort): the depth of
    ``visibility.centroid_order`` (``Camera.depth``: along the view direction, or the eye
    distance in perspective), computed in float32 from the float32 centroids and sorted by
    :func:`depth_order` (farthest first, ties in index order)."""
    c = np.asarray(centroids, dtype=np.float32)
    if camera.is_perspective:
        d = c - camera.eye.astype(np.float32)
        key = -np.einsum("ij,ij->i", d, d)  # - squared eye distance
    else:
        key = dot_rows(c, -camera.view_direction)  # - depth, up to a constant (no BLAS: dot_rows)
    return depth_order(key)
