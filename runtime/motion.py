"""The core model: sparse Basic Motions with polyline paths, and a Library of them.

A vertex path ``p: [0,1] -> R^3`` with ``p(0) = 0`` is stored as the S samples
``p(j/S)``, j = 1..S. A motion at weight ``w`` is first clamped to its clamp range,
then interpolated piecewise-linearly; outside [0, 1] the end segments extrapolate.

Weights that are not numbers follow one rule everywhere (``clamp_weights``): NaN
means the motion rests (no displacement, whatever its clamp) and is counted by the
blender; +inf is the top of the clamp range and −inf its bottom.

Equivalently (what the GPU and any glTF viewer sum) the motion is S *increment
targets* ``Δ_j = p(j/S) − p((j−1)/S)`` with *segment weights*
``w_j = clamp(S·w − (j−1), 0, 1)``, where the first segment is not clamped below
and the last is not clamped above.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Iterable, Iterator

import numpy as np

from .errors import LibraryError

__all__ = [
    "BasicMotion",
    "Library",
    "segment_weights",
    "clamp_weights",
    "target_name",
    "parse_target_name",
    "motion_from_targets",
]

_NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")


def segment_weights(w: float | np.ndarray, segments: int) -> np.ndarray:
    """Segment weights of one motion (or a batch): (..., S) float64.

    w_j = clamp(S·w − (j−1), 0, 1), the first segment unclamped below, the last
    unclamped above (so S = 1 gives w itself, extrapolating both ways).
    """
    w = np.asarray(w, dtype=np.float64)[..., None]
    s = segments
    x = s * w - np.arange(s, dtype=np.float64)
    lo = np.zeros(s)
    hi = np.ones(s)
    lo[0] = -np.inf
    hi[-1] = np.inf
    return np.clip(x, lo, hi)


def clamp_weights(weights, clamp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The weight rule of every blend path and of the float64 reference.

    weights : (K,) raw weights (devices may send NaN or ±inf); clamp : (K, 2) ranges.
    Returns (w (K,) float64 clamped, with NaN entries set to exactly 0 = rest, not
    clamped; resting (K,) bool, True where the weight was NaN). ±inf clamp to the
    range's ends like any other out-of-range value.
    """
    w = np.asarray(weights, dtype=np.float64)
    clamp = np.asarray(clamp, dtype=np.float64).reshape(-1, 2)
    resting = np.isnan(w)
    out = np.clip(np.where(resting, 0.0, w), clamp[:, 0], clamp[:, 1])
    out[resting] = 0.0
    return out, resting


def target_name(motion: str, j: int, segments: int) -> str:
    """Morph target name of segment j (1-based): ``jaw_open`` or ``jaw_open#2/4``."""
    return motion if segments == 1 else f"{motion}#{j}/{segments}"


def parse_target_name(name: str) -> tuple[str, int, int]:
    """Inverse of target_name: (motion, j, S); a plain name is (name, 1, 1)."""
    m = re.match(r"^(.*)#(\d+)/(\d+)$", name)
    if not m:
        return name, 1, 1
    return m.group(1), int(m.group(2)), int(m.group(3))


@dataclass(eq=False)
class BasicMotion:
    """One isolated deformation of a mesh.

    name           : unique within a library
    indices        : (m,) int32 sorted, strictly increasing vertex ids of the support
    offsets        : (S, m, 3) float32, samples p(j/S) for j = 1..S on the support
    normal_offsets : (S, m, 3) float32 or None, normal displacements at the same samples
    clamp          : (lo, hi) range applied to the weight before evaluation
    meta           : free JSON-able metadata (genome, line, material, lineage id, created)
    """

    name: str
    indices: np.ndarray
    offsets: np.ndarray
    normal_offsets: np.ndarray | None = None
    clamp: tuple[float, float] = (0.0, 1.0)
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.indices = np.ascontiguousarray(self.indices, dtype=np.int32)
        self.offsets = np.ascontiguousarray(self.offsets, dtype=np.float32)
        if self.offsets.ndim == 2:
            self.offsets = self.offsets[None]
        if self.normal_offsets is not None:
            self.normal_offsets = np.ascontiguousarray(self.normal_offsets, dtype=np.float32)
            if self.normal_offsets.ndim == 2:
                self.normal_offsets = self.normal_offsets[None]
        self.clamp = (float(self.clamp[0]), float(self.clamp[1]))
        self._check()

    def _check(self) -> None:
        n = self.name
        if not n or not _NAME_RE.match(n):
            raise LibraryError(f"motion name {n!r}: use letters, digits, '_', '-' or '.'")
        if self.indices.ndim != 1:
            raise LibraryError(f"motion {n}: indices must be 1-D, got shape {self.indices.shape}")
        m = self.indices.shape[0]
        if self.offsets.ndim != 3 or self.offsets.shape[1:] != (m, 3) or self.offsets.shape[0] < 1:
            raise LibraryError(f"motion {n}: offsets must have shape (S, {m}, 3), got {self.offsets.shape}")
        if m and (np.diff(self.indices) <= 0).any():
            raise LibraryError(f"motion {n}: support indices must be strictly increasing")
        if m and self.indices[0] < 0:
            raise LibraryError(f"motion {n}: negative vertex index {int(self.indices[0])}")
        if not np.isfinite(self.offsets).all():
            raise LibraryError(f"motion {n}: offsets contain NaN or inf")
        if self.normal_offsets is not None and self.normal_offsets.shape != self.offsets.shape:
            raise LibraryError(
                f"motion {n}: normal offsets shape {self.normal_offsets.shape} != offsets {self.offsets.shape}"
            )
        lo, hi = self.clamp
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise LibraryError(f"motion {n}: clamp must be a finite range lo <= hi, got {self.clamp}")

    @property
    def segments(self) -> int:
        return int(self.offsets.shape[0])

    @property
    def support(self) -> int:
        return int(self.indices.shape[0])

    def increments(self) -> np.ndarray:
        """(S, m, 3) float32 increment targets Δ_j = p(j/S) − p((j−1)/S)."""
        return np.diff(self.offsets, axis=0, prepend=np.zeros_like(self.offsets[:1]))

    def normal_increments(self) -> np.ndarray | None:
        if self.normal_offsets is None:
            return None
        return np.diff(self.normal_offsets, axis=0, prepend=np.zeros_like(self.normal_offsets[:1]))

    def clamp_weight(self, w: float) -> float:
        """w clamped to the motion's range; NaN is 0 (rest), see ``clamp_weights``."""
        w = float(w)
        if w != w:
            return 0.0
        lo, hi = self.clamp
        return float(min(max(w, lo), hi))

    def evaluate(self, w: float) -> np.ndarray:
        """(m, 3) float64 displacement of the support at weight w (clamped, end segments extrapolate)."""
        sw = segment_weights(self.clamp_weight(w), self.segments)
        samples = self.offsets.astype(np.float64)
        increments = np.diff(samples, axis=0, prepend=np.zeros_like(samples[:1]))  # float64: sums back exactly
        return np.tensordot(sw, increments, axes=1)

    def dense(self, n_vertices: int, w: float = 1.0) -> np.ndarray:
        """(V, 3) float64 displacement of every vertex at weight w."""
        out = np.zeros((n_vertices, 3))
        out[self.indices] = self.evaluate(w)
        return out


class Library:
    """The ordered Basic Motions of one mesh, with lookup by name."""

    def __init__(self, n_vertices: int, motions: Iterable[BasicMotion] = (), meta: dict | None = None):
        self.n_vertices = int(n_vertices)
        self.meta: dict = dict(meta or {})
        # the mesh the motions were made on, where known (a library read from a file):
        # blenders and rigs check theirs against it (mesh.mesh_mismatch)
        self.base_mesh = None
        # the surface bindings of its bound pieces (runtime.bound.SurfaceBound), placed per frame; None without
        self.bound = None
        self._motions: list[BasicMotion] = []
        self._index: dict[str, int] = {}
        for m in motions:
            self.add(m)

    def add(self, motion: BasicMotion) -> None:
        if motion.name in self._index:
            raise LibraryError(f"duplicate motion name {motion.name!r}")
        if motion.support and int(motion.indices[-1]) >= self.n_vertices:
            raise LibraryError(
                f"motion {motion.name}: vertex {int(motion.indices[-1])} out of range for a mesh of "
                f"{self.n_vertices} vertices"
            )
        self._index[motion.name] = len(self._motions)
        self._motions.append(motion)

    def __len__(self) -> int:
        return len(self._motions)

    def __iter__(self) -> Iterator[BasicMotion]:
        return iter(self._motions)

    def __getitem__(self, key: int | str) -> BasicMotion:
        if isinstance(key, str):
            try:
                return self._motions[self._index[key]]
            except KeyError:
                raise KeyError(f"no motion named {key!r}; the library has {self.names[:8]}...") from None
        return self._motions[key]

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def index(self, name: str) -> int:
        return self._index[name]

    @property
    def names(self) -> list[str]:
        return [m.name for m in self._motions]

    @property
    def n_targets(self) -> int:
        return sum(m.segments for m in self._motions)

    def target_names(self) -> list[str]:
        return [target_name(m.name, j, m.segments) for m in self._motions for j in range(1, m.segments + 1)]

    def weight_vector(self, weights: dict[str, float] | None = None) -> np.ndarray:
        """(K,) float64 motion weights in library order from a name → weight dict (missing = 0)."""
        w = np.zeros(len(self))
        for name, value in (weights or {}).items():
            w[self._index[name]] = value
        return w

    def displacement(self, weights: np.ndarray) -> np.ndarray:
        """(V, 3) float64 merged displacement Σ_k p_k(w_k): the float64 reference of every blender."""
        out = np.zeros((self.n_vertices, 3))
        for m, w in zip(self._motions, np.asarray(weights, dtype=np.float64)):
            if m.support:
                out[m.indices] += m.evaluate(float(w))
        return out


def motion_from_targets(
    name: str,
    samples: np.ndarray,
    rest: np.ndarray,
    tolerance: float,
    normals: np.ndarray | None = None,
    rest_normals: np.ndarray | None = None,
    clamp: tuple[float, float] = (0.0, 1.0),
    meta: dict | None = None,
) -> BasicMotion:
    """A sparse motion from dense target positions.

    samples : (S, V, 3) or (V, 3) absolute target positions p(j/S) + rest
    rest    : (V, 3) neutral positions
    tolerance : displacements with every |component| <= tolerance (in all samples) are dropped
    normals, rest_normals : optional (S, V, 3) / (V, 3) unit normals to store normal offsets
    """
    s = np.asarray(samples, dtype=np.float64)
    if s.ndim == 2:
        s = s[None]
    d = s - np.asarray(rest, dtype=np.float64)[None]
    keep = (np.abs(d) > tolerance).any(axis=(0, 2))
    nd = None
    if normals is not None and rest_normals is not None:
        n = np.asarray(normals, dtype=np.float64)
        if n.ndim == 2:
            n = n[None]
        nd = n - np.asarray(rest_normals, dtype=np.float64)[None]
        keep |= (np.abs(nd) > 1e-4).any(axis=(0, 2))
    idx = np.flatnonzero(keep).astype(np.int32)
    return BasicMotion(
        name=name,
        indices=idx,
        offsets=d[:, idx].astype(np.float32),
        normal_offsets=None if nd is None else nd[:, idx].astype(np.float32),
        clamp=clamp,
        meta=dict(meta or {}),
    )
