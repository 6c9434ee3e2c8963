"""Draws a blended character: anti-aliased target, toon shading with rim light, async readback.

The renderer draws from the blender's vertex buffer ((V, 6) float32 positions and
normals) plus a static colour buffer and index buffer (the mesh's triangles in patches,
`order.drawn_faces`); it never copies vertices.
Frames are read back through two pixel buffers in turn (`readback.FrameReader`).
"""

from __future__ import annotations

import numpy as np

from ..errors import RenderError
from ..gl import is_software, unbind_framebuffer
from ..mesh import Mesh, linear_to_srgb
from ..shaders import load_shader
from .camera import Camera
from .order import drawn_faces
from .readback import FrameReader, image_from_rows

__all__ = ["Renderer", "FrameReader", "DEFAULT_COLOR", "resolve_aa", "auto_aa"]

DEFAULT_COLOR = (0.62, 0.78, 0.55, 1.0)  # sRGB-encoded, for meshes without vertex colours
BACKGROUND_TOP = (0.36, 0.52, 0.72)  # the studio gradient, sRGB-encoded (drawn as is)
BACKGROUND_BOTTOM = (0.10, 0.14, 0.22)
KEY_DIR = (0.45, 0.65, 0.62)  # towards the key light, view space (normalised where used)
RIM_COLOR = (0.75, 0.9, 1.0)
RIM_STRENGTH = 0.45


class Renderer:
    """Renders one mesh from a (V, 6) vertex buffer, anti-aliased, into a single-sample RGBA8 target.

    size        : (width, height) output pixels
    samples     : MSAA samples per pixel (clamped to what the GL allows; 0 = off)
    supersample : render at this many times the output's pixels (√f per axis) and area-filter
                  down (1 = off); 4 is an exact 2×2 box
    (both None = auto, per renderer (`auto_aa`); naming one turns the other off). Few
    samples on a regular grid (MSAA 4, 4× supersampling) leave short 0|255 runs where an
    edge runs almost along a pixel row; the 2× area filter's footprint (√2 render pixels a
    side) never lines up with the render grid, so every outline pixel has partial coverage
    nearby.
    transparent : clear to alpha 0 (key+fill) instead of drawing the studio background;
                  the output has straight alpha with soft (partial) edges
    background  : optional (H, W, 3|4) uint8 plate (top row first) drawn instead of the
                  studio gradient on opaque frames; what a keyer's background would be
    cull        : cull back faces; None = unless the mesh is double-sided or open
    top_first   : the framebuffer holds the picture's top row first (the projection flips y), so
                  a read-back is the picture as it is, with no copy to turn it over; for frames
                  that are read back, not shown (a window shows GL's bottom row first)

    glTF vertex colours are linear light: they are sRGB-encoded once for the 8-bit output,
    and the toon bands scale them as display levels; edges are averaged in that encoded
    space, as keyers mix. With anti-aliasing the character is drawn premultiplied over a
    transparent clear and the background is added in the last pass at output resolution, so
    an opaque frame is exactly the key+fill frame composited over the same background (see
    compose.frag). Without, nothing needs filtering (alpha is 0 or 1): the character is drawn
    straight into the output, over a copy of the background drawn once — one pass, no more.
    """

    def __init__(self, ctx, mesh: Mesh, vertex_buffer, *, size=(1280, 720), samples: int | None = None,
                 supersample: float | None = None, transparent: bool = False, background=None,
                 cull: bool | None = None, toon: bool = True, top_first: bool = False):
        self.ctx = ctx
        self.size = (int(size[0]), int(size[1]))
        self.transparent = transparent
        self.top_first = bool(top_first)
        self.samples, self.supersample = resolve_aa(ctx, samples, supersample)
        scale = float(np.sqrt(self.supersample))
        self.render_size = (max(1, int(round(self.size[0] * scale))), max(1, int(round(self.size[1] * scale))))
        self.cull = (not getattr(mesh, "double_sided", False)) if cull is None else bool(cull)
        # nothing to filter: the character goes straight into the output (see the class docstring)
        self.direct = self.render_size == self.size and self.samples == 0
        self._objects: list = []
        self._plate = None
        if not transparent and background is not None:
            self._plate = self._plate_texture(background)
            self._objects.append(self._plate)
        mode = 0 if transparent else 2 if self._plate is not None else 1
        try:
            self._make_targets()
        except Exception as exc:
            raise RenderError(f"cannot create a {self.render_size[0]}x{self.render_size[1]} framebuffer with "
                              f"{self.samples} samples: {exc}") from exc
        w, h = self.size
        scale_max = max(self.render_size[0] / w, self.render_size[1] / h)
        taps = 1 if self.render_size == self.size else int(np.ceil(scale_max - 1e-9)) + (scale_max % 1 > 1e-9)
        self.compose, self.compose_vao = self._compose_program(taps, mode, background_only=self.direct)
        self._background = None
        if self.direct and not transparent:
            # the background once, at output size; each frame starts from a copy of it. A copy is a
            # memory copy on the thread that draws (0.4 ms of that thread a 720p frame on llvmpipe);
            # a full-screen pass after the character, depth-tested on the far plane, saves that but
            # costs the rasteriser's threads 0.9 ms: no faster on two cores, more CPU time
            rb = ctx.renderbuffer(self.size, 4)
            self._background = ctx.framebuffer(color_attachments=[rb])
            self._objects += [self._background, rb]
            self._background.use()
            ctx.viewport = (0, 0, *self.size)
            if self._plate is not None:
                self._plate.use(1)
            self.compose_vao.render(ctx.TRIANGLES, vertices=3)
        if mesh.colors is not None:  # linear (glTF's COLOR_0) → sRGB-encoded, once
            colors = np.array(mesh.colors, np.float32)
            colors[:, :3] = linear_to_srgb(colors[:, :3])
        else:
            colors = np.tile(np.float32(DEFAULT_COLOR), (mesh.n_vertices, 1))
        # each variant interpolates and computes only what it uses: the back's lighting where back
        # faces can show, the specular's mask (alpha) where some vertex has one, bands or not
        rim = np.float64(RIM_STRENGTH) * np.asarray(RIM_COLOR, np.float64)
        defines = (f"#version 330\n#define TWO_SIDED {int(not self.cull)}\n"
                   f"#define SPEC_MASK {int(bool((colors[:, 3] != 1.0).any()))}\n#define TOON {int(bool(toon))}\n"
                   f"#define RIM vec3({rim[0]:.9g}, {rim[1]:.9g}, {rim[2]:.9g})\n")
        self.program = ctx.program(
            vertex_shader=load_shader("character.vert").replace("#version 330\n", defines, 1),
            fragment_shader=load_shader("character.frag").replace("#version 330\n", defines, 1))
        self._objects.append(self.program)
        self.color_buffer = ctx.buffer(colors.tobytes())
        # drawn in patches for vertex reuse (runtime.render.order): the same triangles, fewer shadings
        self.faces = drawn_faces(mesh)
        self.index_buffer = ctx.buffer(self.faces.tobytes())
        self._objects += [self.color_buffer, self.index_buffer]
        self.vao = None
        self.set_vertex_buffer(vertex_buffer)
        self.key_dir = _unit(KEY_DIR)
        self.program["u_key_basis"].write(key_basis(self.key_dir).T.astype(np.float32).tobytes())
        self.program["u_flip"] = -1.0 if self.top_first else 1.0
        self.camera = Camera.fitting(mesh.vertices, aspect=w / h)  # the silhouette fills the frame

    def _make_targets(self) -> None:
        """The framebuffers: `output` (single-sample RGBA8, output size) and, with anti-aliasing,
        `target` (where the character is drawn: multisampled, or a texture at render size) and
        `resolved` (the texture the last pass filters)."""
        ctx = self.ctx
        out_rb = ctx.renderbuffer(self.size, 4)
        self._objects.append(out_rb)
        if self.direct:
            depth = ctx.depth_renderbuffer(self.size)
            self.output = self.target = ctx.framebuffer(color_attachments=[out_rb], depth_attachment=depth)
            # the same depth alone: cleared without a colour mask (a masked clear is a drawn pass on
            # llvmpipe, 5 ms a 720p frame; an unmasked one a fill)
            self._depth_only = ctx.framebuffer(depth_attachment=depth)
            self.resolved = None
            self._objects += [self.output, self._depth_only, depth]
            return
        self.output = ctx.framebuffer(color_attachments=[out_rb])
        tex = self._resolved_tex = ctx.texture(self.render_size, 4)
        tex.filter = (ctx.NEAREST, ctx.NEAREST)
        self._objects += [self.output, tex]
        if self.samples:
            color = ctx.renderbuffer(self.render_size, 4, samples=self.samples)
            depth = ctx.depth_renderbuffer(self.render_size, samples=self.samples)
            self.target = ctx.framebuffer(color_attachments=[color], depth_attachment=depth)
            self.resolved = ctx.framebuffer(color_attachments=[tex])
            self._objects += [self.target, self.resolved, color, depth]
        else:  # drawn straight into the texture: no resolve copy
            depth = ctx.depth_renderbuffer(self.render_size)
            self.target = self.resolved = ctx.framebuffer(color_attachments=[tex], depth_attachment=depth)
            self._objects += [self.target, depth]

    def _compose_program(self, taps: int, mode: int, background_only: bool):
        defines = (f"#define TAPS {taps}\n#define MODE {mode}\n#define BACKGROUND_ONLY {int(background_only)}\n"
                   f"#define TOP_FIRST {int(self.top_first)}\n#define TOP vec3{BACKGROUND_TOP}\n"
                   f"#define BOTTOM vec3{BACKGROUND_BOTTOM}\n")
        source = load_shader("compose.frag").replace("#version 330\n", "#version 330\n" + defines, 1)
        prog = self.ctx.program(vertex_shader=load_shader("fullscreen.vert"), fragment_shader=source)
        w, h = self.size
        uniforms = {"u_frame": 0, "u_plate": 1, "u_scale": (self.render_size[0] / w, self.render_size[1] / h)}
        for name, value in uniforms.items():
            if name in prog:  # the compiler drops what this variant does not use
                prog[name] = value
        vao = self.ctx.vertex_array(prog, [])
        self._objects += [vao, prog]
        return prog, vao

    def _plate_texture(self, image):
        img = np.asarray(image)
        w, h = self.size
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[:2] != (h, w) or img.shape[2] not in (3, 4):
            raise ValueError(f"background must be ({h}, {w}, 3|4) uint8, got {img.shape} {img.dtype}")
        rgba = np.full((h, w, 4), 255, np.uint8)
        rgba[..., : img.shape[2]] = img
        rows = rgba if self.top_first else rgba[::-1]  # in the framebuffer's row order
        tex = self.ctx.texture(self.size, 4, np.ascontiguousarray(rows).tobytes())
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

    def keep_target(self):
        """A framebuffer holding a copy of `target` as the last render left it (colour and depth, at
        render size and sample count): a static part drawn once, for `render(over=...)`. The caller
        releases it (and its attachments, returned beside it)."""
        ctx = self.ctx
        color = ctx.renderbuffer(self.render_size, 4, samples=self.samples)
        depth = ctx.depth_renderbuffer(self.render_size, samples=self.samples)
        fbo = ctx.framebuffer(color_attachments=[color], depth_attachment=depth)
        ctx.copy_framebuffer(fbo, self.target)  # colour and depth
        return fbo, (fbo, color, depth)

    def render(self, camera: Camera | None = None, *, over=None, vao=None):
        """Draw a frame into `self.output` (single-sample RGBA8, straight alpha) and return it.
        `over`: start from that framebuffer's colour and depth (`keep_target`) instead of a clear;
        `vao`: draw it instead of the character's own (a part of the mesh, the studio's thumbnails)."""
        cam = camera or self.camera
        ctx = self.ctx
        target = self.target
        if over is not None:
            ctx.copy_framebuffer(target, over)  # colour and depth
        elif self._background is not None:
            ctx.copy_framebuffer(target, self._background)  # colour only (a copy: the background has no depth)
            self._depth_only.clear(depth=1.0)
        else:
            target.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        target.use()
        ctx.viewport = (0, 0, *self.render_size)
        ctx.enable(ctx.DEPTH_TEST | ctx.CULL_FACE if self.cull else ctx.DEPTH_TEST)
        if self.top_first:  # y is flipped: front faces wind the other way on screen
            ctx.front_face = "cw"
        proj = cam.projection(self.size[0] / self.size[1])
        self.program["u_view"].write(cam.view().T.tobytes())
        self.program["u_proj"].write(proj.T.tobytes())
        (vao or self.vao).render(ctx.TRIANGLES)
        ctx.front_face = "ccw"
        ctx.disable(ctx.DEPTH_TEST | ctx.CULL_FACE)
        if self.direct:
            return self.output
        if self.resolved is not target:
            ctx.copy_framebuffer(self.resolved, target)  # the MSAA resolve (a blit)
        self.output.use()
        ctx.viewport = (0, 0, *self.size)
        self._resolved_tex.use(0)
        if self._plate is not None:
            self._plate.use(1)
        self.compose_vao.render(ctx.TRIANGLES, vertices=3)
        return self.output

    def reader(self) -> FrameReader:
        return FrameReader(self.ctx, self.size, top_first=self.top_first)

    def read(self) -> np.ndarray:
        """(H, W, 4) uint8 of the last frame, top row first (synchronous; use reader() in loops)."""
        w, h = self.size
        if self.top_first:
            img = np.empty((h, w, 4), np.uint8)
            self.output.read_into(img, components=4, alignment=1)
            return img
        return image_from_rows(self.output.read(components=4, alignment=1), w, h)

    def release(self) -> None:
        unbind_framebuffer(self.ctx)
        for obj in (self.vao, *self._objects):
            obj.release()
        self._objects = []


def resolve_aa(ctx, samples: int | None, supersample: float | None, *, live: bool = False) -> tuple[int, float]:
    """(MSAA samples, supersampling factor) for a context: the auto choice when both are None
    (`auto_aa`), otherwise what was asked with the other off; samples are clamped to
    GL_MAX_SAMPLES."""
    if samples is None and supersample is None:
        samples, supersample = auto_aa(ctx, live=live)
    samples = int(samples or 0)
    supersample = float(1.0 if supersample is None else supersample)
    if samples < 0:
        raise ValueError(f"MSAA samples must be 0 (off) or more, got {samples}")
    if not (np.isfinite(supersample) and 1.0 <= supersample <= 16.0):
        raise ValueError(f"supersample must be a factor from 1 (off) to 16, got {supersample:g}")
    max_samples = int(ctx.info.get("GL_MAX_SAMPLES", 4) or 0)
    return (min(samples, max_samples) if samples else 0), supersample


def auto_aa(ctx, *, live: bool = False) -> tuple[int, float]:
    """The anti-aliasing a renderer gets when none is asked for: (MSAA samples, supersampling).

    A hardware GL: 4x MSAA + 2x supersampling, live or not (next to free there). A software
    renderer (llvmpipe) pays for every sample and every pass on the CPU: offline (renders,
    thumbnails, sheets: no deadline) 2x supersampling; live (a show, whose frames have a
    deadline) none, one pass at the output size — at 1280x720 there 2x supersampling costs 1.9x
    that frame and 4x MSAA 2.9x (`mimesys bench blend`'s frames: 2.9x and 4.2x the floor),
    which a 30 fps show cannot pay: the bare draw alone is 20-30 ms on two busy cores."""
    if is_software(ctx):
        return 0, (1.0 if live else 2.0)
    return 4, 2.0


def key_basis(key) -> np.ndarray:
    """(3, 3) float64 whose columns are `key` (unit) and two more unit axes square to it and each other:
    a normal times it (n @ basis) is the normal in that basis, n·key first (character.vert)."""
    k = _unit(key)
    helper = np.array([0.0, 1.0, 0.0]) if abs(k[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    b1 = _unit(np.cross(helper, k))
    return np.stack([k, b1, np.cross(k, b1)], axis=1)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)
