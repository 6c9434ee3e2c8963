"""The order the renderer draws triangles in (runtime.render.order): the same triangles, each once,
in patches that reuse their vertices; the same pictures as the mesh's own order."""

from collections import deque

import numpy as np
import pytest

from runtime.blend import Blender
from runtime.mesh import Mesh
from runtime.motion import Library
from runtime.render import Renderer
from runtime.render.order import PATCH, _patches_py, draw_order
from tests.helpers import sphere


def _fifo_misses(faces: np.ndarray, size: int) -> float:
    """Vertex shadings a triangle with a FIFO post-transform cache of `size` entries (a GPU's model)."""
    queue, held, misses = deque(), set(), 0
    for v in faces.ravel().tolist():
        if v not in held:
            misses += 1
            queue.append(v)
            held.add(v)
            if len(queue) > size:
                held.discard(queue.popleft())
    return misses / len(faces)


def _segment_misses(faces: np.ndarray, segment: int = 1023, slots: int = 256) -> float:
    """Vertex shadings a triangle in llvmpipe's index splitter: segments of 1023 indices, each with a
    direct-mapped table of 256 slots (index mod 256)."""
    idx = faces.ravel().tolist()
    misses = 0
    for s in range(0, len(idx), segment):
        table = [-1] * slots
        for v in idx[s:s + segment]:
            if table[v % slots] != v:
                table[v % slots] = v
                misses += 1
    return misses / len(faces)


def _grid_mesh(n: int, seed: int = 0) -> Mesh:
    """An n x n grid of quads, its triangles shuffled (a mesh whose own order revisits vertices from afar)."""
    y, x = np.mgrid[0:n + 1, 0:n + 1]
    v = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1).astype(np.float32) / n
    i = (y[:-1, :-1] * (n + 1) + x[:-1, :-1]).ravel()
    f = np.concatenate([np.stack([i, i + 1, i + n + 2], 1), np.stack([i, i + n + 2, i + n + 1], 1)])
    return Mesh(v, f[np.random.default_rng(seed).permutation(len(f))])


def test_the_order_is_a_permutation_and_the_compiled_and_plain_kernels_agree():
    """Catches an order that drops or repeats a triangle (a hole, or a face drawn twice), or a numba kernel
    that differs from the plain one it stands in for."""
    m = sphere(4)
    order = draw_order(m.faces, m.n_vertices)
    assert np.array_equal(np.sort(order), np.arange(m.n_faces))
    assert np.array_equal(order, _patches_py(np.asarray(m.faces, np.int64), m.n_vertices, PATCH))
    g = _grid_mesh(40)
    assert np.array_equal(draw_order(g.faces, g.n_vertices, 50), _patches_py(g.faces.astype(np.int64), g.n_vertices, 50))
    # several components and an unused vertex: still every face once
    two = Mesh(np.concatenate([m.vertices, m.vertices + 3, [[9, 9, 9]]]).astype(np.float32),
               np.concatenate([m.faces, m.faces + m.n_vertices]))
    o2 = draw_order(two.faces, two.n_vertices)
    assert np.array_equal(np.sort(o2), np.arange(two.n_faces))
    assert draw_order(np.zeros((0, 3), int), 4).size == 0
    with pytest.raises(ValueError):
        draw_order(np.array([[0, 1, 5]]), 3)


def test_patches_shade_each_vertex_about_once():
    """Catches an order with no locality (a vertex shaded again each time it comes back): a shuffled
    grid costs about 3 shadings a triangle in both cache models; in patches it costs under 0.75, near
    the ideal 0.5 of a grid, counted by simulating the caches here."""
    g = _grid_mesh(60)
    drawn = g.faces[draw_order(g.faces, g.n_vertices)]
    assert _fifo_misses(g.faces, 32) > 2.5 and _segment_misses(g.faces) > 2.5
    assert _fifo_misses(drawn, 32) < 0.75
    assert _segment_misses(drawn) < 0.75


@pytest.mark.gl
def test_the_renderer_draws_the_same_picture_in_its_order(gl_ctx):
    """Catches a draw order that changes the picture (a face lost, a winding turned and culled): the
    renderer's frame of a closed mesh equals, pixel for pixel, the frame drawn from the mesh's own order."""
    m = sphere(4)
    m = Mesh(m.vertices * np.array([1.0, 0.7, 1.2], np.float32), m.faces[::-1].copy())
    blender = Blender(m, Library(m.n_vertices), backend="cpu", ctx=gl_ctx)
    r = Renderer(gl_ctx, m, blender.vertex_buffer, size=(200, 150), samples=0, supersample=1.0)
    assert not np.array_equal(r.faces, m.faces)  # it does reorder
    r.camera.orbit(30, 15)
    r.render()
    mine = r.read()
    own_ib = gl_ctx.buffer(m.faces.astype(np.uint32).tobytes())
    own = gl_ctx.vertex_array(r.program, [(blender.vertex_buffer, "3f 3f", "in_pos", "in_nrm"),
                                          (r.color_buffer, "4f", "in_color")], index_buffer=own_ib, index_element_size=4)
    r.render(vao=own)
    theirs = r.read()
    background = (mine[..., :3] == mine[0, 0, :3]).all(axis=-1)
    assert (~background).sum() > 5000  # the mesh fills a good part of the frame
    assert np.array_equal(mine, theirs)
    own.release(), own_ib.release(), r.release(), blender.release()
