"""The order triangles are drawn in: compact patches, so each vertex is shaded about once.

A GL shades a vertex again whenever it comes back after leaving the vertex cache. On a GPU that
cache is a few dozen entries; Mesa's software renderer (llvmpipe, the `draw` module's index
splitter) shades the indices of a draw in segments of about a thousand, reusing a vertex within
a segment only through a small direct-mapped table. A mesh meshed and smoothed in grid order
(marching cubes, then pieces appended) revisits its vertices from far apart: the Frog's
triangles as built cost 1.41 vertex shadings a triangle in llvmpipe's segments and 1.84 in a
32-entry FIFO cache; drawn in patches, 0.71 and 0.68 (the ideal for a closed mesh is 0.5).
The order changes nothing but speed: the same triangles, each once, with their own winding,
depth-tested (coplanar overlaps aside, which a closed mesh does not have, any order draws the
same picture).

`draw_order` grows patches breadth-first over triangles that share a vertex, `PATCH` triangles
a patch (a segment of llvmpipe's splitter: 1023 indices), each from the lowest-numbered triangle
not yet drawn, so patches follow the mesh's own layout and a patch's triangles share their
vertices with the patch before. Linear in the triangles (5 ms for the Frog's 69,200).
"""

from __future__ import annotations

import numpy as np

__all__ = ["draw_order", "drawn_faces", "PATCH"]

PATCH = 341
"""Triangles a patch: 1023 indices, a segment of llvmpipe's index splitter (its SEGMENT_SIZE 1024,
whole triangles), and far more than a GPU's post-transform cache holds."""


def draw_order(faces: np.ndarray, n_vertices: int, patch: int = PATCH) -> np.ndarray:
    """A permutation of range(len(faces)): draw faces[order] for vertex reuse (see the module docstring).
    faces : (F, 3) int vertex indices < n_vertices."""
    f = np.ascontiguousarray(faces, np.int64)
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces must be (F, 3), got {f.shape}")
    if f.size == 0:
        return np.zeros(0, np.int64)
    if f.min() < 0 or f.max() >= n_vertices:
        raise ValueError(f"face indices out of range for {n_vertices} vertices")
    return _patches(f, int(n_vertices), max(1, int(patch)))


def drawn_faces(mesh) -> np.ndarray:
    """(F, 3) uint32: `mesh`'s triangles in their draw order, computed once per mesh (cached on it, as its
    components are): every renderer of the mesh draws them (the studio's views, a resized window's)."""
    faces = mesh._cache.get("runtime.render.order")
    if faces is None:
        faces = mesh.faces[draw_order(mesh.faces, mesh.n_vertices)].astype(np.uint32)
        faces.flags.writeable = False
        mesh._cache["runtime.render.order"] = faces
    return faces


def _patches_py(faces: np.ndarray, nv: int, patch: int) -> np.ndarray:
    """The same order without numba (slower, same result)."""
    nf = faces.shape[0]
    start = np.zeros(nv + 1, np.int64)
    np.add.at(start, faces.ravel() + 1, 1)
    start = np.cumsum(start)
    around = np.argsort(faces.ravel(), kind="stable") // 3  # each vertex's faces, by face number
    done = np.zeros(nf, bool)
    order, seed = [], 0
    while len(order) < nf:
        while done[seed]:
            seed += 1
        queue, head = [seed], 0
        done[seed] = True
        taken = 0
        while head < len(queue) and taken < patch:
            face = queue[head]
            head += 1
            order.append(face)
            taken += 1
            for v in faces[face]:
                for g in around[start[v]:start[v + 1]]:
                    if not done[g]:
                        done[g] = True
                        queue.append(g)
        done[queue[head:]] = False  # reached but not drawn: a later patch's
    return np.asarray(order, np.int64)


try:  # numba is a core dependency, but keep a working fallback
    import numba

    @numba.njit(cache=True, nogil=True)
    def _patches_nb(faces, nv, patch):  # pragma: no cover - compiled
        nf = faces.shape[0]
        start = np.zeros(nv + 1, np.int64)
        for i in range(nf):
            for k in range(3):
                start[faces[i, k] + 1] += 1
        for v in range(nv):
            start[v + 1] += start[v]
        around = np.empty(start[nv], np.int64)  # each vertex's faces, by face number
        fill = start[:nv].copy()
        for i in range(nf):
            for k in range(3):
                v = faces[i, k]
                around[fill[v]] = i
                fill[v] += 1
        done = np.zeros(nf, np.bool_)
        order = np.empty(nf, np.int64)
        queue = np.empty(nf, np.int64)
        m = 0
        seed = 0
        while m < nf:
            while done[seed]:
                seed += 1
            head = 0
            tail = 1
            queue[0] = seed
            done[seed] = True
            taken = 0
            while head < tail and taken < patch:
                face = queue[head]
                head += 1
                order[m] = face
                m += 1
                taken += 1
                for k in range(3):
                    v = faces[face, k]
                    for a in range(start[v], start[v + 1]):
                        g = around[a]
                        if not done[g]:
                            done[g] = True
                            queue[tail] = g
                            tail += 1
            for i in range(head, tail):  # reached but not drawn: a later patch's
                done[queue[i]] = False
        return order

    _patches = _patches_nb
except ImportError:  # pragma: no cover - numba is a core dependency
    _patches = _patches_py
