"""HAPT's geometry upload (thesis 3.4: one point primitive per sorted tetrahedron).

:class:`CellRecords` owns the GPU buffers that feed HAPT's vertex stage and submits the sorted
cells to a program:

* ``fetch='attributes'``: a cell's record is its four vertices (position xyz, normalised scalar
  w) as four vec4 attributes, 64 bytes; ``fetch='ssbo'``: the vertices live in a storage buffer
  and a cell's record is an ivec4 of vertex indices, 16 bytes.
* **Resident** (the mesh fits the budget): the records are uploaded once (again only when the
  scalars change) and a frame uploads only the visibility order, a 4-byte index buffer drawn
  with ``glDrawElements(GL_POINTS)``. **Streamed** (over the budget, or a fixed chunk asked for):
  the sorted records go through ONE fixed-size buffer, orphaned and refilled per chunk, so GPU
  memory does not grow with the mesh.
* Near-plane pieces (:mod:`core.render.near_clip`): their records follow the mesh's cells
  (resident) or are gathered in their cell's place (streamed); the buffers grow on demand
  within the budget.

The byte counts of every allocation go into the ``allocated`` dictionary shared with the
renderer (:attr:`core.render.hapt.HaptRenderer.gpu_bytes`).
"""
from __future__ import annotations

import numpy as np

from .errors import HaptError

#: bytes of one cell record per fetch path
RECORD_BYTES = {"attributes": 64, "ssbo": 16}


class CellRecords:
    """The cell records of one volume on the GPU, resident or streamed (module docstring)."""

    def __init__(self, ctx, volume, fetch: str, budget_bytes: int, reserved_bytes: int,
                 allocated: dict, *, chunk_cells: int | None = None, resident: bool | None = None):
        self.ctx, self.volume, self.fetch = ctx, volume, fetch
        self.budget_bytes = int(budget_bytes)
        self.allocated = allocated
        self._vaos: dict = {}
        self._stream = self._index = self._vertex_ssbo = self._cells_buffer = None
        self._piece_room = 0  # piece records the resident buffers hold beyond the mesh's cells
        self._vertex_room = 0  # 'ssbo': pieces whose vertices fit after the mesh's
        try:
            self._setup(reserved_bytes, chunk_cells, resident)
        except BaseException:
            self.release()
            raise

    def _setup(self, reserved_bytes, chunk_cells, resident):
        self.set_scalars(self.volume.normalized_scalars)
        per_cell = RECORD_BYTES[self.fetch]
        resident_vertices = self.allocated.get("vertex_ssbo", 0)
        room = self.budget_bytes - resident_vertices - int(reserved_bytes)
        if room < per_cell * 1024:
            raise HaptError(
                f"budget of {self.budget_bytes} bytes leaves no room to stream cells "
                f"({resident_vertices} bytes of resident vertices)"
            )
        m = self.volume.n_tets
        fits = m * (per_cell + 4) <= room
        if resident is None:
            resident = fits and chunk_cells is None
        elif resident and not fits:
            raise HaptError(f"a resident mesh needs {m * (per_cell + 4)} bytes, the budget leaves {room}")
        self.resident = bool(resident)
        self.per_cell_bytes = per_cell
        if self.resident:
            self.chunk_cells = m
            self._allocate_resident(0)
        else:
            self.chunk_cells = int(min(m, room // per_cell))
            if chunk_cells is not None:  # a smaller fixed chunk (tests of the streaming path)
                self.chunk_cells = max(1, min(self.chunk_cells, int(chunk_cells)))
            self._stream = self.ctx.buffer(reserve=self.chunk_cells * per_cell, dynamic=True)
            self.allocated["stream_buffer"] = self.chunk_cells * per_cell

    # ------------------------------------------------------------------ buffers
    def _allocate_resident(self, piece_room: int) -> None:
        """(Re)allocate the resident cell records and index buffer with room for ``piece_room``
        near-plane pieces after the mesh's cells; the vertex arrays are rebuilt on next use."""
        m = self.volume.n_tets
        self._release_vaos()
        for old in (self._cells_buffer, self._index):
            if old is not None:
                old.release()
        cells = m + piece_room
        self._cells_buffer = self.ctx.buffer(reserve=cells * self.per_cell_bytes)
        self._cells_buffer.write(self._cells.tobytes())
        self._index = self.ctx.buffer(reserve=cells * 4, dynamic=True)
        self.allocated["cell_buffer"] = cells * self.per_cell_bytes
        self.allocated["index_buffer"] = cells * 4
        self._stream = self._cells_buffer
        self._piece_room = piece_room

    def _allocate_vertices(self, piece_room: int) -> None:
        """The 'ssbo' vertex buffer with room for 4 vertices per near-plane piece."""
        n = self.volume.n_vertices
        if self._vertex_ssbo is not None:
            self._vertex_ssbo.release()
        self._vertex_ssbo = self.ctx.buffer(reserve=(n + 4 * piece_room) * 16)
        self._vertex_ssbo.write(self._verts.tobytes())
        self.allocated["vertex_ssbo"] = (n + 4 * piece_room) * 16
        self._vertex_room = piece_room

    def _room_for_pieces(self, count: int) -> None:
        """Grow the resident buffers (and the 'ssbo' vertices) to hold ``count`` pieces."""
        grow = max(2 * count, 1024)
        extra = 0
        if self.resident and count > self._piece_room:
            extra += (grow - self._piece_room) * (self.per_cell_bytes + 4)
        if self.fetch == "ssbo" and count > self._vertex_room:
            extra += (grow - self._vertex_room) * 64
        if not extra:
            return
        if sum(self.allocated.values()) + extra > self.budget_bytes:
            raise HaptError(
                f"the {count} cells the near plane cuts need {extra} more bytes than the budget "
                f"of {self.budget_bytes} leaves; move the camera's near plane (clip start) or "
                "raise budget_bytes")
        if self.resident and count > self._piece_room:
            self._allocate_resident(grow)
        if self.fetch == "ssbo" and count > self._vertex_room:
            self._allocate_vertices(grow)

    # ------------------------------------------------------------------ data
    @property
    def scalars(self) -> np.ndarray:
        """The per-vertex normalised scalars of the records (float32)."""
        return self._scalars

    def set_scalars(self, normalized_scalars: np.ndarray) -> None:
        """Replace the per-vertex normalised scalars (one frame of a time series)."""
        s = np.asarray(normalized_scalars, dtype=np.float32)
        if s.shape != (self.volume.n_vertices,):
            raise HaptError(f"expected {self.volume.n_vertices} scalars, got {s.shape}")
        verts = np.empty((self.volume.n_vertices, 4), dtype=np.float32)
        verts[:, :3] = self.volume.positions
        verts[:, 3] = s
        self._scalars = s
        self._verts = verts
        if self.fetch == "attributes":
            self._cells = verts[self.volume.tets]  # (M, 4, 4): the per-cell records
            if self._cells_buffer is not None:
                self._cells_buffer.write(self._cells.tobytes())
        else:
            self._cells = np.ascontiguousarray(self.volume.tets, dtype=np.int32)
            if self._vertex_ssbo is None:
                self._allocate_vertices(0)
            else:
                self._vertex_ssbo.write(verts.tobytes())
        #: each cell's scalar interval (the early discard's input)
        self.smin = self._scalars[self.volume.tets].min(axis=1)
        self.smax = self._scalars[self.volume.tets].max(axis=1)

    def piece_vertices(self, split):
        """(S, 4, 4) float32: the four vertices (position, normalised scalar) of each near-plane
        piece of ``split``; None when it cuts no cell."""
        if split is None or not len(split.parent):
            return None
        verts = np.empty((len(split.parent), 4, 4), dtype=np.float32)
        verts[..., :3] = split.piece_positions(self.volume.positions, self.volume.tets)
        verts[..., 3] = split.interpolate(self._scalars, self.volume.tets)
        return verts

    def upload_pieces(self, split):
        """The records of all near-plane pieces of ``split`` (None when it cuts no cell): (S, 4, 4)
        float32 vertices ('attributes'), or, for 'ssbo', (S, 4) int32 indices of their vertices,
        which are written to the vertex buffer after the mesh's. Resident: written after the
        mesh's records too."""
        verts = self.piece_vertices(split)
        if verts is None:
            return None
        n = len(verts)
        self._room_for_pieces(n)
        if self.fetch == "attributes":
            records = verts
        else:
            self._vertex_ssbo.write(verts.tobytes(), offset=self.volume.n_vertices * 16)
            records = (self.volume.n_vertices + np.arange(4 * n, dtype=np.int32)).reshape(n, 4)
        if self.resident:
            self._cells_buffer.write(records.tobytes(), offset=self.volume.n_tets * self.per_cell_bytes)
        return records

    # ------------------------------------------------------------------ drawing
    def vertex_array(self, key, prog):
        """The vertex array of program ``prog`` (cached under ``key``) over the current cell
        buffer (made on first use and again after the resident buffers grow)."""
        if key not in self._vaos:
            idx = dict(index_buffer=self._index, index_element_size=4) if self.resident else {}
            if self.fetch == "attributes":
                self._vaos[key] = self.ctx.vertex_array(
                    prog, [(self._stream, "4f 4f 4f 4f", "in_v0", "in_v1", "in_v2", "in_v3")], **idx)
            else:
                self._vaos[key] = self.ctx.vertex_array(prog, [(self._stream, "4i", "in_index")], **idx)
        return self._vaos[key]

    def bind(self) -> None:
        """Bind what the vertex stage reads besides the vertex array ('ssbo': the vertices)."""
        if self.fetch == "ssbo":
            self._vertex_ssbo.bind_to_storage_buffer(0)

    def _gather(self, part, records):
        """The records of cells and pieces ``part`` (piece ids follow the mesh's), in draw order."""
        if records is None:
            return self._cells[part]
        m = self.volume.n_tets
        out = np.empty((len(part),) + self._cells.shape[1:], dtype=self._cells.dtype)
        whole = part < m
        out[whole] = self._cells[part[whole]]
        out[~whole] = records[part[~whole] - m]
        return out

    def draw(self, vao, ids: np.ndarray, records=None) -> int:
        """Draw the cells ``ids`` (back to front; ids >= n_tets are pieces of ``records``) as
        points through ``vao``; returns the number of draw calls (chunks)."""
        import moderngl

        if self.resident:
            if len(ids):
                self._index.orphan()
                self._index.write(np.ascontiguousarray(ids, dtype=np.int32))
                vao.render(moderngl.POINTS, vertices=len(ids))
            return 1
        chunks = 0
        for a in range(0, len(ids), self.chunk_cells):
            part = ids[a:a + self.chunk_cells]
            self._stream.orphan()
            self._stream.write(np.ascontiguousarray(self._gather(part, records)))
            vao.render(moderngl.POINTS, vertices=len(part))
            chunks += 1
        return chunks

    def _release_vaos(self) -> None:
        for vao in self._vaos.values():
            vao.release()
        self._vaos.clear()

    def release(self) -> None:
        self._release_vaos()
        for obj in {id(o): o for o in (self._stream, self._index, self._vertex_ssbo,
                                        self._cells_buffer) if o is not None}.values():
            obj.release()
        self._stream = self._index = self._vertex_ssbo = self._cells_buffer = None
