"""Draws a blended character: MSAA target, toon shading with rim light, async readback.

The renderer draws from the blender's vertex buffer ((V, 6) float32 positions and
normals) plus a static colour buffer and index buffer; it never copies vertices.
Frames are read back through two pixel buffers in turn, so reading frame N waits
only for frame N − 1, which finished long ago.
"""

from __future__ import annotations

import numpy as np

from ..errors import RenderError
from ..gl import is_software, unbind_framebuffer
from ..mesh import Mesh
from ..shaders import load_shader
from .camera import Camera

__all__ = ["Renderer", "FrameReader", "DEFAULT_COLOR"]

DEFAULT_COLOR = (0.62, 0.78, 0.55, 1.0)
BACKGROUND_TOP = (0.36, 0.52, 0.72)
BACKGROUND_BOTTOM = (0.10, 0.14, 0.22)


class FrameReader:
    """Double-buffered readback of an RGBA8 framebuffer.

    ``submit(fbo, tag)`` starts reading this frame into one pixel buffer and returns
    ``(tag, rgba)`` of the frame submitted before it (or None); ``flush()`` returns
    what is still pending. rgba is (H, W, 4) uint8, rows top to bottom.
    """

    def __init__(self, ctx, size: tuple[int, int]):
        self.size = size
        self.nbytes = size[0] * size[1] * 4
        self.pbos = [ctx.buffer(reserve=self.nbytes) for _ in range(2)]
        self.pending: list[object | None] = [None, None]
        self._has = [False, False]
        self.i = 0

    def submit(self, fbo, tag: object = None):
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
        return tag, self._to_image(self.pbos[i].read())

    def flush(self) -> list:
        out = []
        for i in (self.i, self.i ^ 1):
            got = self._take(i)
            if got is not None:
                out.append(got)
        return out

    def _to_image(self, data: bytes) -> np.ndarray:
        w, h = self.size
        return np.ascontiguousarray(np.frombuffer(data, np.uint8).reshape(h, w, 4)[::-1])

    def release(self) -> None:
        for b in self.pbos:
            b.release()


class Renderer:
    """Renders one mesh from a (V, 6) vertex buffer into an MSAA framebuffer and resolves it.

    size        : (width, height) pixels
    samples     : MSAA samples (clamped to what the GL allows; 0 = off); None = auto: 4 on a
                  hardware GL, 0 on a software renderer, where 4x MSAA costs ~10 ms a 720p frame
    transparent : clear to alpha 0 (key+fill) instead of drawing the studio background
    """

    def __init__(self, ctx, mesh: Mesh, vertex_buffer, *, size=(1280, 720), samples: int | None = None,
                 transparent: bool = False, toon: bool = True):
        self.ctx = ctx
        self.size = (int(size[0]), int(size[1]))
        self.transparent = transparent
        max_samples = int(ctx.info.get("GL_MAX_SAMPLES", 4) or 0)
        if samples is None:
            samples = 0 if is_software(ctx) else 4
        self.samples = min(int(samples), max_samples) if samples else 0
        w, h = self.size
        try:
            self._color = ctx.renderbuffer(self.size, 4, samples=self.samples)
            self._depth = ctx.depth_renderbuffer(self.size, samples=self.samples)
            self.msaa = ctx.framebuffer(color_attachments=[self._color], depth_attachment=self._depth)
            self._resolved_tex = ctx.texture(self.size, 4)
            self.resolved = ctx.framebuffer(color_attachments=[self._resolved_tex])
            self._extra = []
            if transparent:  # a second pass turns the premultiplied resolve into straight alpha
                self._straight_rb = ctx.renderbuffer(self.size, 4)
                self.output = ctx.framebuffer(color_attachments=[self._straight_rb])
                self.un_program = ctx.program(vertex_shader=load_shader("background.vert"),
                                              fragment_shader=load_shader("unpremultiply.frag"))
                self.un_vao = ctx.vertex_array(self.un_program, [])
                self._extra = [self.un_vao, self.un_program, self.output, self._straight_rb]
            else:
                self.output = self.resolved
        except Exception as exc:
            raise RenderError(f"cannot create a {w}x{h} framebuffer with {self.samples} samples: {exc}") from exc
        self.program = ctx.program(vertex_shader=load_shader("character.vert"),
                                   fragment_shader=load_shader("character.frag"))
        self.bg_program = ctx.program(vertex_shader=load_shader("background.vert"),
                                      fragment_shader=load_shader("background.frag"))
        self.bg_program["u_top"] = BACKGROUND_TOP
        self.bg_program["u_bottom"] = BACKGROUND_BOTTOM
        self.bg_vao = ctx.vertex_array(self.bg_program, [])
        colors = mesh.colors if mesh.colors is not None else np.tile(np.float32(DEFAULT_COLOR), (mesh.n_vertices, 1))
        self.color_buffer = ctx.buffer(np.ascontiguousarray(colors, np.float32).tobytes())
        self.index_buffer = ctx.buffer(mesh.faces.astype(np.uint32).tobytes())
        self.set_vertex_buffer(vertex_buffer)
        self.program["u_key_dir"] = tuple(_unit([0.45, 0.65, 0.62]))
        self.program["u_rim_color"] = (0.75, 0.9, 1.0)
        self.program["u_rim_strength"] = 0.45
        self.program["u_toon"] = 1.0 if toon else 0.0
        self.camera = Camera.framing(mesh.bounds, aspect=w / h)

    def set_vertex_buffer(self, vertex_buffer) -> None:
        self.vao = self.ctx.vertex_array(
            self.program,
            [(vertex_buffer, "3f 3f", "in_pos", "in_nrm"), (self.color_buffer, "4f", "in_color")],
            index_buffer=self.index_buffer,
            index_element_size=4,
        )

    def render(self, camera: Camera | None = None):
        """Draw a frame into `self.output` (single-sample RGBA8, straight alpha) and return it."""
        cam = camera or self.camera
        ctx = self.ctx
        self.msaa.use()
        ctx.viewport = (0, 0, *self.size)
        if self.transparent:
            self.msaa.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        else:
            # (drawing it after the character on the far plane measured no faster on llvmpipe)
            self.msaa.clear(*BACKGROUND_BOTTOM, 1.0, depth=1.0)
            self.bg_vao.render(ctx.TRIANGLES, vertices=3)
        ctx.enable(ctx.DEPTH_TEST | ctx.CULL_FACE)
        self.program["u_view"].write(cam.view().T.tobytes())
        self.program["u_proj"].write(cam.projection(self.size[0] / self.size[1]).T.tobytes())
        self.vao.render(ctx.TRIANGLES)
        ctx.disable(ctx.DEPTH_TEST | ctx.CULL_FACE)
        ctx.copy_framebuffer(self.resolved, self.msaa)
        if self.transparent:
            self.output.use()
            self._resolved_tex.use(0)
            self.un_vao.render(ctx.TRIANGLES, vertices=3)
        return self.output

    def reader(self) -> FrameReader:
        return FrameReader(self.ctx, self.size)

    def read(self) -> np.ndarray:
        """(H, W, 4) uint8 of the last frame, top row first (synchronous; use reader() in loops)."""
        img = np.frombuffer(self.output.read(components=4, alignment=1), np.uint8)
        return np.ascontiguousarray(img.reshape(self.size[1], self.size[0], 4)[::-1])

    def release(self) -> None:
        unbind_framebuffer(self.ctx)
        for obj in (self.vao, self.bg_vao, self.program, self.bg_program, self.color_buffer, self.index_buffer,
                    self.msaa, self.resolved, self._color, self._depth, self._resolved_tex, *self._extra):
            obj.release()


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)
