"""The genome (§6.1): one path per main point of an Active Line, interpolated along the line.

Path types, for a point at rest position v and t in [0, 1] (mesh units, radians):

- ``translation``: p(t) = t·T
- ``rigid``:       p(t) = R(t·ω)(v − c) + c + t·T − v, with R(ω) the rotation by the
  axis-angle vector ω (Rodrigues) about the pivot c (an absolute position).

Both satisfy p(0) = 0 (eq. 2). A genome holds 3 (open line) or 4 (closed line) such
paths and the sample count S of the rig; the shape prior that created it is
provenance (kept by the session), not genome (§6.2).

**Interpolation along the line (a choice; the paper leaves it open).** Every line
vertex gets path *parameters* (T, ω, c; a translation counts as ω = 0 with its pivot at
its own main vertex) interpolated from the main points by arc length with a
shape-preserving piecewise-cubic Hermite interpolant (PCHIP, Fritsch–Carlson),
periodic for closed lines, each component separately. Why: it is exact at the main
points; it reproduces constant and linear data, so a uniform lift stays uniform and a
linear ramp stays a ramp; it never overshoots the main-point values, so the line stays
"unfractured and mostly waveless" (§6.1) — a one-end pull eases off towards the middle
point and the far half stays put, where a quadratic through 3 points would swing back
by 12 %; it is C¹, so there is no kink at the middle point;
and it is symmetric under reversing the line, so mirrored genomes give mirrored lines.
Interpolating parameters rather than displacement samples makes a rigid genome move the
whole line rigidly (each line vertex is rotated about the pivot from its own position).

**Polyline samples (the paper's coefficients, §6.3).** Each line vertex's path is then
sampled at t = j/S, j = 1..S, from its own rest position: ``line_samples`` → (n, S, 3),
the 3·S coefficients c_i of eq. (4).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from . import libm
from .errors import EvolutionError
from .lines import ActiveLine

__all__ = ["MainPath", "Genome", "LineGeometry", "rotate", "mirror_point", "mirror_vector", "mirror_axial"]

PATH_TYPES = ("translation", "rigid")
GENOME_VERSION = 1


def _vec(x, what: str) -> tuple[float, float, float]:
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise EvolutionError(f"genome: {what} must be 3 finite numbers, got {x!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass(frozen=True)
class MainPath:
    """The path of one main point: T (translation, mesh units), ω (axis-angle, radians), c (pivot)."""

    kind: str = "translation"
    T: tuple[float, float, float] = (0.0, 0.0, 0.0)
    omega: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pivot: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in PATH_TYPES:
            raise EvolutionError(f"genome: unknown path type {self.kind!r} (expected {' or '.join(PATH_TYPES)})")
        object.__setattr__(self, "T", _vec(self.T, "T"))
        object.__setattr__(self, "omega", _vec(self.omega, "omega") if self.kind == "rigid" else (0.0, 0.0, 0.0))
        if self.kind == "rigid":
            if self.pivot is None:
                raise EvolutionError("genome: a rigid path needs a pivot")
            object.__setattr__(self, "pivot", _vec(self.pivot, "pivot"))
        else:
            object.__setattr__(self, "pivot", None)

    def to_json(self) -> dict:
        d: dict = {"type": self.kind, "T": list(self.T)}
        if self.kind == "rigid":
            d["omega"] = list(self.omega)
            d["pivot"] = list(self.pivot)
        return d

    @classmethod
    def from_json(cls, d: dict) -> "MainPath":
        if not isinstance(d, dict) or "type" not in d:
            raise EvolutionError(f"genome: a path must be an object with a 'type', got {d!r}")
        return cls(d["type"], d.get("T", (0, 0, 0)), d.get("omega", (0, 0, 0)), d.get("pivot"))

    def params(self, rest: np.ndarray) -> np.ndarray:
        """(9,) float64 [T, ω, c]; a translation's pivot is its main vertex `rest` (3,)."""
        c = rest if self.pivot is None else self.pivot
        return np.concatenate([self.T, self.omega, c]).astype(np.float64)

    def end(self, rest: np.ndarray) -> np.ndarray:
        """(3,) float64 p(1) for a point at rest position `rest`."""
        p = self.params(rest)
        return (rotate(p[3:6][None], (rest - p[6:9])[None])[0] + p[6:9] + p[0:3] - rest)

    def mirrored(self, normal: np.ndarray, origin: np.ndarray) -> "MainPath":
        """The path reflected in the plane through `origin` with unit `normal`."""
        T = mirror_vector(np.asarray(self.T), normal)
        if self.kind == "translation":
            return MainPath("translation", T)
        return MainPath("rigid", T, mirror_axial(np.asarray(self.omega), normal), mirror_point(np.asarray(self.pivot), normal, origin))


@dataclass(frozen=True)
class Genome:
    """Paths of the main points of one line; `samples` is the rig's S."""

    line: str
    paths: tuple[MainPath, ...]
    samples: int = 4

    def __post_init__(self) -> None:
        object.__setattr__(self, "paths", tuple(self.paths))
        if len(self.paths) not in (3, 4):
            raise EvolutionError(f"genome of line {self.line!r}: needs 3 (open) or 4 (closed) paths, got {len(self.paths)}")
        if int(self.samples) < 1:
            raise EvolutionError(f"genome of line {self.line!r}: samples must be >= 1, got {self.samples}")
        object.__setattr__(self, "samples", int(self.samples))

    def to_json(self) -> dict:
        return {"version": GENOME_VERSION, "line": self.line, "samples": self.samples, "paths": [p.to_json() for p in self.paths]}

    @classmethod
    def from_json(cls, d: dict) -> "Genome":
        if not isinstance(d, dict) or "paths" not in d or "line" not in d:
            raise EvolutionError(f"genome: expected an object with 'line' and 'paths', got {str(d)[:80]!r}")
        if int(d.get("version", 1)) > GENOME_VERSION:
            raise EvolutionError(f"genome: version {d['version']} is newer than this Mimesys ({GENOME_VERSION})")
        return cls(str(d["line"]), tuple(MainPath.from_json(p) for p in d["paths"]), int(d.get("samples", 4)))

    def dumps(self) -> str:
        return json.dumps(self.to_json(), sort_keys=True)

    @classmethod
    def loads(cls, text: str) -> "Genome":
        from runtime.limits import load_json

        return cls.from_json(load_json(text, "genome", EvolutionError))

    def with_paths(self, paths) -> "Genome":
        return Genome(self.line, tuple(paths), self.samples)


# ----------------------------------------------------------------------------- geometry


def rotate(omega: np.ndarray, u: np.ndarray) -> np.ndarray:
    """R(ω)·u by Rodrigues' formula; omega, u: (..., 3) broadcastable, radians → (..., 3) float64.
    (The same bits on every CPU: `evolution.libm`.)"""
    omega = np.asarray(omega, np.float64)
    u = np.asarray(u, np.float64)
    theta = np.asarray(libm.norm3(omega))[..., None]
    k = omega / np.where(theta > 1e-300, theta, 1.0)
    cos, sin = libm.cos(theta), libm.sin(theta)
    kdu = np.asarray(libm.dot3(k, u))[..., None]
    return u * cos + np.cross(k, u) * sin + k * kdu * (1.0 - cos)


def mirror_vector(t: np.ndarray, normal: np.ndarray) -> np.ndarray:
    return t - 2.0 * libm.dot3(t, normal) * normal


def mirror_point(x: np.ndarray, normal: np.ndarray, origin: np.ndarray) -> np.ndarray:
    return x - 2.0 * libm.dot3(x - origin, normal) * normal


def mirror_axial(omega: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """A rotation vector under reflection: M R(ω) M = R(−M ω) (ω is an axial vector)."""
    return -mirror_vector(omega, normal)


@dataclass(eq=False)
class LineGeometry:
    """What interpolation and sampling need of a line: rest positions and the PCHIP set-up.

    rest  : (n, 3) float64 rest positions of the line vertices
    knots : (k+1,) float64 arc lengths of the main points (closed lines: + L, the wrap-around)
    """

    line: ActiveLine
    rest: np.ndarray
    d_max: float
    knots: np.ndarray = field(init=False)
    _seg: np.ndarray = field(init=False, repr=False)
    _basis: np.ndarray = field(init=False, repr=False)

    @classmethod
    def of(cls, mesh, line: ActiveLine) -> "LineGeometry":
        return cls(line, mesh.vertices[line.vertices].astype(np.float64), float(mesh.d_max))

    def __post_init__(self) -> None:
        line = self.line
        x = line.arc[line.main]
        if line.closed:
            x = np.concatenate([x, [line.length]])
        self.knots = x
        s = line.arc
        seg = np.clip(np.searchsorted(x, s, side="right") - 1, 0, len(x) - 2)
        h = np.diff(x)[seg]
        t = (s - x[seg]) / h
        t2, t3 = t * t, t * t * t
        # Hermite basis h00, h10·h, h01, h11·h per line vertex
        self._basis = np.stack([2 * t3 - 3 * t2 + 1, (t3 - 2 * t2 + t) * h, -2 * t3 + 3 * t2, (t3 - t2) * h], axis=1)
        self._seg = seg

    @property
    def main_rest(self) -> np.ndarray:
        """(k, 3) rest positions of the main points."""
        return self.rest[self.line.main]

    def _slopes(self, y: np.ndarray) -> np.ndarray:
        """(K, D) Fritsch–Carlson derivatives at the knots for node values y (K, D)."""
        h = np.diff(self.knots)[:, None]
        delta = np.diff(y, axis=0) / h
        d = np.zeros_like(y)
        if self.line.closed:  # periodic: the node before knot 0 is knot K-2 (K-1 repeats 0)
            dl = np.concatenate([delta[-1:], delta], axis=0)  # left slope at nodes 0..K-1
            hl = np.concatenate([h[-1:], h], axis=0)
            dr = np.concatenate([delta, delta[:1]], axis=0)  # right slope
            hr = np.concatenate([h, h[:1]], axis=0)
            d = _harmonic(dl, dr, hl, hr)
        else:
            d[1:-1] = _harmonic(delta[:-1], delta[1:], h[:-1], h[1:])
            d[0] = _end_slope(h[0], h[1], delta[0], delta[1])
            d[-1] = _end_slope(h[-1], h[-2], delta[-1], delta[-2])
        return d

    def interpolate(self, y: np.ndarray) -> np.ndarray:
        """(n, D) values at every line vertex from main-point values y (k, D)."""
        y = np.asarray(y, np.float64)
        if self.line.closed:
            y = np.concatenate([y, y[:1]], axis=0)
        d = self._slopes(y)
        s, b = self._seg, self._basis
        return b[:, 0:1] * y[s] + b[:, 1:2] * d[s] + b[:, 2:3] * y[s + 1] + b[:, 3:4] * d[s + 1]

    def line_params(self, genome: Genome) -> np.ndarray:
        """(n, 9) float64 interpolated [T, ω, c] per line vertex."""
        if len(genome.paths) != self.line.n_main:
            raise EvolutionError(
                f"genome for line {genome.line!r} has {len(genome.paths)} paths but line {self.line.name!r} "
                f"has {self.line.n_main} main points"
            )
        main = self.main_rest
        y = np.stack([p.params(main[k]) for k, p in enumerate(genome.paths)])
        return self.interpolate(y)

    def line_samples(self, genome: Genome) -> np.ndarray:
        """(n, S, 3) float64 polyline samples p_i(j/S), j = 1..S, of every line vertex (mesh units)."""
        p = self.line_params(genome)
        S = genome.samples
        t = (np.arange(1, S + 1, dtype=np.float64) / S)[None, :, None]  # (1, S, 1)
        T, w, c = p[:, None, 0:3], p[:, None, 3:6], p[:, None, 6:9]
        rel = (self.rest - p[:, 6:9])[:, None, :]
        if not np.any(w):
            return np.broadcast_to(t * T, (len(p), S, 3)).copy()
        return rotate(t * w, rel) + c + t * T - self.rest[:, None, :]


def _harmonic(dl: np.ndarray, dr: np.ndarray, hl: np.ndarray, hr: np.ndarray) -> np.ndarray:
    """Fritsch–Carlson interior slope from the left/right secants dl, dr over spans hl, hr."""
    w1 = 2 * hr + hl
    w2 = hr + 2 * hl
    same = (dl * dr) > 0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # tiny secants: the mean tends to 0
        d = (w1 + w2) / (w1 / dl + w2 / dr)
    return np.where(same, d, 0.0)


def _end_slope(h0, h1, d0, d1) -> np.ndarray:
    """One-sided three-point end slope, limited to keep the interpolant shape-preserving."""
    d = ((2 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
    d = np.where(np.sign(d) != np.sign(d0), 0.0, d)
    return np.where((np.sign(d0) != np.sign(d1)) & (np.abs(d) > 3 * np.abs(d0)), 3 * d0, d)
