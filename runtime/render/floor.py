"""The floor of a frame: the same triangles, drawn bare, at the same size, and read back.

Every benchmark that times a frame measures this beside it, on the same context and
in the same run, so its figures read as ratios to what this GL costs for the bare
work, whatever the machine (llvmpipe on two busy cores, or a real GPU):

    floor = Floor(ctx, vertex_buffer, faces, size=(1280, 720), camera=renderer.camera)
    floor.draw(); floor.read()          # one bare frame
    ms = floor_ms(ctx, vertex_buffer, faces, size, camera)     # its median
    frame_vs_floor(renderer, vertex_buffer)                     # a renderer's frame beside it (its triangles)

One pass: a vertex shader that only transforms the position, a fragment shader that
writes one constant colour, a depth buffer, back faces culled as the renderer culls
them, one clear, one draw of every triangle of the index buffer, into a single-sample
RGBA8 target of the output size, then a synchronous read of its pixels into a host array
(what a frame output needs). No anti-aliasing, no lighting, no second pass: what is
left is the rasteriser's own cost of these triangles at this size. The vertex buffer
is the renderer's own ((V, 6) float32 positions and normals: only the positions are
fetched), so the bare draw covers exactly the pixels the frame does.
"""

from __future__ import annotations

import time

import numpy as np

try:
    import resource
except ImportError:  # not a Unix: no page fault counts
    resource = None

from ..gl import unbind_framebuffer
from .camera import Camera

__all__ = ["Floor", "floor_ms", "frame_vs_floor", "interleaved_ms", "FLOOR_VERT", "FLOOR_FRAG"]

FLOOR_VERT = """#version 330
in vec3 in_pos;
uniform mat4 u_mvp;
void main() { gl_Position = u_mvp * vec4(in_pos, 1.0); }
"""
FLOOR_FRAG = """#version 330
out vec4 frag;
void main() { frag = vec4(1.0); }
"""


class Floor:
    """A bare draw of `faces` from `vertex_buffer` at `size`, seen by `camera`.

    vertex_buffer : moderngl buffer, (V, 6) float32 rows (position, normal) — `stride` 6 —
                    or (V, 3) positions (`stride` 3)
    faces         : (F, 3) int indices, or a moderngl index buffer of uint32
    size          : (width, height) pixels
    camera        : the frame's camera (the same coverage); None: one framing `bounds`
    cull          : cull back faces (the renderer's choice for the mesh)
    """

    def __init__(self, ctx, vertex_buffer, faces, size: tuple[int, int], camera: Camera | None = None, *,
                 bounds=None, cull: bool = True, stride: int = 6):
        self.ctx = ctx
        self.size = (int(size[0]), int(size[1]))
        self.cull = bool(cull)
        if camera is None:
            if bounds is None:
                raise ValueError("Floor needs the frame's camera or the mesh's bounds")
            camera = Camera.framing(bounds, aspect=self.size[0] / self.size[1])
        self.camera = camera
        self._objects: list = []
        if isinstance(faces, np.ndarray):
            self.index_buffer = ctx.buffer(np.ascontiguousarray(faces, np.uint32).tobytes())
            self._objects.append(self.index_buffer)
        else:
            self.index_buffer = faces
        self._pixels = np.empty((self.size[1], self.size[0], 4), np.uint8)
        self._color = ctx.renderbuffer(self.size, 4)
        self._depth = ctx.depth_renderbuffer(self.size)
        self.fbo = ctx.framebuffer(color_attachments=[self._color], depth_attachment=self._depth)
        self.program = ctx.program(vertex_shader=FLOOR_VERT, fragment_shader=FLOOR_FRAG)
        layout = "3f" if stride == 3 else f"3f {4 * (stride - 3)}x"
        self.vao = ctx.vertex_array(self.program, [(vertex_buffer, layout, "in_pos")],
                                    index_buffer=self.index_buffer, index_element_size=4)
        self._objects += [self.vao, self.program, self.fbo, self._color, self._depth]

    def draw(self, camera: Camera | None = None):
        """Clear, draw every triangle once; returns the framebuffer."""
        cam = camera or self.camera
        ctx = self.ctx
        self.fbo.use()
        ctx.viewport = (0, 0, *self.size)
        self.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable(ctx.DEPTH_TEST | ctx.CULL_FACE if self.cull else ctx.DEPTH_TEST)
        mvp = cam.projection(self.size[0] / self.size[1]) @ cam.view()
        self.program["u_mvp"].write(mvp.T.astype(np.float32).tobytes())
        self.vao.render(ctx.TRIANGLES)
        ctx.disable(ctx.DEPTH_TEST | ctx.CULL_FACE)
        return self.fbo

    def read(self) -> np.ndarray:
        """The drawn pixels, RGBA8, bottom row first (synchronous: waits for the draw), into the same
        host array every time (no page faults of a fresh one: the floor is the least a read costs)."""
        self.fbo.read_into(self._pixels, components=4, alignment=1)
        return self._pixels

    def frame(self) -> None:
        """One bare frame: draw and read back."""
        self.draw()
        self.read()

    def release(self) -> None:
        unbind_framebuffer(self.ctx)
        for obj in self._objects:
            obj.release()
        self._objects = []


def floor_ms(ctx, vertex_buffer, faces, size, camera: Camera | None = None, *, reps: int = 20,
             bounds=None, cull: bool = True, stride: int = 6, draws: int = 1) -> float:
    """Median ms of `draws` bare frames (draw + read back) in a row; one warm-up frame first."""
    floor = Floor(ctx, vertex_buffer, faces, size, camera, bounds=bounds, cull=cull, stride=stride)
    try:
        def work(_):
            for _ in range(draws):
                floor.frame()

        return interleaved_ms({"floor": work}, reps)["floor"]
    finally:
        floor.release()


def interleaved_ms(works: dict, reps: int, warm: int = 1, faults: dict | None = None) -> dict[str, float]:
    """Median ms of each ``work(i)`` of `works`, run in turn rep after rep (A B C A B C ...), so a
    machine whose load drifts slows them alike; `warm` untimed rounds first.
    faults : a dict to fill with each work's minor page faults per call (the process's, all its
             threads: the driver's rasteriser included), where the OS counts them"""
    for i in range(warm):
        for fn in works.values():
            fn(i)
    times: dict[str, list[float]] = {k: [] for k in works}
    count = faults is not None and resource is not None
    counted = {k: 0 for k in works}
    for i in range(reps):
        for k, fn in works.items():
            f0 = _minor_faults() if count else 0
            t0 = time.perf_counter()
            fn(i)
            times[k].append(time.perf_counter() - t0)
            if count:
                counted[k] += _minor_faults() - f0
    if count:
        faults.update({k: round(n / max(reps, 1), 2) for k, n in counted.items()})
    return {k: float(np.median(v) * 1e3) for k, v in times.items()}


def _minor_faults() -> int:
    """This process's minor page faults so far (where `resource` exists)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def frame_vs_floor(renderer, vertex_buffer, *, reps: int = 20) -> dict:
    """A renderer's frame (render, read back through its double-buffered reader, as a show reads
    it) beside its floor, alternately, on its context: medians and their ratio.

    render_ms      : render() + the read-back of that frame (`FrameReader.submit` + `flush`)
    floor_ms       : the bare draw of the same triangles at the output size, read back
    ratio_to_floor : render_ms / floor_ms
    The floor draws the renderer's own index buffer: the same triangles in the same order (a draw
    order that saves vertex shading saves the floor's too).
    floor_render_size_ms, ratio_to_floor_render_size : with supersampling, the bare draw at the
                     render size too (what the extra pixels alone cost); None otherwise
    render_faults_per_frame, floor_faults_per_frame : minor page faults a frame (None where the OS
                     does not count them): about 0 where the driver's memory is reused (runtime.heap)
    """
    ctx = renderer.ctx
    faces = renderer.index_buffer
    floor = Floor(ctx, vertex_buffer, faces, renderer.size, renderer.camera, cull=renderer.cull)
    big = None
    if tuple(renderer.render_size) != tuple(renderer.size):
        big = Floor(ctx, vertex_buffer, faces, renderer.render_size, renderer.camera, cull=renderer.cull)
    reader = renderer.reader()

    def frame(_):
        reader.submit(renderer.render(), 0)
        reader.flush()

    works = {"render": frame, "floor": lambda _: floor.frame()}
    if big is not None:
        works["floor_big"] = lambda _: big.frame()
    faults: dict = {}
    try:
        ms = interleaved_ms(works, reps, warm=2, faults=faults)
    finally:
        reader.release()
        floor.release()
        if big is not None:
            big.release()
    ms = {k: round(v, 3) for k, v in ms.items()}  # the ratios are those of the figures printed
    out = {"size": f"{renderer.size[0]}x{renderer.size[1]}", "aa": renderer.aa,
           "render_ms": ms["render"], "floor_ms": ms["floor"],
           "ratio_to_floor": round(ms["render"] / ms["floor"], 3),
           "floor_render_size_ms": None, "ratio_to_floor_render_size": None,
           "render_faults_per_frame": faults.get("render"), "floor_faults_per_frame": faults.get("floor")}
    if big is not None:
        out["floor_render_size_ms"] = ms["floor_big"]
        out["ratio_to_floor_render_size"] = round(ms["render"] / ms["floor_big"], 3)
    return out
