"""PTINT's CPU stage between the two GPU steps (thesis 3.3, "Preparing the Arrays"): the sort by
slices and the index buffer of triangle fans, and the CPU twin of step 1 for near-plane pieces.

Per tetrahedron the fan has up to 6 indices (thick vertex first, 3-6 vertices for classes 4-1/2)
padded with primitive-restart indices to :data:`FAN_SLOTS` -- the primitive-restart equivalent of
the thesis's ``glMultiDrawElements`` with its indices and count arrays. The fans are built for
all cells at once from the packed TTT codes of step 1 (:mod:`core.render.classification`) by one
gather per index through :data:`CODE_TABLE`.
"""
from __future__ import annotations

import numpy as np

from .classification import classify, fan_triangles, packed_table, thick_vertex
from .errors import PtintError
from .near_clip import expanded_order

#: Texels per row of the Tetrahedra / Vertices textures and of the step-1 targets.
TEXTURE_WIDTH = 2048
#: Indices per tetrahedron in the fan index buffer (at most 6 fan vertices + a restart).
FAN_SLOTS = 7
RESTART = 0xFFFFFFFF
DEFAULT_SLICES = 256
#: Added to the TTT code of a thick vertex stored at its lone vertex as the segment's back end.
LONE_BACK = 4096
#: Vertices per near-plane piece in the vertex buffers: its 4 thin vertices and its thick vertex.
PIECE_VERTICES = 5


def _fan_template() -> np.ndarray:
    """(5, FAN_SLOTS) int64 per class: the triangle fan as positions in the TTT permutation
    (0-3), 4 = the thick vertex, -1 = primitive restart; derived from
    :func:`core.render.classification.fan_triangles` (consecutive triangles share the edge from
    the thick vertex, so they form one fan)."""
    out = np.full((5, FAN_SLOTS), -1, dtype=np.int64)
    for cls in range(1, 5):
        tris = fan_triangles(cls, (0, 1, 2, 3))
        fan = [4, tris[0][1], tris[0][2]]
        for a, b, c in tris[1:]:
            assert a == 4 and b == fan[-1], (cls, tris)
            fan.append(c)
        out[cls, :len(fan)] = fan
    return out


FAN_TEMPLATE = _fan_template()


def _code_table() -> np.ndarray:
    """(4096, FAN_SLOTS) int64: for every packed TTT code (``class | perm << 4 ..``) its fan as
    columns of the extended cell table of :func:`extended_cells` (0-3 the tetrahedron's
    vertices, 4 its thick vertex, 5 a primitive restart)."""
    codes = np.arange(4096)
    cls = codes & 15
    perm = np.stack([(codes >> (4 + 2 * k)) & 3 for k in range(4)], axis=1)
    tmpl = FAN_TEMPLATE[np.where(cls <= 4, cls, 0)]
    local = np.take_along_axis(perm, np.clip(tmpl, 0, 3), axis=1)
    return np.where(tmpl == 4, 4, np.where(tmpl < 0, 5, local))


CODE_TABLE = _code_table()


def extended_cells(tets: np.ndarray, n_vertices: int) -> np.ndarray:
    """(M, 6) uint32 per tetrahedron: its 4 mesh vertex ids, its thick vertex id
    ``n_vertices + t`` and the restart index -- the rows the fan indices are gathered from."""
    m = len(tets)
    ext = np.empty((m, 6), dtype=np.uint32)
    ext[:, :4] = tets
    ext[:, 4] = n_vertices + np.arange(m, dtype=np.uint32)
    ext[:, 5] = RESTART
    return ext


def grid(n: int, width: int = TEXTURE_WIDTH) -> tuple[int, int]:
    """(width, rows) of a texture holding ``n`` texels, ``width`` per row."""
    w = max(1, min(width, n))
    return w, max(1, -(-n // w))


def padded(a: np.ndarray, rows: int, width: int) -> np.ndarray:
    """``a`` padded with zero rows to ``rows * width`` texels (a texture's upload)."""
    out = np.zeros((rows * width,) + a.shape[1:], dtype=a.dtype)
    out[:len(a)] = a
    return out


def fan_indices(codes: np.ndarray, cells: np.ndarray, tets: np.ndarray, n_vertices: int,
                extended: np.ndarray | None = None) -> np.ndarray:
    """uint32 index buffer (len(cells) * FAN_SLOTS) of the triangle fans of ``cells`` (in draw
    order) from their packed TTT codes (``class | perm0 << 4 | ...``): thin vertices are mesh
    vertex ids ``tets[cell, perm[k]]``, the thick vertex of cell ``t`` is vertex
    ``n_vertices + t``, unused slots are primitive restarts. One gather per index
    (``extended``: :func:`extended_cells`, cached by the renderer)."""
    ext = extended_cells(tets, n_vertices) if extended is None else extended
    cells = np.asarray(cells, dtype=np.int64)
    flat = CODE_TABLE[np.asarray(codes, dtype=np.int64)] + (cells * 6)[:, None]
    return ext.reshape(-1)[flat.reshape(-1)]


def slices_order(depth: np.ndarray, slices: int = DEFAULT_SLICES) -> np.ndarray:
    """The thesis's sorting by slices (3.3 "Preparing the Arrays"): the depth range is cut into
    ``slices`` equal intervals, ordered far to near; inside an interval the tetrahedra keep their
    index order (bucket sort: a stable radix sort of 16-bit keys, O(M))."""
    if not 1 <= int(slices) <= 32767:
        raise PtintError(f"slices must be in 1..32767, got {slices}")
    d = np.asarray(depth, dtype=np.float64)
    lo, hi = float(d.min()), float(d.max())
    span = hi - lo if hi > lo else 1.0
    key = np.minimum(((hi - d) / span * slices).astype(np.int64), slices - 1).astype(np.int16)
    return np.argsort(key, kind="stable")


def piece_vertices(split, camera, volume, scalars, gradients, base: int):
    """Step 1 for the near-plane pieces of ``split``, on the CPU (float64, the same
    classification and thick vertex as ``ptint_step1.frag``). Returns ``(verts, fans)``: verts
    (2 or, with ``gradients`` (N, 3), 4, S, PIECE_VERTICES, 4) float32 -- position, segment and
    the front / back gradients of each piece's 4 thin vertices and its thick vertex, to be
    written at vertex ``base`` of the step-2 vertex buffers -- and the pieces' fans,
    (S, FAN_SLOTS) uint32 indices into those buffers."""
    n = len(split.parent)
    tets = volume.tets
    world = split.piece_positions(volume.positions, tets)  # float32: bit-identical corners
    s = split.interpolate(scalars, tets)
    flat = world.reshape(-1, 3).astype(np.float64)
    ndc, w = camera.project(flat)
    ndc, w = ndc[:, :2].reshape(n, 4, 2), w.reshape(n, 4)
    view = camera.to_view(flat).reshape(n, 4, 3)
    half = (camera.width / 2.0, camera.height / 2.0)
    extra = world.astype(np.float64)
    g = None
    if gradients is not None:
        g = split.interpolate(gradients, tets)
        extra = np.concatenate([extra, g], axis=2)
    idx, cls, perm = classify(ndc, half_viewport=half)
    t = thick_vertex(view, w, ndc, s, half_viewport=half, extra=extra)
    lone = perm[:, 0]
    lone_back = t["lone_is_back"] & (cls != 2) & (cls > 0)
    code = packed_table()[idx].astype(np.int64) + LONE_BACK * lone_back
    verts = np.zeros((2 if g is None else 4, n, PIECE_VERTICES, 4), dtype=np.float32)
    verts[0, :, :4, :3] = world
    verts[0, :, 4, :3] = np.where((cls == 2)[:, None], t["extra_front"][:, :3], world[np.arange(n), lone])
    verts[0, :, 4, 3] = code
    verts[1, :, :4, 0] = verts[1, :, :4, 1] = s
    verts[1, :, 4, :3] = np.stack([t["scalar_front"], t["scalar_back"], t["thickness"]], axis=1)
    if g is not None:
        verts[2, :, :4, :3] = verts[3, :, :4, :3] = g
        verts[2, :, 4, :3] = t["extra_front"][:, 3:]
        verts[3, :, 4, :3] = t["extra_back"][:, 3:]
    ext = np.empty((n, 6), dtype=np.uint32)
    ext[:, :5] = base + PIECE_VERTICES * np.arange(n, dtype=np.uint32)[:, None] + np.arange(5, dtype=np.uint32)
    ext[:, 5] = RESTART
    fans = fan_indices(code & (LONE_BACK - 1), np.arange(n), None, None, ext).reshape(n, FAN_SLOTS)
    return verts, fans


def cell_order(sort, depth: np.ndarray, slices: int, volume, camera) -> np.ndarray:
    """Back-to-front order of the cells for step 2: ``'centroid'`` (a full stable sort of the
    step-1 centroid ``depth``), ``'slices'`` (:func:`slices_order`), ``'exact'`` (MPVONC,
    :func:`core.volume.visibility.mpvonc_order`) or a precomputed order (validated)."""
    if isinstance(sort, str):
        if sort == "centroid":
            return np.argsort(-depth, kind="stable")
        if sort == "slices":
            return slices_order(depth, slices)
        from ..volume.visibility import mpvonc_order  # the exact order (Williams 1992), for comparisons

        order = mpvonc_order(volume, camera)
        return np.asarray(order[0] if isinstance(order, tuple) else order, dtype=np.int64)
    order = np.asarray(sort, dtype=np.int64)
    if order.ndim != 1 or (len(order) and (order.min() < 0 or order.max() >= volume.n_tets)):
        raise PtintError(f"sort order must be tetrahedron indices in 0..{volume.n_tets - 1}")
    return order


def fan_index_buffer(order, codes, visible, split, tets, n_vertices: int, extended, piece_fans):
    """``(cells, indices)``: the cells drawn, in draw order, and their uint32 fan index buffer.
    ``order``: the back-to-front cell order; ``codes``: every cell's step-1 code (float, with
    :data:`LONE_BACK`); ``visible``: the early discard's verdict in draw order (None: all).
    Cells whose projection is degenerate (class 0) are left out. With a near-plane ``split``
    the cells it cuts are drawn as their pieces (whatever step 1 made of them), whose fans
    ``piece_fans()`` returns (:func:`piece_vertices`); piece ids follow the mesh's cells."""
    code_sorted = codes[order].astype(np.int64)
    keep = (code_sorted & 15) > 0
    if split is not None:
        keep |= split.cut[order]
    if visible is not None:
        keep &= visible
    cells = order[keep]
    if split is None:
        return cells, fan_indices(code_sorted[keep] & (LONE_BACK - 1), cells, tets, n_vertices, extended)
    m = len(tets)
    ids = expanded_order(cells, split)
    whole = ids < m
    rows = np.empty((len(ids), FAN_SLOTS), dtype=np.uint32)
    rows[whole] = fan_indices(codes[ids[whole]].astype(np.int64) & (LONE_BACK - 1), ids[whole],
                              tets, n_vertices, extended).reshape(-1, FAN_SLOTS)
    if not whole.all():
        rows[~whole] = piece_fans()[ids[~whole] - m]
    return ids, rows.reshape(-1)
