"""Draws a blended character: anti-aliased target, toon shading with rim light, async readback.

The renderer draws from the blender's vertex buffer ((V, 6) float32 positions and
normals) plus a static colour buffer and index buffer; it never copies vertices.
Frames are read back through two pixel buffers in turn, so reading frame N waits
only for frame N − 1, which finished long ago.
"""

from __future__ import annotations

import numpy as np

from ..errors import RenderError
from ..gl import is_software, unbind_framebuffer
from ..mesh import Mesh, linear_to_srgb
from ..shaders import load_shader
from .camera import Camera

__all__ = ["Renderer", "FrameReader", "DEFAULT_COLOR", "resolve_aa"]

DEFAULT_COLOR = (0.62, 0.78, 0.55, 1.0)  # sRGB-encoded, for meshes without vertex colours
BACKGROUND_TOP = (0.36, 0.52, 0.72)  # the studio gradient, sRGB-encoded (drawn as is)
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
    """Renders one mesh from a (V, 6) vertex buffer, anti-aliased, into a single-sample RGBA8 target.

    size        : (width, height) output pixels
    samples     : MSAA samples per pixel (clamped to what the GL allows; 0 = off)
    supersample : render at this many times the output's pixels (√f per axis) and area-filter
                  down (1 = off); 4 is an exact 2×2 box
    (both None = auto: 2× supersampling, plus MSAA 4 on a hardware GL, where it costs next
    to nothing; naming one turns the other off). Few samples on a regular grid (MSAA 4,
    4× supersampling) leave short 0|255 runs where an edge runs almost along a pixel row;
    the 2× area filter's footprint (√2 render pixels a side) never lines up with the
    render grid, so every outline pixel has partial coverage nearby.
    transparent : clear to alpha 0 (key+fill) instead of drawing the studio background;
                  the output has straight alpha with soft (partial) edges
    background  : optional (H, W, 3|4) uint8 plate (top row first) drawn instead of the
                  studio gradient on opaque frames; what a keyer's background would be
    cull        : cull back faces; None = unless the mesh is double-sided or open

    glTF vertex colours are linear light: they are sRGB-encoded once for the 8-bit output,
    and the toon bands scale them as display levels; edges are averaged in that encoded
    space, as keyers mix. The character
    is always drawn premultiplied over a transparent clear and the background is added
    in the last pass at output resolution, so an opaque frame is exactly the key+fill
    frame composited over the same background (see compose.frag).
    """

    def __init__(self, ctx, mesh: Mesh, vertex_buffer, *, size=(1280, 720), samples: int | None = None,
                 supersample: float | None = None, transparent: bool = False, background=None,
                 cull: bool | None = None, toon: bool = True):
        self.ctx = ctx
        self.size = (int(size[0]), int(size[1]))
        self.transparent = transparent
        self.samples, self.supersample = resolve_aa(ctx, samples, supersample)
        scale = float(np.sqrt(self.supersample))
        self.render_size = (max(1, int(round(self.size[0] * scale))), max(1, int(round(self.size[1] * scale))))
        self.cull = (not getattr(mesh, "double_sided", False)) if cull is None else bool(cull)
        w, h = self.size
        self._objects: list = []
        try:
            # RGBA8 throughout: half floats measured no closer to the keyed composite (both
            # within 1 LSB) and slower on llvmpipe
            self._color = ctx.renderbuffer(self.render_size, 4, samples=self.samples)
            self._depth = ctx.depth_renderbuffer(self.render_size, samples=self.samples)
            self.msaa = ctx.framebuffer(color_attachments=[self._color], depth_attachment=self._depth)
            self._resolved_tex = ctx.texture(self.render_size, 4)
            self._resolved_tex.filter = (ctx.NEAREST, ctx.NEAREST)
            self.resolved = ctx.framebuffer(color_attachments=[self._resolved_tex])
            self._out_rb = ctx.renderbuffer(self.size, 4)
            self.output = ctx.framebuffer(color_attachments=[self._out_rb])
            self._objects += [self.msaa, self.resolved, self.output, self._color, self._depth,
                              self._resolved_tex, self._out_rb]
        except Exception as exc:
            raise RenderError(f"cannot create a {self.render_size[0]}x{self.render_size[1]} framebuffer with "
                              f"{self.samples} samples: {exc}") from exc
        self.program = ctx.program(vertex_shader=load_shader("character.vert"),
                                   fragment_shader=load_shader("character.frag"))
        scale_max = max(self.render_size[0] / w, self.render_size[1] / h)
        taps = 1 if self.render_size == self.size else int(np.ceil(scale_max - 1e-9)) + (scale_max % 1 > 1e-9)
        self._plate = None
        if not transparent and background is not None:
            self._plate = self._plate_texture(background)
            self._objects.append(self._plate)
        mode = 0 if transparent else 2 if self._plate is not None else 1
        # Without anti-aliasing there is nothing to filter or un-premultiply (alpha is 0 or 1):
        # an opaque frame draws the background first and the character over it, and the
        # full-screen pass is saved (10 ms a 720p frame on llvmpipe). With MSAA alone the pass
        # stays: resolving samples that hold the background rounds differently from the key
        # (2 LSB off the keyed composite, measured, where composing keeps it within 1).
        self._compose_last = self.render_size != self.size or self.samples > 0
        bg_first = not transparent and not self._compose_last
        source = load_shader("compose.frag").replace(
            "#version 330\n", f"#version 330\n#define TAPS {taps}\n#define MODE {mode}\n"
                               f"#define BACKGROUND_ONLY {int(bg_first)}\n", 1)
        self.compose = ctx.program(vertex_shader=load_shader("fullscreen.vert"), fragment_shader=source)
        uniforms = {"u_frame": 0, "u_plate": 1, "u_scale": (self.render_size[0] / w, self.render_size[1] / h),
                    "u_top": BACKGROUND_TOP, "u_bottom": BACKGROUND_BOTTOM}
        for name, value in uniforms.items():
            if name in self.compose:  # the compiler drops what this variant does not use
                self.compose[name] = value
        self.compose_vao = ctx.vertex_array(self.compose, [])
        self._objects += [self.compose_vao, self.compose, self.program]
        if mesh.colors is not None:  # linear (glTF's COLOR_0) → sRGB-encoded, once
            colors = np.array(mesh.colors, np.float32)
            colors[:, :3] = linear_to_srgb(colors[:, :3])
        else:
            colors = np.tile(np.float32(DEFAULT_COLOR), (mesh.n_vertices, 1))
        self.color_buffer = ctx.buffer(colors.tobytes())
        self.index_buffer = ctx.buffer(mesh.faces.astype(np.uint32).tobytes())
        self._objects += [self.color_buffer, self.index_buffer]
        self.vao = None
        self.set_vertex_buffer(vertex_buffer)
        self.program["u_key_dir"] = tuple(_unit([0.45, 0.65, 0.62]))
        self.program["u_rim_color"] = (0.75, 0.9, 1.0)
        self.program["u_rim_strength"] = 0.45
        self.program["u_toon"] = 1.0 if toon else 0.0
        self.camera = Camera.fitting(mesh.vertices, aspect=w / h)  # the silhouette fills the frame

    def _plate_texture(self, image):
        img = np.asarray(image)
        w, h = self.size
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[:2] != (h, w) or img.shape[2] not in (3, 4):
            raise ValueError(f"background must be ({h}, {w}, 3|4) uint8, got {img.shape} {img.dtype}")
        rgba = np.full((h, w, 4), 255, np.uint8)
        rgba[..., : img.shape[2]] = img
        tex = self.ctx.texture(self.size, 4, np.ascontiguousarray(rgba[::-1]).tobytes())
        tex.filter = (self.ctx.NEAREST, self.ctx.NEAREST)
        return tex

    @property
    def aa(self) -> str:
        """What anti-aliasing this renderer does, in words ('4x MSAA', '2x supersampling', 'off')."""
        parts = []
        if self.samples:
            parts.append(f"{self.samples}x MSAA")
        if self.supersample > 1:
            parts.append(f"{self.supersample:g}x supersampling ({self.render_size[0]}x{self.render_size[1]})")
        return " + ".join(parts) or "off"

    def set_vertex_buffer(self, vertex_buffer) -> None:
        if self.vao is not None:
            self.vao.release()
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
        ctx.viewport = (0, 0, *self.render_size)
        self.msaa.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        if self._plate is not None:
            self._plate.use(1)
        if not self._compose_last and not self.transparent:
            self.compose_vao.render(ctx.TRIANGLES, vertices=3)  # the background, then the character
        ctx.enable(ctx.DEPTH_TEST | ctx.CULL_FACE if self.cull else ctx.DEPTH_TEST)
        self.program["u_view"].write(cam.view().T.tobytes())
        self.program["u_proj"].write(cam.projection(self.size[0] / self.size[1]).T.tobytes())
        self.vao.render(ctx.TRIANGLES)
        ctx.disable(ctx.DEPTH_TEST | ctx.CULL_FACE)
        if not self._compose_last:
            ctx.copy_framebuffer(self.output, self.msaa)  # the MSAA resolve (a blit) when samples > 0
            return self.output
        ctx.copy_framebuffer(self.resolved, self.msaa)
        self.output.use()
        ctx.viewport = (0, 0, *self.size)
        self._resolved_tex.use(0)
        self.compose_vao.render(ctx.TRIANGLES, vertices=3)
        return self.output

    def reader(self) -> FrameReader:
        return FrameReader(self.ctx, self.size)

    def read(self) -> np.ndarray:
        """(H, W, 4) uint8 of the last frame, top row first (synchronous; use reader() in loops)."""
        img = np.frombuffer(self.output.read(components=4, alignment=1), np.uint8)
        return np.ascontiguousarray(img.reshape(self.size[1], self.size[0], 4)[::-1])

    def release(self) -> None:
        unbind_framebuffer(self.ctx)
        for obj in (self.vao, *self._objects):
            obj.release()
        self._objects = []


def resolve_aa(ctx, samples: int | None, supersample: float | None) -> tuple[int, float]:
    """(MSAA samples, supersampling factor) for a context: the auto choice when both are
    None (see Renderer), otherwise what was asked with the other off; samples are clamped
    to GL_MAX_SAMPLES."""
    if samples is None and supersample is None:
        samples, supersample = (0, 2.0) if is_software(ctx) else (4, 2.0)
    samples = int(samples or 0)
    supersample = float(1.0 if supersample is None else supersample)
    if samples < 0:
        raise ValueError(f"MSAA samples must be 0 (off) or more, got {samples}")
    if not (np.isfinite(supersample) and 1.0 <= supersample <= 16.0):
        raise ValueError(f"supersample must be a factor from 1 (off) to 16, got {supersample:g}")
    max_samples = int(ctx.info.get("GL_MAX_SAMPLES", 4) or 0)
    return (min(samples, max_samples) if samples else 0), supersample


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)
