"""Reading frames back to the host: two pixel buffers in turn, into pictures that are reused.

Reading frame N waits only for frame N − 1, which finished long ago. A picture is a fresh
(H, W, 4) uint8 array only until the outputs let go of it: `PicturePool` hands an array out
again once nothing but the pool refers to it. A frame-sized array allocated anew each frame
is mapped fresh by the OS page by page (glibc serves allocations this big with mmap and
gives them back on free): 9 ms a 720p frame on the development machine, twice a frame (the
mapped pixel buffer's bytes, then the copy that turns the rows over) — a third of a bare
720p frame there, spent on page faults. A reused array costs the copy alone (under 1 ms).
"""

from __future__ import annotations

import sys

import numpy as np

__all__ = ["FrameReader", "PicturePool", "image_from_rows"]


class PicturePool:
    """(H, W, 4) uint8 arrays, reused once nobody else holds them.

    ``take()`` returns an array no one else refers to (writable; its old contents are
    garbage), allocating one while fewer than `keep` exist and all are in use, and a
    fresh unpooled one beyond that (an output that holds many pictures, e.g. a deep
    encoder queue, costs allocations, never a picture changed under it). Outputs hold
    a picture (or a view of it: a view refers to its base) as long as they need it, so
    the reference count says when it is free: a picture handed out is never written
    again while anything can still see it."""

    def __init__(self, shape: tuple[int, ...], keep: int = 6):
        self.shape = tuple(shape)
        self.keep = int(keep)
        self.arrays: list[np.ndarray] = []
        self.allocated = 0  # arrays made (pooled or not): a measure of how well reuse works

    def take(self) -> np.ndarray:
        for i in range(len(self.arrays)):
            # referred to by the list alone (+1 for getrefcount's own argument)
            if sys.getrefcount(self.arrays[i]) == 2:
                arr = self.arrays[i]
                arr.flags.writeable = True  # the pump froze it for the outputs; they have all let go
                return arr
        arr = np.empty(self.shape, np.uint8)
        self.allocated += 1
        if len(self.arrays) < self.keep:
            self.arrays.append(arr)
        return arr


class FrameReader:
    """Double-buffered readback of an RGBA8 framebuffer.

    ``submit(fbo, tag)`` starts reading this frame into one pixel buffer and returns
    ``(tag, rgba)`` of the frame submitted before it (or None); ``flush()`` returns
    what is still pending. rgba is (H, W, 4) uint8, rows top to bottom, from a
    `PicturePool` (see the module docstring): a caller that keeps a picture keeps it
    intact; one that lets it go lets it be reused.
    top_first : the framebuffer's rows are top first already (`Renderer(top_first=True)`): the
                pixels are copied into the picture as they are, not turned over
    On a software renderer the frame is read straight into the picture when it is submitted:
    there the pixel buffer is host memory filled by the same CPU at the same moment, so it
    overlaps nothing and costs one more copy of the frame (`tag` order and the one-frame
    delay stay the same).
    """

    def __init__(self, ctx, size: tuple[int, int], top_first: bool = False):
        from ..gl import is_software

        self.size = size
        self.top_first = bool(top_first)
        self.direct = is_software(ctx)
        w, h = size
        self.nbytes = w * h * 4
        self.pbos = [] if self.direct else [ctx.buffer(reserve=self.nbytes) for _ in range(2)]
        self._read: list[np.ndarray | None] = [None, None]  # direct: the pictures read at submit
        self.pending: list[object | None] = [None, None]
        self._has = [False, False]
        self.i = 0
        self.pool = PicturePool((h, w, 4))
        self._rows = None if top_first else np.empty((h, w * 4), np.uint8)  # GL's rows, bottom first

    def submit(self, fbo, tag: object = None):
        if self.direct:
            self._read[self.i] = self._from(fbo, components=4, alignment=1)
        else:
            fbo.read_into(self.pbos[self.i], components=4, alignment=1)
        self.pending[self.i] = tag
        self._has[self.i] = True
        self.i ^= 1
        return self._take(self.i)

    def _take(self, i: int):
        if not self._has[i]:
            return None
        self._has[i] = False
        tag, self.pending[i] = self.pending[i], None
        if self.direct:
            picture, self._read[i] = self._read[i], None
        else:
            picture = self._from(self.pbos[i])
        return tag, picture

    def _from(self, source, **how) -> np.ndarray:
        """A picture from a pixel buffer, or from a framebuffer (`how`: its read_into's format)."""
        picture = self.pool.take()
        if self.top_first:
            source.read_into(picture, **how)
        else:
            source.read_into(self._rows, **how)
            np.copyto(picture.reshape(self._rows.shape), self._rows[::-1])  # turned over as whole rows
        return picture

    def flush(self) -> list:
        out = []
        for i in (self.i, self.i ^ 1):
            got = self._take(i)
            if got is not None:
                out.append(got)
        return out

    def release(self) -> None:
        for b in self.pbos:
            b.release()


def image_from_rows(data: bytes, w: int, h: int) -> np.ndarray:
    """(H, W, 4) uint8, top row first, from GL's pixel rows (bottom first), turned over as whole
    rows (numpy copies a reversed (H, W, 4) array four bytes at a time)."""
    return np.ascontiguousarray(np.frombuffer(data, np.uint8).reshape(h, w * 4)[::-1]).reshape(h, w, 4)
