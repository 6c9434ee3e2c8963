"""GPU blending through moderngl: compute shaders on GL >= 4.3, transform feedback on 3.3.

Both run two passes per frame. The first gathers per vertex from the vertex-major
layout (see packed.py) and writes blended positions; the second recomputes each
vertex's normal from the blended positions of its faces. A library with surface
bindings (runtime.bound) has a pass between them that places its bound vertices on
the blended skin (place.comp, or place_tf.vert over the positions texture). The result is the (V, 6)
float32 positions+normals in the buffer the renderer draws from, so nothing crosses
the bus per frame but the K (level, f) pairs.

Compute-shader writes to a buffer are incoherent: the passes are separated by a
shader-storage barrier, and the frame ends with the vertex-attribute and
buffer-update barriers the draw and ``read()`` need (``runtime.gl``). Transform
feedback writes are ordinary GL commands and need none.
"""

from __future__ import annotations

import numpy as np

from ..errors import RenderError
from ..gl import SHADER_STORAGE_BARRIER_BIT, barrier_after_compute_write, unbind_framebuffer
from ..shaders import load_shader
from ..bound import RigidPlacer
from .packed import MotionPack, frame_params

TEX_WIDTH = 4096
LOCAL_SIZE = 128
GL_NEAREST = 0x2600


def _params_array(pack: MotionPack, weights: np.ndarray) -> np.ndarray:
    """(K, 2) float32 (level, f) with level −1 for resting motions."""
    active, level, f = frame_params(weights, pack.segments, pack.clamp)
    params = np.zeros((pack.n_motions, 2), np.float32)
    params[:, 0] = -1.0
    params[active, 0] = level
    params[active, 1] = f
    return params


def _bound_words(bound) -> tuple[np.ndarray, np.ndarray]:
    """A library's surface bindings (runtime.bound) as the placement passes read them: int32
    [vertex P][tri_corner 3P][corners C][corner_start C+1][corner_faces 3Σ], float32 [bary 3P][local 3P]."""
    ints = np.concatenate([bound.vertices, bound.tri_corner.ravel(), bound.corners, bound.corner_start,
                           bound.corner_faces.ravel()])
    if ints.size and ints.max() >= 2**31:
        raise RenderError("gpu blend: bound vertices beyond 32-bit ids; use --blend cpu")
    return ints.astype(np.int32), np.concatenate([bound.bary.ravel(), bound.local.ravel()]).astype(np.float32)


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
        nbytes = max(pack.indices.shape[0] * self.s_max * 12, pack.adj.nbytes)
        if nbytes > limit:
            raise RenderError(
                f"gpu blend: {nbytes / 2**20:.0f} MiB of motion data exceeds this GL's "
                f"storage block limit of {limit / 2**20:.0f} MiB; use --blend cpu"
            )
        row_start, entry_motion, entry_levels = pack.vertex_major()
        self.program = ctx.compute_shader(load_shader("blend.comp"))
        self.program["n_vertices"] = self.n_vertices
        self.program["s_max"] = self.s_max
        self.normals = ctx.compute_shader(load_shader("normals.comp"))
        self.normals["n_vertices"] = self.n_vertices
        self.rest = ctx.buffer(pack.rest.tobytes())
        self.buffers = [
            self.rest,
            ctx.buffer(row_start.astype(np.int32).tobytes()),
            ctx.buffer(entry_motion.astype(np.int32).tobytes() or b"\0" * 4),
            ctx.buffer(entry_levels.tobytes() or b"\0" * 4),
            ctx.buffer(reserve=max(8, pack.n_motions * 8)),
        ]
        self.adj_buffers = [ctx.buffer(pack.adj_start.astype(np.int32).tobytes()), ctx.buffer(pack.adj.tobytes())]
        self._objects += [self.program, self.normals, *self.buffers, *self.adj_buffers]
        self.groups = (self.n_vertices + LOCAL_SIZE - 1) // LOCAL_SIZE
        bound = pack.bound
        self.placer = None if bound is None or not bound.count else self._placer(bound)
        self.rigid = None
        if bound is not None and bound.rigid is not None:
            prog = ctx.compute_shader(load_shader("offset.comp"))
            n = bound.rigid.vertices.size
            prog["n_rigid"] = n
            bufs = [ctx.buffer(bound.rigid.vertices.astype(np.int32).tobytes()), ctx.buffer(reserve=n * 12)]
            self._objects += [prog, *bufs]
            self.rigid = (RigidPlacer(pack), prog, bufs, n)

    def _offset_rigid(self, weights) -> None:
        placer, prog, bufs, n = self.rigid
        ids, disp = placer.displacements(*frame_params(weights, self.pack.segments, self.pack.clamp))
        if not ids.size:
            return
        full = np.zeros((n, 3), np.float32)
        full[ids] = disp  # the moved pieces' rows
        bufs[1].write(full.tobytes())
        for binding, buf in enumerate(bufs):
            buf.bind_to_storage_buffer(binding)
        self.out.bind_to_storage_buffer(5)
        prog.run(group_x=(n + LOCAL_SIZE - 1) // LOCAL_SIZE)
        self.ctx.memory_barrier(SHADER_STORAGE_BARRIER_BIT)

    def _placer(self, bound):
        """place.comp and its buffers; p'(rest) computed by it once, on the rest positions."""
        ctx, p, c = self.ctx, bound.count, bound.corners.size
        ints, coefs = _bound_words(bound)
        prog = ctx.compute_shader(load_shader("place.comp"))
        for name, value in (("n_bound", p), ("corners_at", 4 * p), ("start_at", 4 * p + c),
                            ("faces_at", 4 * p + 2 * c + 1)):
            prog[name] = value
        bufs = [ctx.buffer(ints.tobytes()), ctx.buffer(coefs.tobytes()), ctx.buffer(reserve=p * 12)]
        self._objects += [prog, *bufs]
        self.out.write(self.pack.rest.tobytes())
        self._place(prog, bufs, p, init=1)
        return prog, bufs, p

    def _place(self, prog, bufs, p: int, init: int) -> None:
        for binding, buf in enumerate(bufs):
            buf.bind_to_storage_buffer(binding)
        self.out.bind_to_storage_buffer(5)
        prog["init"] = init
        prog.run(group_x=(p + LOCAL_SIZE - 1) // LOCAL_SIZE)
        self.ctx.memory_barrier(SHADER_STORAGE_BARRIER_BIT)  # the next pass reads what this one wrote

    def blend(self, weights: np.ndarray):
        params = _params_array(self.pack, weights)
        if params.size:
            self.buffers[4].write(params.tobytes())
        for binding, buf in enumerate(self.buffers):
            buf.bind_to_storage_buffer(binding)
        self.out.bind_to_storage_buffer(5)
        self.program.run(group_x=self.groups)
        self.ctx.memory_barrier(SHADER_STORAGE_BARRIER_BIT)  # pass 2 reads the positions pass 1 wrote
        if self.placer is not None:  # bound vertices placed on the blended skin (runtime.bound)
            self._place(*self.placer, init=0)
        if self.rigid is not None:  # rigid pieces moved by their region's rigid motion
            self._offset_rigid(weights)
        self.rest.bind_to_storage_buffer(0)
        self.adj_buffers[0].bind_to_storage_buffer(1)
        self.adj_buffers[1].bind_to_storage_buffer(2)
        self.normals.run(group_x=self.groups)
        barrier_after_compute_write(self.ctx)
        return self.out


class FeedbackBlend(_GpuBase):
    backend = "gpu"
    kernel = "transform_feedback"

    def __init__(self, ctx, pack: MotionPack):
        super().__init__(ctx, pack)
        row_start, entry_motion, entry_levels = pack.vertex_major()
        e = entry_motion.shape[0]
        texels = np.zeros((max(e, 1), self.s_max, 4), np.float32)
        texels[:e, :, :3] = entry_levels
        texels[:e, :, 3] = entry_motion[:, None]  # exact in float32 below 2^24 motions
        self.entries = self._texture(texels.reshape(-1, 4), 4, "f4")
        # params are laid out like the entries, TEX_WIDTH per row: motion k at (k % W, k // W)
        self._params_rows = (max(pack.n_motions, 1) + TEX_WIDTH - 1) // TEX_WIDTH
        self._params = np.zeros((self._params_rows * TEX_WIDTH, 2), np.float32)  # reused each frame
        self.params_tex = self._texture(self._params[: max(pack.n_motions, 1)], 2, "f4")
        self.program = ctx.program(vertex_shader=load_shader("blend_tf.vert"), varyings=["out_pos"])
        self.program["entries"] = 0
        self.program["params"] = 1
        self.program["s_max"] = self.s_max
        self.program["tex_width"] = TEX_WIDTH
        rows = np.stack([row_start[:-1], row_start[1:]], axis=1).astype(np.int32)
        self.vbo = ctx.buffer(np.ascontiguousarray(pack.rest[:, :3]).tobytes())
        self.rows = ctx.buffer(rows.tobytes())
        self.vao = ctx.vertex_array(self.program, [(self.vbo, "3f", "in_pos"), (self.rows, "2i", "in_rows")])
        # pass 2: positions as a texture (copied on the GPU from what pass 1 wrote), adjacency too
        v_rows = (self.n_vertices + TEX_WIDTH - 1) // TEX_WIDTH
        self.pos_buf = ctx.buffer(reserve=TEX_WIDTH * v_rows * 16)
        self.pos_tex = ctx.texture((TEX_WIDTH, v_rows), 4, dtype="f4")
        self.pos_tex.filter = (GL_NEAREST, GL_NEAREST)
        if pack.adj.shape[0] >= 2**31 or self.n_vertices >= 2**31:
            raise RenderError("gpu blend: mesh too large for 32-bit adjacency; use --blend cpu")
        self.adj_tex = self._texture(pack.adj.astype(np.int32), 2, "i4")
        self.n_program = ctx.program(vertex_shader=load_shader("normals_tf.vert"), varyings=["out_pos", "out_nrm"])
        self.n_program["positions"] = 2
        self.n_program["adj"] = 3
        self.n_program["tex_width"] = TEX_WIDTH
        adj_rows = np.stack([pack.adj_start[:-1], pack.adj_start[1:]], axis=1).astype(np.int32)
        self.adj_rows = ctx.buffer(adj_rows.tobytes())
        self.rest_nrm = ctx.buffer(np.ascontiguousarray(pack.rest[:, 3:]).tobytes())
        self.n_vao = ctx.vertex_array(self.n_program, [(self.adj_rows, "2i", "in_adj"),
                                                       (self.rest_nrm, "3f", "in_rest_nrm")])
        # transform feedback writes nothing without a bound framebuffer on EGL (see docs/architecture.md)
        self.fbo = ctx.simple_framebuffer((1, 1))
        self._objects += [self.entries, self.params_tex, self.program, self.vbo, self.rows, self.vao,
                          self.pos_buf, self.pos_tex, self.adj_tex, self.n_program, self.adj_rows,
                          self.rest_nrm, self.n_vao, self.fbo]
        self.placer = None if pack.bound is None else self._placer(pack.bound)

    def _placer(self, bound):
        """place_tf.vert, its textures and its vertex array; p'(rest) computed by it once, read back."""
        ctx, p, c, v = self.ctx, bound.count, bound.corners.size, self.n_vertices
        ints, coefs = _bound_words(bound)
        ints = ints[p:]  # the vertex ids come as the in_bound attribute
        ints_tex = self._texture(ints.reshape(-1, 1) if ints.size else np.zeros((1, 1), np.int32), 1, "i4")
        texels = np.zeros((max(2 * p, 1), 4), np.float32)
        texels[: 2 * p, :3] = coefs.reshape(2 * p, 3)
        coefs_tex = self._texture(texels, 4, "f4")
        rest_tex = self._texture(np.zeros((max(p, 1), 4), np.float32), 4, "f4")
        rigid = bound.rigid.vertices if bound.rigid is not None else np.zeros(0, np.int64)
        self._rigid_texels = np.zeros((((max(rigid.size, 1) + TEX_WIDTH - 1) // TEX_WIDTH) * TEX_WIDTH, 4), np.float32)
        rigid_tex = self._texture(self._rigid_texels[:1], 4, "f4") if not rigid.size else \
            self._texture(self._rigid_texels[: rigid.size], 4, "f4")
        self.rigid = RigidPlacer(self.pack) if rigid.size else None
        prog = ctx.program(vertex_shader=load_shader("place_tf.vert"), varyings=["out_pos"])
        for name, value in (("positions", 2), ("ints", 4), ("coefs", 5), ("rest_place", 6), ("rigid", 7),
                            ("tex_width", TEX_WIDTH), ("n_bound", p), ("corners_at", 3 * p),
                            ("start_at", 3 * p + c), ("faces_at", 3 * p + 2 * c + 1)):
            prog[name] = value
        row = np.full((v, 2), -1, np.int32)
        row[bound.vertices, 0] = np.arange(p, dtype=np.int32)
        row[rigid, 1] = np.arange(rigid.size, dtype=np.int32)
        rows = ctx.buffer(row.tobytes())
        vao = ctx.vertex_array(prog, [(rows, "1i 1i", "in_bound", "in_rigid")])
        self._objects += [ints_tex, coefs_tex, rest_tex, rigid_tex, prog, rows, vao]
        placer = (prog, vao, (ints_tex, coefs_tex, rest_tex, rigid_tex))
        rest = np.zeros((self.pos_tex.height * TEX_WIDTH, 4), np.float32)
        rest[:v, :3] = self.pack.rest[:, :3]
        self.pos_tex.write(rest.tobytes())
        self._place(placer, init=1)
        placed = np.frombuffer(self.pos_buf.read(v * 16), np.float32).reshape(v, 4)[bound.vertices]
        back = np.zeros((rest_tex.height * TEX_WIDTH, 4), np.float32)
        back[:p] = placed
        rest_tex.write(back.tobytes())
        return placer

    def _place(self, placer, init: int) -> None:
        """pos_tex (blended) → pos_buf with the bound vertices placed → pos_tex (under the caller's fbo)."""
        prog, vao, (ints_tex, coefs_tex, rest_tex, rigid_tex) = placer
        self.pos_tex.use(2)
        ints_tex.use(4)
        coefs_tex.use(5)
        rest_tex.use(6)
        rigid_tex.use(7)
        prog["init"] = init
        previous = self.ctx.fbo
        self.fbo.use()
        vao.transform(self.pos_buf, mode=self.ctx.POINTS, vertices=self.n_vertices)
        if previous is not None:
            previous.use()
        if not init:
            self.pos_tex.write(self.pos_buf)

    def _texture(self, data: np.ndarray, components: int, dtype: str):
        """A TEX_WIDTH-wide 2D texture holding `data` (n, components) row after row."""
        n = data.shape[0]
        height = (n + TEX_WIDTH - 1) // TEX_WIDTH
        if height > int(self.ctx.info.get("GL_MAX_TEXTURE_SIZE", 16384)):
            raise RenderError(f"gpu blend: {n} texels of motion data exceed this GL's texture size; use --blend cpu")
        padded = np.zeros((height * TEX_WIDTH, components), data.dtype)
        padded[:n] = data
        tex = self.ctx.texture((TEX_WIDTH, height), components, padded.tobytes(), dtype=dtype)
        tex.filter = (GL_NEAREST, GL_NEAREST)
        return tex

    def blend(self, weights: np.ndarray):
        params = _params_array(self.pack, weights)
        if params.size:
            self._params[: params.shape[0]] = params
            self.params_tex.write(self._params.tobytes())
        self.entries.use(0)
        self.params_tex.use(1)
        previous = self.ctx.fbo
        self.fbo.use()
        self.vao.transform(self.pos_buf, mode=self.ctx.POINTS, vertices=self.n_vertices)
        self.pos_tex.write(self.pos_buf)  # buffer → texture on the GPU (pixel unpack)
        if self.placer is not None:  # bound vertices placed on the blended skin, rigid pieces moved (runtime.bound)
            if self.rigid is not None:
                ids, disp = self.rigid.displacements(*frame_params(weights, self.pack.segments, self.pack.clamp))
                self._rigid_texels[:] = 0.0
                self._rigid_texels[ids, :3] = disp
                self.placer[2][3].write(self._rigid_texels.tobytes())
            self._place(self.placer, init=0)
        self.pos_tex.use(2)
        self.adj_tex.use(3)
        self.n_vao.transform(self.out, mode=self.ctx.POINTS, vertices=self.n_vertices)
        if previous is not None:
            previous.use()
        return self.out
