"""CPU blending: a compiled, threaded scatter over the sparse supports of the active motions.

Per frame: ``out = rest``, then for each active motion and each support entry,
``out[v] += (1 − f)·P_level[e] + f·P_{level+1}[e]`` (positions and normals in one
pass over 6-float rows), then one upload to the vertex buffer. The kernel is
compiled by numba (cached on disk); without numba a per-motion numpy loop does the
same sums (slower, same results).
"""

from __future__ import annotations

import numpy as np

from .packed import MotionPack, frame_params

try:  # numba is a core dependency, but keep a working fallback
    import numba
    from numba import prange

    @numba.njit(parallel=True, cache=True, fastmath=False, boundscheck=False, nogil=True)
    def _scatter(out, rest, indices, idx_start, counts, level_start, levels, active, level, f, split, bounds):  # pragma: no cover - compiled
        # Threads own disjoint vertex ranges [bounds[t], bounds[t+1]); split[k, t] is where
        # that range starts in motion k's sorted support. No atomics, and every vertex sums
        # its motions in library order, so the result is identical for any thread count.
        for t in prange(bounds.shape[0] - 1):
            for i in range(bounds[t] * 6, bounds[t + 1] * 6):
                out[i] = rest[i]
            for a in range(active.shape[0]):
                k = active[a]
                m = counts[k]
                i0 = idx_start[k]
                hi = (level_start[k] + level[a] * m) * 6
                ff = f[a]
                e0 = split[k, t]
                e1 = split[k, t + 1]
                if level[a] == 0:
                    for e in range(e0, e1):
                        v = indices[i0 + e] * 6
                        r = hi + e * 6
                        for c in range(6):
                            out[v + c] += ff * levels[r + c]
                else:
                    lo = hi - m * 6
                    g = np.float32(1.0) - ff
                    for e in range(e0, e1):
                        v = indices[i0 + e] * 6
                        r = e * 6
                        for c in range(6):
                            out[v + c] += g * levels[lo + r + c] + ff * levels[hi + r + c]

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - depends on the environment
    HAVE_NUMBA = False


def thread_split(pack: MotionPack, threads: int) -> tuple[np.ndarray, np.ndarray]:
    """bounds (T+1,) vertex ranges per thread, split (K, T+1) their starts in each motion's support."""
    bounds = np.linspace(0, pack.n_vertices, threads + 1).astype(np.int64)
    split = np.zeros((pack.n_motions, threads + 1), np.int64)
    for k in range(pack.n_motions):
        idx = pack.indices[pack.idx_start[k] : pack.idx_start[k] + pack.counts[k]]
        split[k] = np.searchsorted(idx, bounds)
    return bounds, split


class CpuBlend:
    """Blends on the host into ``out`` (V, 6) float32: positions then normals (not renormalised:
    the shader normalises; `normals()` returns unit vectors)."""

    backend = "cpu"

    def __init__(self, pack: MotionPack, use_numba: bool | None = None):
        self.pack = pack
        self.use_numba = HAVE_NUMBA if use_numba is None else (use_numba and HAVE_NUMBA)
        self.out = pack.rest.copy()
        self._flat_levels = pack.levels.reshape(-1)
        self.kernel = "numba" if self.use_numba else "numpy"
        if self.use_numba:
            self.threads = int(numba.get_num_threads())
            self._bounds, self._split = thread_split(pack, self.threads)

    def blend(self, weights: np.ndarray) -> np.ndarray:
        """weights : (K,) → the (V, 6) float32 host array (owned by this object, reused)."""
        p = self.pack
        active, level, f = frame_params(weights, p.segments, p.clamp)
        if self.use_numba:
            _scatter(
                self.out.reshape(-1), p.rest.reshape(-1), p.indices, p.idx_start, p.counts,
                p.level_start, self._flat_levels, active, level, f, self._split, self._bounds,
            )
        else:
            self._blend_numpy(active, level, f)
        return self.out

    def _blend_numpy(self, active: np.ndarray, level: np.ndarray, f: np.ndarray) -> None:
        p = self.pack
        out = self.out
        out[:] = p.rest
        for k, lv, ff in zip(active.tolist(), level.tolist(), f.tolist()):
            m = int(p.counts[k])
            idx = p.indices[p.idx_start[k] : p.idx_start[k] + m]
            hi0 = int(p.level_start[k]) + lv * m
            val = np.float32(ff) * p.levels[hi0 : hi0 + m]
            if lv > 0:
                val += np.float32(1.0 - ff) * p.levels[hi0 - m : hi0]
            out[idx] += val  # indices are unique within a motion
