"""CPU blending: a compiled, threaded scatter over the sparse supports of the active motions.

Per frame: ``out = rest`` (positions and normals), then for each active motion and
each support entry ``out[v].pos += (1 − f)·P_level[e] + f·P_{level+1}[e]``; the
rings of the active motions are marked, and each marked vertex gets the unit
area-weighted normal of its faces at the blended positions (see packed.py for why
normals are recomputed, not blended). Then one upload to the vertex buffer. The
kernel is compiled by numba (cached on disk); without numba a numpy version does
the same sums (slower, same results within float32 rounding).
"""

from __future__ import annotations

import numpy as np

from .packed import MotionPack, csr_gather, frame_params

try:  # numba is a core dependency, but keep a working fallback
    import numba
    from numba import prange

    @numba.njit(parallel=True, cache=True, fastmath=False, boundscheck=False, nogil=True)
    def _blend(out, rest, indices, idx_start, counts, level_start, levels, active, level, f, split, bounds,
               ring, ring_start, ring_split, flags, adj_start, adj):  # pragma: no cover - compiled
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
        # every position is final here (prange ends with a barrier): normals of marked vertices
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
        if self.use_numba:
            previous = numba.get_num_threads()  # thread-local in numba: restore the caller's
            numba.set_num_threads(self.threads)
            try:
                _blend(
                    self.out.reshape(-1), p.rest.reshape(-1), p.indices, p.idx_start, p.counts,
                    p.level_start, self._flat_levels, active, level, f, self._split, self._bounds,
                    p.ring, p.ring_start, self._ring_split, self._flags, p.adj_start, p.adj,
                )
            finally:
                numba.set_num_threads(previous)
        else:
            self._blend_numpy(active, level, f)
        return self.out

    def _blend_numpy(self, active: np.ndarray, level: np.ndarray, f: np.ndarray) -> None:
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
