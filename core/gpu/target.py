"""Offscreen float render targets: RGBA32F colour (+ optional depth) -> float32 numpy arrays."""
from __future__ import annotations

import numpy as np

from .context import get_context


class RenderTarget:
    """An RGBA32F framebuffer of ``width`` x ``height`` (optionally more colour attachments).

    ``read(i)`` returns attachment ``i`` as float32 ``(H, W, 4)`` with row 0 the bottom row
    (OpenGL readback order, also Blender's image order).
    """

    def __init__(self, width: int, height: int, *, attachments: int = 1, depth: bool = False, ctx=None):
        self.ctx = ctx or get_context()
        self.width, self.height = int(width), int(height)
        self.textures = [self.ctx.texture((self.width, self.height), 4, dtype="f4") for _ in range(attachments)]
        self.depth = self.ctx.depth_renderbuffer((self.width, self.height)) if depth else None
        self.fbo = self.ctx.framebuffer(color_attachments=self.textures, depth_attachment=self.depth)

    def use(self):
        self.fbo.use()
        self.ctx.viewport = (0, 0, self.width, self.height)

    def clear(self, rgba=(0.0, 0.0, 0.0, 0.0)):
        self.fbo.clear(*rgba, depth=1.0)

    def read(self, attachment: int = 0) -> np.ndarray:
        data = self.fbo.read(components=4, attachment=attachment, dtype="f4")
        return np.frombuffer(data, dtype=np.float32).reshape(self.height, self.width, 4).copy()

    def release(self):
        self.fbo.release()
        for t in self.textures:
            t.release()
        if self.depth is not None:
            self.depth.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()
