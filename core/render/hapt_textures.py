"""HAPT's cells as textures, for the draw without a geometry stage (thesis 3.4 "Projection";
``gpu_shaders/hapt_silhouette.vert``).

Orthographic DVR draws each sorted cell as three vertices of ``GL_TRIANGLES``: the vertex stage
reads the cell's four vertices itself, so the cells live in two textures instead of vertex
attributes (GL 4.1 has no storage buffers; ``texelFetch`` works everywhere):

* the **vertex texture**, RGBA32F, one texel per vertex (position xyz, normalised scalar w);
* the **cell texture**, RGBA32I, one texel per cell (its four vertex indices);

both :data:`TEXTURE_WIDTH` texels wide (a power of two: the shader splits a texel index with a
mask and a shift). Near-plane pieces (:mod:`core.render.near_clip`) follow the mesh's vertices
(4 each) and cells, with room grown on demand; the cell ids of a frame (pieces after the mesh's
cells) become a ``3 c + corner`` index buffer, uploaded per frame (12 bytes per cell drawn).

Resident only: :meth:`CellTextures.fits` says whether the textures and the index buffer fit the
renderer's budget and the context's texture size; a mesh that does not is drawn through the
geometry stage (``hapt_silhouette.geom``, the same triangles and fragments).
"""
from __future__ import annotations

import numpy as np

from .errors import HaptError

#: texels per texture row (1 << TEXTURE_WIDTH_LOG2)
TEXTURE_WIDTH_LOG2 = 12
TEXTURE_WIDTH = 1 << TEXTURE_WIDTH_LOG2
#: texture units of the vertex and cell textures (the TF and psi tables are on 0 and 1)
VERTEX_UNIT, CELL_UNIT = 2, 3
#: cells per draw call of a frame, and the most draw calls (:func:`draw_calls`)
CELLS_PER_DRAW, MAX_DRAWS = 12288, 16


def draw_calls(n_cells: int) -> int:
    """Draw calls for a frame of ``n_cells`` sorted cells: one per :data:`CELLS_PER_DRAW` cells
    (rounded down), 1 to :data:`MAX_DRAWS`.

    Each call draws a consecutive range of the back-to-front order and is followed by a
    ``glFlush``, so that llvmpipe rasterises the binned scene of one range on its threads while
    the main thread runs the vertex stage and bins the next (one draw: the rasteriser threads
    wait for most of the binning). The compositing order is the same, so is the image (bit for
    bit, tests/core/test_hapt.py). Measured on a quiet machine (blunt fin 187K and combustor 215K
    cells, 512^2, one process, docs/benchmarks.md "Chunked draws"): wall per frame -5..-8 % (4
    calls: -3..-5 %), CPU unchanged, nothing without the flush; on a machine whose cores are busy
    anyway, no change."""
    return int(min(MAX_DRAWS, max(1, int(n_cells) // CELLS_PER_DRAW)))


def _rows(n: int) -> int:
    return max(1, -(-int(n) // TEXTURE_WIDTH))


def texture_bytes(n_vertices: int, n_cells: int) -> int:
    """Bytes of the two textures (whole rows) and the index buffer for these counts."""
    return (_rows(n_vertices) + _rows(n_cells)) * TEXTURE_WIDTH * 16 + 12 * int(n_cells)


class CellTextures:
    """The vertex and cell textures of one volume and the per-frame corner index buffer."""

    def __init__(self, ctx, volume, scalars: np.ndarray, allocated: dict):
        self.ctx, self.volume, self.allocated = ctx, volume, allocated
        self._vertex_tex = self._cell_tex = self._corners = None
        self._vaos: dict = {}
        self._room = 0  # near-plane pieces the textures hold after the mesh
        self._scalars = np.asarray(scalars, dtype=np.float32)
        try:
            self._allocate(0)
        except BaseException:
            self.release()
            raise

    @staticmethod
    def fits(ctx, volume, budget_left: int) -> bool:
        """Whether the textures of ``volume`` (with room for 1024 near-plane pieces) fit
        ``budget_left`` bytes and the context's largest texture."""
        rows = max(_rows(volume.n_vertices + 4096), _rows(volume.n_tets + 1024))
        max_size = int(ctx.info.get("GL_MAX_TEXTURE_SIZE", 16384))
        return rows <= max_size and texture_bytes(volume.n_vertices + 4096, volume.n_tets + 1024) <= budget_left

    def _allocate(self, room: int) -> None:
        """(Re)allocate both textures with room for ``room`` pieces after the mesh and write the
        mesh's vertices and cells (the vertex arrays are rebuilt on next use)."""
        n, m = self.volume.n_vertices, self.volume.n_tets
        self.release()
        self._vertex_data = np.zeros((_rows(n + 4 * room) * TEXTURE_WIDTH, 4), dtype=np.float32)
        self._vertex_data[:n, :3] = self.volume.positions
        self._vertex_data[:n, 3] = self._scalars
        self._cell_data = np.zeros((_rows(m + room) * TEXTURE_WIDTH, 4), dtype=np.int32)
        self._cell_data[:m] = self.volume.tets
        self._vertex_tex = self._texture(self._vertex_data, "f4")
        self._cell_tex = self._texture(self._cell_data, "i4")
        self._corners = self.ctx.buffer(reserve=12 * (m + room), dynamic=True)
        self._room = room
        self.allocated["vertex_texture"] = self._vertex_data.nbytes
        self.allocated["cell_texture"] = self._cell_data.nbytes
        self.allocated["corner_index_buffer"] = 12 * (m + room)

    def _texture(self, data, dtype):
        import moderngl

        tex = self.ctx.texture((TEXTURE_WIDTH, len(data) // TEXTURE_WIDTH), 4, data=data.tobytes(), dtype=dtype)
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        tex.repeat_x = tex.repeat_y = False
        return tex

    def _write_rows(self, tex, data, first: int, end: int) -> None:
        """Texels ``first .. end`` of ``data`` into ``tex``, as the whole rows holding them."""
        r0, r1 = first // TEXTURE_WIDTH, _rows(end)
        tex.write(data[r0 * TEXTURE_WIDTH:r1 * TEXTURE_WIDTH].tobytes(), viewport=(0, r0, TEXTURE_WIDTH, r1 - r0))

    def set_scalars(self, scalars: np.ndarray) -> None:
        """New per-vertex normalised scalars (a time step): the vertex texture is rewritten."""
        n = self.volume.n_vertices
        self._scalars = np.asarray(scalars, dtype=np.float32)
        self._vertex_data[:n, 3] = self._scalars
        self._write_rows(self._vertex_tex, self._vertex_data, 0, n)

    def put_pieces(self, split, piece_vertices: np.ndarray | None, budget_left: int) -> None:
        """Write the near-plane pieces' vertices ((S, 4, 4) float32: position, scalar) after the
        mesh's and their cells after the mesh's cells (piece j = cell ``n_tets + j``)."""
        if piece_vertices is None:
            return
        count = len(piece_vertices)
        n, m = self.volume.n_vertices, self.volume.n_tets
        if count > self._room:
            grow = max(2 * count, 1024)
            extra = texture_bytes(n + 4 * grow, m + grow) - texture_bytes(n + 4 * self._room, m + self._room)
            if extra > budget_left:
                raise HaptError(
                    f"the {count} cells the near plane cuts need {extra} more bytes than the budget "
                    "leaves; move the camera's near plane (clip start) or raise budget_bytes")
            self._allocate(grow)
        self._vertex_data[n:n + 4 * count] = piece_vertices.reshape(-1, 4)
        self._cell_data[m:m + count] = (n + np.arange(4 * count, dtype=np.int32)).reshape(count, 4)
        self._write_rows(self._vertex_tex, self._vertex_data, n, n + 4 * count)
        self._write_rows(self._cell_tex, self._cell_data, m, m + count)

    def vertex_array(self, key, prog):
        """The (attribute-less) vertex array of ``prog`` over the corner index buffer."""
        if key not in self._vaos:
            self._vaos[key] = self.ctx.vertex_array(prog, [], index_buffer=self._corners, index_element_size=4)
        return self._vaos[key]

    def bind(self, prog) -> None:
        self._vertex_tex.use(VERTEX_UNIT)
        self._cell_tex.use(CELL_UNIT)
        prog["vertex_texture"].value = VERTEX_UNIT
        prog["cell_texture"].value = CELL_UNIT

    def draw(self, vao, ids: np.ndarray, calls: int | None = None) -> int:
        """Draw the cells ``ids`` (back to front; ids >= n_tets are near-plane pieces) as three
        vertices each, in ``calls`` draw calls over consecutive ranges of ``ids`` (default
        :func:`draw_calls`), each followed by a flush; returns the number of draw calls."""
        import moderngl

        from ..gpu import gl_flush

        if not len(ids):
            return 1
        corners = np.empty((len(ids), 3), dtype=np.int32)
        base = 3 * np.asarray(ids, dtype=np.int32)
        corners[:, 0] = base
        corners[:, 1] = base + 1
        corners[:, 2] = base + 2
        self._corners.orphan()
        self._corners.write(corners)
        calls = draw_calls(len(ids)) if calls is None else max(1, min(int(calls), len(ids)))
        bounds = np.linspace(0, len(ids), calls + 1).astype(np.int64)
        for first, end in zip(bounds[:-1], bounds[1:]):
            vao.render(moderngl.TRIANGLES, vertices=3 * int(end - first), first=3 * int(first))
            if calls > 1:
                gl_flush()
        return calls

    def release(self) -> None:
        """Release the textures, the index buffer and the vertex arrays (also before a
        reallocation)."""
        for vao in self._vaos.values():
            vao.release()
        self._vaos.clear()
        for obj in (self._vertex_tex, self._cell_tex, self._corners):
            if obj is not None:
                obj.release()
        self._vertex_tex = self._cell_tex = self._corners = None
