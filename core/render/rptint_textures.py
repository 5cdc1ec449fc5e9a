"""RPTINT's GPU copies of a grid's scalars (core/render/rptint.py), one at a time: the scalar
texture (one grid point a texel: the tetrahedra paths, which fetch each vertex's scalar) or the
corner texture (2 x 2 points a texel, :func:`.rptint_cast.corner_blocks`: the brick path, which
fetches a cell's 8 corners in two). Either holds one memory brick (the whole grid when it fits
the budget), allocated once at the largest brick's size and rewritten only when the brick or the
scalars change; the corner blocks of memory bricks drawn every frame are kept on the host up to
:data:`CORNER_CACHE_BYTES`."""
from __future__ import annotations

import numpy as np

from .rptint_cast import CORNER_TEXELS, corner_blocks

#: Host bytes of memory bricks' corner blocks kept between frames (a volume over the GPU budget is
#: uploaded brick by brick every frame; its corner blocks are built once up to this).
CORNER_CACHE_BYTES = 1 << 30


class GridTextures:
    """The scalar or the corner texture of a grid's memory bricks. ``allocated``: the renderer's
    dict of GPU bytes per object (``scalar_texture`` / ``corner_texture`` kept up to date)."""

    KINDS = ("scalars", "corners")

    def __init__(self, ctx, allocated: dict):
        self.ctx = ctx
        self._allocated = allocated
        self._tex = {k: None for k in self.KINDS}
        self._key = {k: None for k in self.KINDS}
        self._held = {k: None for k in self.KINDS}  # (scalar version, memory brick) in each
        self._cache: dict = {}
        self._version = 0
        #: the grid point of texel (0, 0, 0) of the texture last written
        self.origin = (0, 0, 0)

    def set_data(self, data: np.ndarray, dtype: str, bricks: list, resident: bool) -> None:
        """New scalars (nz, ny, nx) stored as moderngl ``dtype``, cut into ``bricks``: the textures
        are written when a frame asks for them."""
        self._data, self._dtype, self._bricks, self._resident = data, dtype, list(bricks), bool(resident)
        self._version += 1
        self._cache = {}

    def use(self, kind: str, brick, unit: int) -> bool:
        """Make the ``kind`` texture hold ``brick`` and bind it to texture ``unit`` (the other kind
        is released); returns whether it was written."""
        import moderngl

        other = self.KINDS[1 - self.KINDS.index(kind)]
        self.release_kind(other)
        written = self._held[kind] != (self._version, brick)
        if written:
            if kind == "scalars":
                (x0, y0, z0), (x1, y1, z1) = brick.point_lo, brick.point_hi
                block = np.ascontiguousarray(self._data[z0:z1, y0:y1, x0:x1])
                extents = [b.points for b in self._bricks]
            else:
                block = self._corner_blocks(brick)
                extents = [(max(b.points[0] - 1, 1), max(b.points[1] - 1, 1), b.points[2]) for b in self._bricks]
            size = (block.shape[2], block.shape[1], block.shape[0])
            channels = 1 if kind == "scalars" else CORNER_TEXELS
            full = tuple(int(n) for n in np.max(extents, axis=0))  # the largest brick's (ends differ)
            key = (full, self._dtype)
            if self._key[kind] != key:
                if self._tex[kind] is not None:
                    self._tex[kind].release()
                tex = self.ctx.texture3d(full, channels, dtype=self._dtype)
                tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
                self._tex[kind], self._key[kind] = tex, key
                self._allocated[f"{kind[:-1]}_texture"] = int(np.prod(full)) * channels * self._data.itemsize
            self._tex[kind].write(block.tobytes(), viewport=(0, 0, 0) + size)
            self._held[kind] = (self._version, brick)
        self.origin = brick.point_lo
        self._tex[kind].use(unit)
        return written

    def _corner_blocks(self, brick) -> np.ndarray:
        blocks = self._cache.get(brick)
        if blocks is None:
            (x0, y0, z0), (x1, y1, z1) = brick.point_lo, brick.point_hi
            blocks = corner_blocks(self._data[z0:z1, y0:y1, x0:x1])
            held = sum(b.nbytes for b in self._cache.values())
            if not self._resident and held + blocks.nbytes <= CORNER_CACHE_BYTES:
                self._cache[brick] = blocks  # drawn again next frame
        return blocks

    @property
    def held_kind(self):
        """'scalars' or 'corners': the texture that exists now; None before the first frame."""
        return next((k for k in self.KINDS if self._tex[k] is not None), None)

    def release_kind(self, kind: str) -> None:
        if self._tex[kind] is not None:
            self._tex[kind].release()
            self._allocated.pop(f"{kind[:-1]}_texture", None)
        self._tex[kind], self._key[kind], self._held[kind] = None, None, None

    def release(self) -> None:
        """Free both textures (they are written again when a frame asks)."""
        for kind in self.KINDS:
            self.release_kind(kind)
        self._cache = {}
