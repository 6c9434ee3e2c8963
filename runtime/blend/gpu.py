"""GPU blending through moderngl: a compute shader on GL >= 4.3, transform feedback on 3.3.

Both gather per vertex from the vertex-major layout (see packed.py) and write the
(V, 6) float32 positions+normals straight into the buffer the renderer draws from,
so nothing crosses the bus per frame but the K (level, f) pairs.
"""

from __future__ import annotations

import numpy as np

from ..errors import RenderError
from ..shaders import load_shader
from .packed import MotionPack, frame_params

TEX_WIDTH = 4096
LOCAL_SIZE = 128


def _params_array(pack: MotionPack, weights: np.ndarray) -> np.ndarray:
    """(K, 2) float32 (level, f) with level −1 for resting motions."""
    active, level, f = frame_params(weights, pack.segments, pack.clamp)
    params = np.zeros((pack.n_motions, 2), np.float32)
    params[:, 0] = -1.0
    params[active, 0] = level
    params[active, 1] = f
    return params


class _GpuBase:
    def __init__(self, ctx, pack: MotionPack):
        self.ctx = ctx
        self.pack = pack
        self.n_vertices = pack.n_vertices
        self.out = ctx.buffer(reserve=pack.rest.nbytes)
        self._objects = [self.out]
        self.s_max = int(pack.segments.max()) if pack.n_motions else 1

    def read(self) -> np.ndarray:
        """(V, 6) float32 read back from the GPU (tests and --positions; not per live frame)."""
        return np.frombuffer(self.out.read(), np.float32).reshape(self.n_vertices, 6).copy()

    def release(self) -> None:
        from ..render.renderer import unbind_framebuffer

        unbind_framebuffer(self.ctx)
        for obj in self._objects:
            obj.release()
        self._objects = []


class ComputeBlend(_GpuBase):
    backend = "gpu"
    kernel = "compute"

    def __init__(self, ctx, pack: MotionPack):
        super().__init__(ctx, pack)
        limit = int(ctx.info.get("GL_MAX_SHADER_STORAGE_BLOCK_SIZE", 1 << 27))
        nbytes = pack.indices.shape[0] * self.s_max * 24
        if nbytes > limit:
            raise RenderError(
                f"gpu blend: {nbytes / 2**20:.0f} MiB of motion data exceeds this GL's "
                f"storage block limit of {limit / 2**20:.0f} MiB; use --blend cpu"
            )
        row_start, entry_motion, entry_levels = pack.vertex_major()
        self.program = ctx.compute_shader(load_shader("blend.comp"))
        self.program["n_vertices"] = self.n_vertices
        self.program["s_max"] = self.s_max
        self.buffers = [
            ctx.buffer(pack.rest.tobytes()),
            ctx.buffer(row_start.astype(np.int32).tobytes()),
            ctx.buffer(entry_motion.astype(np.int32).tobytes() or b"\0" * 4),
            ctx.buffer(entry_levels.tobytes() or b"\0" * 4),
            ctx.buffer(reserve=max(8, pack.n_motions * 8)),
        ]
        self._objects += [self.program, *self.buffers]
        self.groups = (self.n_vertices + LOCAL_SIZE - 1) // LOCAL_SIZE

    def blend(self, weights: np.ndarray):
        params = _params_array(self.pack, weights)
        if params.size:
            self.buffers[4].write(params.tobytes())
        for binding, buf in enumerate(self.buffers):
            buf.bind_to_storage_buffer(binding)
        self.out.bind_to_storage_buffer(5)
        self.program.run(group_x=self.groups)
        return self.out


class FeedbackBlend(_GpuBase):
    backend = "gpu"
    kernel = "transform_feedback"

    def __init__(self, ctx, pack: MotionPack):
        super().__init__(ctx, pack)
        row_start, entry_motion, entry_levels = pack.vertex_major()
        e = entry_motion.shape[0]
        texels = np.zeros((max(e, 1), self.s_max, 2, 4), np.float32)
        texels[:e, :, 0, :3] = entry_levels[:, :, :3]
        texels[:e, :, 0, 3] = entry_motion[:, None]
        texels[:e, :, 1, :3] = entry_levels[:, :, 3:]
        self.entries = self._texture(texels.reshape(-1, 4), 4)
        self.params_tex = ctx.texture((max(pack.n_motions, 1), 1), 2, dtype="f4")
        self.params_tex.filter = (0x2600, 0x2600)  # GL_NEAREST
        self.program = ctx.program(vertex_shader=load_shader("blend_tf.vert"), varyings=["out_pos", "out_nrm"])
        self.program["entries"] = 0
        self.program["params"] = 1
        self.program["s_max"] = self.s_max
        self.program["tex_width"] = TEX_WIDTH
        rows = np.stack([row_start[:-1], row_start[1:]], axis=1).astype(np.int32)
        self.vbo = ctx.buffer(pack.rest.tobytes())
        self.rows = ctx.buffer(rows.tobytes())
        self.vao = ctx.vertex_array(
            self.program, [(self.vbo, "3f 3f", "in_pos", "in_nrm"), (self.rows, "2i", "in_rows")]
        )
        # transform feedback writes nothing without a bound framebuffer on EGL (see geometry-gl.md)
        self.fbo = ctx.simple_framebuffer((1, 1))
        self._objects += [self.entries, self.params_tex, self.program, self.vbo, self.rows, self.vao, self.fbo]

    def _texture(self, rgba: np.ndarray, components: int):
        n = rgba.shape[0]
        height = (n + TEX_WIDTH - 1) // TEX_WIDTH
        if height > int(self.ctx.info.get("GL_MAX_TEXTURE_SIZE", 16384)):
            raise RenderError(f"gpu blend: {n} texels of motion data exceed this GL's texture size; use --blend cpu")
        padded = np.zeros((height * TEX_WIDTH, components), np.float32)
        padded[:n] = rgba
        tex = self.ctx.texture((TEX_WIDTH, height), components, padded.tobytes(), dtype="f4")
        tex.filter = (0x2600, 0x2600)  # GL_NEAREST: texelFetch ignores it, but keep it honest
        return tex

    def blend(self, weights: np.ndarray):
        params = _params_array(self.pack, weights)
        if params.size:
            self.params_tex.write(params.tobytes())
        self.entries.use(0)
        self.params_tex.use(1)
        previous = self.ctx.fbo
        self.fbo.use()
        self.vao.transform(self.out, mode=self.ctx.POINTS, vertices=self.n_vertices)
        if previous is not None:
            previous.use()
        return self.out
