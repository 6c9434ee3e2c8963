"""Packed sparse layouts of a Library and its mesh, shared by the blend backends.

A motion at weight w (after its clamp) lies on segment j of its polyline, and its
displacement is ``(1 − f)·P_{j−1} + f·P_j`` with the cumulative samples
``P_j = p(j/S)`` (``P_0 = 0``) — the same value as the increment-target sum
``Σ_j w_j Δ_j`` of docs/architecture.md ("Merging"), but it reads two samples per
motion instead of S, and only one when the motion is on its first segment. Motions
at weight 0 are skipped entirely: a live face rests most motions most of the time.

Normals are not blended. Blending normal offsets gives vectors that are not the
normals of the blended surface (a half blink is off by up to 95°, and the ring of
unmoved neighbours of a motion keeps rest normals although its faces turn), so
every backend recomputes, each frame, the area-weighted vertex normals of the
vertices whose normal can change: the supports of the active motions and their
one-rings. For that the pack holds the mesh's corner adjacency (for each vertex,
the other two corners of every face around it, counter-clockwise, so
``(a − v) × (b − v)`` is that face's area normal) and each motion's ring.

Two layouts of the position samples:

* **motion-major** (cpu): per motion, per level j = 1..S, its support entries as
  dp.xyz float32 rows; scattered into the output by vertex index.
* **vertex-major** (gpu): per vertex, the entries of every motion whose support
  holds it (CSR), so one shader invocation per vertex gathers without atomics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..bound import SurfaceBound, placed_rows
from ..motion import Library, clamp_weights

__all__ = ["MotionPack", "frame_params", "corner_adjacency", "csr_gather"]


def corner_adjacency(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Faces around each vertex: adj_start (V+1,) int64, adj (3F, 2) int32.

    Row ``adj[adj_start[v] + i]`` is (a, b), the next two corners of the i-th face at
    v in that face's own order, so ``cross(p[a] − p[v], p[b] − p[v])`` is the face's
    area-weighted normal (twice its area, along its winding's normal). Faces appear
    in file order within a vertex: the sums are deterministic.
    """
    f = np.asarray(faces, np.int64)
    corner = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    others = np.concatenate([f[:, [1, 2]], f[:, [2, 0]], f[:, [0, 1]]])
    face_id = np.tile(np.arange(f.shape[0]), 3)
    order = np.lexsort((face_id, corner))
    counts = np.bincount(corner, minlength=n_vertices)
    adj_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return adj_start, np.ascontiguousarray(others[order], np.int32)


def csr_gather(starts: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Indices of the CSR rows `rows` given row starts (N+1,): the concatenation of
    ``range(starts[r], starts[r + 1])`` for r in rows, as (Σ,) int64."""
    rows = np.asarray(rows, np.int64)
    lo, hi = starts[rows], starts[rows + 1]
    lens = hi - lo
    if not lens.sum():
        return np.zeros(0, np.int64)
    base = np.repeat(lo - np.concatenate([[0], np.cumsum(lens)[:-1]]), lens)
    return base + np.arange(int(lens.sum()))


@dataclass
class MotionPack:
    """A Library packed for blending, with what recomputing normals needs.

    rest        : (V, 6) float32 rest positions and unit normals, interleaved
    segments    : (K,) int64 S per motion
    clamp       : (K, 2) float64 weight clamp ranges
    counts      : (K,) int64 support sizes m_k
    idx_start   : (K,) int64 offset of motion k in `indices`
    indices     : (Σm,) int64 vertex ids, motion after motion
    level_start : (K,) int64 row of motion k's level-1 block in `levels`; level j's
                  block starts at level_start[k] + (j − 1)·m_k
    levels      : (Σ m·S, 3) float32 cumulative position samples P_j (mesh units)
    ring_start  : (K,) int64 offset of motion k in `ring`
    ring_counts : (K,) int64 ring sizes
    ring        : (Σr,) int64 per motion, sorted: its support and the support's one-ring
                  (the vertices whose normal the motion can change)
    adj_start   : (V+1,) int64, adj : (3F, 2) int32 corner adjacency (see corner_adjacency)
    bound       : the library's surface bindings (runtime.bound), placed after the position pass,
                  or None. A motion's entries on the vertices it hands to the placement
                  (`runtime.bound.placed_rows`) are not in `indices`/`levels`; its ring is
                  that of its whole support (the placed vertices' normals change with it)
    """

    rest: np.ndarray
    segments: np.ndarray
    clamp: np.ndarray
    counts: np.ndarray
    idx_start: np.ndarray
    indices: np.ndarray
    level_start: np.ndarray
    levels: np.ndarray
    ring_start: np.ndarray
    ring_counts: np.ndarray
    ring: np.ndarray
    adj_start: np.ndarray
    adj: np.ndarray
    bound: SurfaceBound | None = None

    @property
    def n_vertices(self) -> int:
        return int(self.rest.shape[0])

    @property
    def n_motions(self) -> int:
        return int(self.segments.shape[0])

    @classmethod
    def from_library(cls, library: Library, rest: np.ndarray, faces: np.ndarray, rest_normals: np.ndarray) -> "MotionPack":
        """rest : (V, 3), faces : (F, 3), rest_normals : (V, 3) unit normals of the library's mesh."""
        k = len(library)
        v = int(np.asarray(rest).shape[0])
        bound = getattr(library, "bound", None)
        bound = bound if bound is not None and not bound.empty else None
        blended = [_blended(m, bound) for m in library]  # (indices, offsets) each, placed rows left out
        segments = np.array([m.segments for m in library], np.int64)
        counts = np.array([b[0].size for b in blended], np.int64)
        idx_start = _starts(counts)
        sizes = counts * segments
        level_start = _starts(sizes)
        levels = np.zeros((int(sizes.sum()), 3), np.float32)
        for i, (_, off) in enumerate(blended):
            levels[level_start[i] : level_start[i] + sizes[i]] = off.reshape(-1, 3)
        indices = np.concatenate([b[0] for b in blended]).astype(np.int64) if k else np.zeros(0, np.int64)
        adj_start, adj = corner_adjacency(faces, v)
        rings = []
        for m in library:
            idx = m.indices.astype(np.int64)
            neighbours = adj[csr_gather(adj_start, idx)].ravel()
            rings.append(np.union1d(idx, neighbours).astype(np.int64))
        ring_counts = np.array([r.size for r in rings], np.int64)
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
            ring_start=_starts(ring_counts),
            ring_counts=ring_counts,
            ring=np.concatenate(rings) if k else np.zeros(0, np.int64),
            adj_start=adj_start,
            adj=adj,
            bound=bound,
        )

    def vertex_major(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CSR by vertex for gather kernels.

        Returns row_start (V+1,) int64, entry_motion (E,) int64, entry_levels (E, S_max, 3)
        float32 where E = Σ m_k and levels beyond a motion's S are zero.
        """
        s_max = int(self.segments.max()) if self.n_motions else 1
        motion_of = np.repeat(np.arange(self.n_motions), self.counts)
        local = np.arange(self.indices.shape[0]) - np.repeat(self.idx_start, self.counts)
        order = np.lexsort((motion_of, self.indices))  # by vertex, then motion: deterministic sums
        vals = np.zeros((self.indices.shape[0], s_max, 3), np.float32)
        for j in range(s_max):
            has = self.segments[motion_of] > j
            rows = self.level_start[motion_of] + j * self.counts[motion_of] + local
            vals[has, j] = self.levels[rows[has]]
        counts = np.bincount(self.indices, minlength=self.n_vertices)
        row_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return row_start, motion_of[order], vals[order]


def _blended(motion, bound: SurfaceBound | None) -> tuple[np.ndarray, np.ndarray]:
    """(indices (m',), offsets (S, m', 3)) of `motion` without the vertices the placement gives."""
    placed = placed_rows(bound, motion)
    if not placed.size:
        return motion.indices, motion.offsets
    keep = ~np.isin(motion.indices, placed)
    return motion.indices[keep], motion.offsets[:, keep]


def _starts(counts: np.ndarray) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64) if counts.size else np.zeros(0, np.int64)


def frame_params(weights: np.ndarray, segments: np.ndarray, clamp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-motion (active, level, f) for one frame.

    weights : (K,) motion weights, NaN and ±inf as ``motion.clamp_weights`` says.
    Returns active (A,) int64 motion ids with a non-zero clamped weight, level (A,)
    int64 in 0..S−1 (the sample below: P_level, P_0 = 0) and f (A,) float32 such that
    p(w) = (1 − f)·P_level + f·P_{level+1}; f < 0 or > 1 on the end segments extrapolates.
    """
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != segments.shape:
        raise ValueError(f"expected {segments.shape[0]} motion weights, got shape {w.shape}")
    w, _ = clamp_weights(w, clamp)
    active = np.flatnonzero(w != 0.0)
    s = segments[active]
    x = s * w[active]
    level = np.clip(np.floor(x), 0, s - 1).astype(np.int64)
    f = (x - level).astype(np.float32)
    return active.astype(np.int64), level, f
