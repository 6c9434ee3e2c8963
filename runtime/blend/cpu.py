"""CPU blending: a compiled, threaded scatter over the sparse supports of the active motions.

Per frame: ``out = rest`` (positions and normals), then for each active motion and
each support entry ``out[v].pos += (1 − f)·P_level[e] + f·P_{level+1}[e]``; the
rings of the active motions are marked, and each marked vertex gets the unit
area-weighted normal of its faces at the blended positions (see packed.py for why
normals are recomputed, not blended); between the two, the surface-bound vertices of a
library with bindings are placed on the blended skin (runtime.bound). Then one upload to the vertex buffer. The
kernel is compiled by numba (cached on disk); without numba a numpy version does
the same sums (slower, same results within float32 rounding).
"""

from __future__ import annotations

import numpy as np

from ..bound import RigidPlacer, place_numpy
from .packed import MotionPack, csr_gather, frame_params

try:  # numba is a core dependency, but keep a working fallback
    import numba
    from numba import prange

    @numba.njit(cache=True, fastmath=False, boundscheck=False, nogil=True)
    def _place(out, bvert, btri, bbary, blocal, corners, cstart, cfaces, rest_place, cnorm, init):  # pragma: no cover
        # runtime.bound's placement in float64 on the float32 positions in `out` (V*6): the corners'
        # area-weighted normals, then each bound vertex's frame; init: p'(rest) into rest_place,
        # else out[v] += p' − p'(rest) (exactly 0 where the skin did not move: the same arithmetic)
        for c in range(corners.shape[0]):
            nx = ny = nz = 0.0
            for e in range(cstart[c], cstart[c + 1]):
                a6, b6, c6 = cfaces[e * 3] * 6, cfaces[e * 3 + 1] * 6, cfaces[e * 3 + 2] * 6
                ax, ay, az = np.float64(out[a6]), np.float64(out[a6 + 1]), np.float64(out[a6 + 2])
                ux, uy, uz = out[b6] - ax, out[b6 + 1] - ay, out[b6 + 2] - az
                wx, wy, wz = out[c6] - ax, out[c6 + 1] - ay, out[c6 + 2] - az
                nx += uy * wz - uz * wy
                ny += uz * wx - ux * wz
                nz += ux * wy - uy * wx
            cnorm[c * 3], cnorm[c * 3 + 1], cnorm[c * 3 + 2] = nx, ny, nz
        for i in range(bvert.shape[0]):
            k0, k1, k2 = btri[i * 3] * 3, btri[i * 3 + 1] * 3, btri[i * 3 + 2] * 3
            b0, b1, b2 = bbary[i * 3], bbary[i * 3 + 1], bbary[i * 3 + 2]
            nx = b0 * cnorm[k0] + b1 * cnorm[k1] + b2 * cnorm[k2]
            ny = b0 * cnorm[k0 + 1] + b1 * cnorm[k1 + 1] + b2 * cnorm[k2 + 1]
            nz = b0 * cnorm[k0 + 2] + b1 * cnorm[k1 + 2] + b2 * cnorm[k2 + 2]
            length = np.sqrt(nx * nx + ny * ny + nz * nz)
            if length > 0.0:
                nx, ny, nz = nx / length, ny / length, nz / length
            a6, b6, c6 = corners[k0 // 3] * 6, corners[k1 // 3] * 6, corners[k2 // 3] * 6
            ax, ay, az = np.float64(out[a6]), np.float64(out[a6 + 1]), np.float64(out[a6 + 2])
            bx, by, bz = np.float64(out[b6]), np.float64(out[b6 + 1]), np.float64(out[b6 + 2])
            cx, cy, cz = np.float64(out[c6]), np.float64(out[c6 + 1]), np.float64(out[c6 + 2])
            qx, qy, qz = b0 * ax + b1 * bx + b2 * cx, b0 * ay + b1 * by + b2 * cy, b0 * az + b1 * bz + b2 * cz
            ex, ey, ez = bx - ax, by - ay, bz - az
            d = ex * nx + ey * ny + ez * nz
            tx, ty, tz = ex - d * nx, ey - d * ny, ez - d * nz
            length = np.sqrt(tx * tx + ty * ty + tz * tz)
            if length > 0.0:
                tx, ty, tz = tx / length, ty / length, tz / length
            sx, sy, sz = ny * tz - nz * ty, nz * tx - nx * tz, nx * ty - ny * tx  # e2 = n × e1
            o0, o1, o2 = blocal[i * 3], blocal[i * 3 + 1], blocal[i * 3 + 2]
            px, py, pz = qx + o0 * tx + o1 * sx + o2 * nx, qy + o0 * ty + o1 * sy + o2 * ny, \
                qz + o0 * tz + o1 * sz + o2 * nz
            if init:
                rest_place[i * 3], rest_place[i * 3 + 1], rest_place[i * 3 + 2] = px, py, pz
            else:
                v = bvert[i] * 6
                out[v] = out[v] + (px - rest_place[i * 3])
                out[v + 1] = out[v + 1] + (py - rest_place[i * 3 + 1])
                out[v + 2] = out[v + 2] + (pz - rest_place[i * 3 + 2])

    @numba.njit(parallel=True, cache=True, fastmath=False, boundscheck=False, nogil=True)
    def _blend(out, rest, indices, idx_start, counts, level_start, levels, active, level, f, split, bounds,
               ring, ring_start, ring_split, flags, adj_start, adj, bvert, btri, bbary, blocal, corners, cstart,
               cfaces, rest_place, cnorm, rverts, rdisp):  # pragma: no cover - compiled
        # Threads own disjoint vertex ranges [bounds[t], bounds[t+1]); split[k, t] (ring_split[k, t])
        # is where that range starts in motion k's sorted support (ring). No atomics, and every
        # vertex sums its motions in library order and its faces in file order, so the result is
        # identical for any thread count.
        for t in prange(bounds.shape[0] - 1):
            for i in range(bounds[t] * 6, bounds[t + 1] * 6):
                out[i] = rest[i]
            for a in range(active.shape[0]):
                k = active[a]
                m = counts[k]
                i0 = idx_start[k]
                hi = (level_start[k] + level[a] * m) * 3
                ff = f[a]
                e0 = split[k, t]
                e1 = split[k, t + 1]
                if level[a] == 0:
                    for e in range(e0, e1):
                        v = indices[i0 + e] * 6
                        r = hi + e * 3
                        for c in range(3):
                            out[v + c] += ff * levels[r + c]
                else:
                    lo = hi - m * 3
                    g = np.float32(1.0) - ff
                    for e in range(e0, e1):
                        v = indices[i0 + e] * 6
                        r = e * 3
                        for c in range(3):
                            out[v + c] += g * levels[lo + r + c] + ff * levels[hi + r + c]
                r0 = ring_start[k]
                for e in range(ring_split[k, t], ring_split[k, t + 1]):
                    flags[ring[r0 + e]] = 1
        # every blended position is final here (prange ends with a barrier): the bound vertices placed
        # from the blended skin (runtime.bound), then the normals of the marked vertices
        if bvert.shape[0] > 0 and active.shape[0] > 0:
            _place(out, bvert, btri, bbary, blocal, corners, cstart, cfaces, rest_place, cnorm, False)
        for i in range(rverts.shape[0]):  # rigid pieces: their region's best rigid motion (runtime.bound)
            v = rverts[i] * 6
            for c in range(3):
                out[v + c] = out[v + c] + rdisp[i * 3 + c]
        for t in prange(bounds.shape[0] - 1):
            for v in range(bounds[t], bounds[t + 1]):
                if flags[v] == 0:
                    continue
                flags[v] = 0
                b = v * 6
                px, py, pz = np.float64(out[b]), np.float64(out[b + 1]), np.float64(out[b + 2])
                nx = ny = nz = 0.0
                for e in range(adj_start[v], adj_start[v + 1]):
                    a6 = adj[e, 0] * 6
                    b6 = adj[e, 1] * 6
                    ux, uy, uz = out[a6] - px, out[a6 + 1] - py, out[a6 + 2] - pz
                    wx, wy, wz = out[b6] - px, out[b6 + 1] - py, out[b6 + 2] - pz
                    nx += uy * wz - uz * wy
                    ny += uz * wx - ux * wz
                    nz += ux * wy - uy * wx
                length = np.sqrt(nx * nx + ny * ny + nz * nz)
                if length > 0.0:  # a vertex whose faces all collapsed keeps its rest normal
                    out[b + 3] = nx / length
                    out[b + 4] = ny / length
                    out[b + 5] = nz / length

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - depends on the environment
    HAVE_NUMBA = False


_NO_RIGID = (np.zeros(0, np.int64), np.zeros((0, 3)))


def _bound_arrays(bound) -> tuple:
    """The kernel's flat bound-vertex arrays (empty without bindings) and its p'(rest) and scratch."""
    if bound is None or not bound.count:
        z, zf = np.zeros(0, np.int64), np.zeros(0, np.float64)
        return z, z, zf, zf, z, np.zeros(1, np.int64), z, zf, zf
    flat = lambda a, t: np.ascontiguousarray(a, t).reshape(-1)  # noqa: E731
    return (flat(bound.vertices, np.int64), flat(bound.tri_corner, np.int64), flat(bound.bary, np.float64),
            flat(bound.local, np.float64), flat(bound.corners, np.int64), flat(bound.corner_start, np.int64),
            flat(bound.corner_faces, np.int64), np.zeros(3 * bound.count), np.zeros(3 * bound.corners.size))


def thread_split(pack: MotionPack, threads: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """bounds (T+1,) vertex ranges per thread; split and ring_split (K, T+1): where each
    range starts in each motion's support and ring."""
    bounds = np.linspace(0, pack.n_vertices, threads + 1).astype(np.int64)
    split = np.zeros((pack.n_motions, threads + 1), np.int64)
    ring_split = np.zeros((pack.n_motions, threads + 1), np.int64)
    for k in range(pack.n_motions):
        idx = pack.indices[pack.idx_start[k] : pack.idx_start[k] + pack.counts[k]]
        split[k] = np.searchsorted(idx, bounds)
        ring = pack.ring[pack.ring_start[k] : pack.ring_start[k] + pack.ring_counts[k]]
        ring_split[k] = np.searchsorted(ring, bounds)
    return bounds, split, ring_split


# Below this many support + ring entries a frame runs on one thread. Measured on the Frog
# (33k vertices, 17 motions) on 2 cores: 0.9 ms on one thread, 0.5 ms on two when the
# machine is idle, but a median of 18 ms on two when other processes keep the cores busy
# (a parallel region waits for its slowest thread's next time slice): a dropped frame
# to save half a millisecond. Large libraries gain more than they risk.
PARALLEL_ENTRIES = 2_000_000


class CpuBlend:
    """Blends on the host into ``out`` (V, 6) float32: positions, then unit normals of the
    blended surface.

    threads : numba threads for a frame (None = 1 below PARALLEL_ENTRIES entries, else all)
    """

    backend = "cpu"

    def __init__(self, pack: MotionPack, use_numba: bool | None = None, threads: int | None = None):
        self.pack = pack
        self.use_numba = HAVE_NUMBA if use_numba is None else (use_numba and HAVE_NUMBA)
        self.out = pack.rest.copy()
        self._flat_levels = pack.levels.reshape(-1)
        self._flags = np.zeros(pack.n_vertices, np.uint8)
        self.kernel = "numba" if self.use_numba else "numpy"
        self._bound_args = _bound_arrays(pack.bound)
        self.rigid = RigidPlacer(pack) if pack.bound is not None and pack.bound.rigid is not None else None
        if pack.bound is not None and pack.bound.count:  # p'(rest), by the arithmetic each frame uses
            if self.use_numba:
                _place(pack.rest.reshape(-1).copy(), *self._bound_args, True)
            else:
                self._rest_place = place_numpy(pack.bound, pack.rest[:, :3])
        self.threads = 1
        if self.use_numba:
            if threads is None:
                big = pack.indices.shape[0] + pack.ring.shape[0] >= PARALLEL_ENTRIES
                threads = int(numba.get_num_threads()) if big else 1
            self.threads = max(1, min(int(threads), int(numba.config.NUMBA_NUM_THREADS)))
            self._bounds, self._split, self._ring_split = thread_split(pack, self.threads)

    def blend(self, weights: np.ndarray) -> np.ndarray:
        """weights : (K,) → the (V, 6) float32 host array (owned by this object, reused)."""
        p = self.pack
        active, level, f = frame_params(weights, p.segments, p.clamp)
        rigid = _NO_RIGID
        if self.rigid is not None:
            rows, disp = self.rigid.displacements(active, level, f)
            rigid = (self.rigid.rigid.vertices[rows], disp)
        if self.use_numba:
            previous = numba.get_num_threads()  # thread-local in numba: restore the caller's
            numba.set_num_threads(self.threads)
            try:
                _blend(
                    self.out.reshape(-1), p.rest.reshape(-1), p.indices, p.idx_start, p.counts,
                    p.level_start, self._flat_levels, active, level, f, self._split, self._bounds,
                    p.ring, p.ring_start, self._ring_split, self._flags, p.adj_start, p.adj, *self._bound_args,
                    rigid[0], np.ascontiguousarray(rigid[1]).reshape(-1),
                )
            finally:
                numba.set_num_threads(previous)
        else:
            self._blend_numpy(active, level, f, rigid)
        return self.out

    def _blend_numpy(self, active: np.ndarray, level: np.ndarray, f: np.ndarray, rigid) -> None:
        p = self.pack
        out = self.out
        out[:] = p.rest
        marked = np.zeros(p.n_vertices, bool)
        for k, lv, ff in zip(active.tolist(), level.tolist(), f.tolist()):
            m = int(p.counts[k])
            idx = p.indices[p.idx_start[k] : p.idx_start[k] + m]
            hi0 = int(p.level_start[k]) + lv * m
            val = np.float32(ff) * p.levels[hi0 : hi0 + m]
            if lv > 0:
                val += np.float32(1.0 - ff) * p.levels[hi0 - m : hi0]
            out[idx, :3] += val  # indices are unique within a motion
            marked[p.ring[p.ring_start[k] : p.ring_start[k] + p.ring_counts[k]]] = True
        if p.bound is not None and p.bound.count and active.size:
            bv = p.bound.vertices
            out[bv, :3] = out[bv, :3] + (place_numpy(p.bound, out[:, :3]) - self._rest_place)
        if rigid[0].size:
            out[rigid[0], :3] = out[rigid[0], :3] + rigid[1]
        verts = np.flatnonzero(marked)
        if not verts.size:
            return
        rows = csr_gather(p.adj_start, verts)
        owner = np.repeat(verts, p.adj_start[verts + 1] - p.adj_start[verts])
        pos = out[:, :3].astype(np.float64)
        u = pos[p.adj[rows, 0]] - pos[owner]
        w = pos[p.adj[rows, 1]] - pos[owner]
        n = np.zeros((p.n_vertices, 3))
        np.add.at(n, owner, np.cross(u, w))
        n = n[verts]
        length = np.linalg.norm(n, axis=1)
        ok = length > 0
        out[verts[ok], 3:] = n[ok] / length[ok, None]
