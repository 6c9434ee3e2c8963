"""Packed sparse layouts of a Library, shared by the blend backends.

A motion at weight w (after its clamp) lies on segment j of its polyline, and its
displacement is ``(1 − f)·P_{j−1} + f·P_j`` with the cumulative samples
``P_j = p(j/S)`` (``P_0 = 0``) — the same value as the increment-target sum
``Σ_j w_j Δ_j`` of DESIGN.md, but it reads two samples per motion instead of S,
and only one when the motion is on its first segment. Motions at weight 0 are
skipped entirely: a live face rests most motions most of the time.

Two layouts:

* **motion-major** (cpu): per motion, per level j = 1..S, its support entries as
  (dp.xyz, dn.xyz) float32 rows; scattered into the output by vertex index.
* **vertex-major** (gpu): per vertex, the entries of every motion whose support
  holds it (CSR), so one shader invocation per vertex gathers without atomics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mesh import displaced_normals
from ..motion import Library

__all__ = ["MotionPack", "frame_params", "normal_samples"]


def normal_samples(library: Library, motion_index: int, rest: np.ndarray, faces: np.ndarray, rest_normals: np.ndarray) -> np.ndarray:
    """(S, m, 3) float32 normal offsets of a motion that stores none: normals of the
    displaced mesh at each sample, minus the rest normals, on the motion's support."""
    m = library[motion_index]
    if m.normal_offsets is not None:
        return m.normal_offsets
    if m.support == 0:
        return np.zeros_like(m.offsets)
    local, _, normals = displaced_normals(rest, faces, m.indices, m.offsets)
    at = np.searchsorted(local, m.indices)
    return (normals[1:, at] - rest_normals[m.indices][None]).astype(np.float32)


@dataclass
class MotionPack:
    """A Library packed for blending.

    rest        : (V, 6) float32 rest positions and normals, interleaved
    segments    : (K,) int64 S per motion
    clamp       : (K, 2) float64 weight clamp ranges
    counts      : (K,) int64 support sizes m_k
    idx_start   : (K,) int64 offset of motion k in `indices`
    indices     : (Σm,) int64 vertex ids, motion after motion
    level_start : (K,) int64 row of motion k's level-1 block in `levels`; level j's
                  block starts at level_start[k] + (j − 1)·m_k
    levels      : (Σ m·S, 6) float32 cumulative samples (dp, dn)
    """

    rest: np.ndarray
    segments: np.ndarray
    clamp: np.ndarray
    counts: np.ndarray
    idx_start: np.ndarray
    indices: np.ndarray
    level_start: np.ndarray
    levels: np.ndarray

    @property
    def n_vertices(self) -> int:
        return int(self.rest.shape[0])

    @property
    def n_motions(self) -> int:
        return int(self.segments.shape[0])

    @classmethod
    def from_library(cls, library: Library, rest: np.ndarray, faces: np.ndarray, rest_normals: np.ndarray) -> "MotionPack":
        """rest : (V, 3), faces : (F, 3), rest_normals : (V, 3) of the library's mesh."""
        k = len(library)
        segments = np.array([m.segments for m in library], np.int64)
        counts = np.array([m.support for m in library], np.int64)
        idx_start = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64) if k else np.zeros(0, np.int64)
        sizes = counts * segments
        level_start = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64) if k else np.zeros(0, np.int64)
        levels = np.zeros((int(sizes.sum()), 6), np.float32)
        for i, m in enumerate(library):
            block = levels[level_start[i] : level_start[i] + sizes[i]].reshape(m.segments, m.support, 6)
            block[..., :3] = m.offsets
            block[..., 3:] = normal_samples(library, i, rest, faces, rest_normals)
        indices = np.concatenate([m.indices for m in library]).astype(np.int64) if k else np.zeros(0, np.int64)
        rest6 = np.concatenate([np.asarray(rest, np.float32), np.asarray(rest_normals, np.float32)], axis=1)
        return cls(
            rest=np.ascontiguousarray(rest6),
            segments=segments,
            clamp=np.array([m.clamp for m in library], np.float64).reshape(k, 2),
            counts=counts,
            idx_start=idx_start,
            indices=indices,
            level_start=level_start,
            levels=levels,
        )

    def vertex_major(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CSR by vertex for gather kernels.

        Returns row_start (V+1,) int64, entry_motion (E,) int64, entry_levels (E, S_max, 6)
        float32 where E = Σ m_k and levels beyond a motion's S are zero.
        """
        s_max = int(self.segments.max()) if self.n_motions else 1
        motion_of = np.repeat(np.arange(self.n_motions), self.counts)
        local = np.arange(self.indices.shape[0]) - np.repeat(self.idx_start, self.counts)
        order = np.lexsort((motion_of, self.indices))  # by vertex, then motion: deterministic sums
        vals = np.zeros((self.indices.shape[0], s_max, 6), np.float32)
        for j in range(s_max):
            has = self.segments[motion_of] > j
            rows = self.level_start[motion_of] + j * self.counts[motion_of] + local
            vals[has, j] = self.levels[rows[has]]
        counts = np.bincount(self.indices, minlength=self.n_vertices)
        row_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return row_start, motion_of[order], vals[order]


def frame_params(weights: np.ndarray, segments: np.ndarray, clamp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-motion (active, level, f) for one frame.

    weights : (K,) motion weights. Returns active (A,) int64 motion ids with a
    non-zero clamped weight, level (A,) int64 in 0..S−1 (the sample below: P_level,
    P_0 = 0) and f (A,) float32 such that p(w) = (1 − f)·P_level + f·P_{level+1};
    f < 0 or > 1 on the end segments extrapolates.
    """
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != segments.shape:
        raise ValueError(f"expected {segments.shape[0]} motion weights, got shape {w.shape}")
    w = np.where(np.isfinite(w), w, 0.0)  # a NaN from a device must not poison the mesh
    w = np.clip(w, clamp[:, 0], clamp[:, 1])
    active = np.flatnonzero(w != 0.0)
    s = segments[active]
    x = s * w[active]
    level = np.clip(np.floor(x), 0, s - 1).astype(np.int64)
    f = (x - level).astype(np.float32)
    return active.astype(np.int64), level, f
