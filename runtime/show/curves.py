"""Response curves and the deadzone of a mapping entry, vectorised over all entries.

Curves act on a normalised input u in [0, 1] (after `range`) and give the
curve's value, usually also in [0, 1]:

* ``linear``      y = u
* ``smoothstep``  y = 3u² − 2u³
* ``gamma:G``     y = u^G  (G > 0; G > 1 is slow at first, G < 1 fast)
* ``points:x0,y0;x1,y1;...``  piecewise linear through the points (x strictly
  increasing, at least two), constant beyond the first and last point.

Deadzone d in [0, 1): y = 0 for u ≤ d, else (u − d) / (1 − d), so the curve
still reaches 1 at the top of the range and nothing jumps at the threshold.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

__all__ = ["SpecError", "Curve", "parse_curve", "CurveBank", "deadzone"]


class SpecError(ValueError):
    """A malformed curve or filter spec; offset indexes the spec string."""

    def __init__(self, offset: int, message: str) -> None:
        super().__init__(message)
        self.offset = offset
        self.message = message


class Curve(NamedTuple):
    kind: str                      # linear | smoothstep | gamma | points
    gamma: float = 1.0
    points: tuple = ()             # ((x0, y0), (x1, y1), ...)


CURVE_FORMS = "linear, smoothstep, gamma:G or points:x0,y0;x1,y1;..."


def _number(text: str, offset: int, what: str) -> float:
    s = text.strip()
    try:
        v = float(s)
    except ValueError:
        raise SpecError(offset + (len(text) - len(text.lstrip())), f"{what} {s!r} is not a number") from None
    if not math.isfinite(v):
        raise SpecError(offset, f"{what} {s!r} must be finite")
    return v


def parse_curve(spec: str) -> Curve:
    """A curve spec string -> Curve. Raises SpecError(offset, message)."""
    if not isinstance(spec, str):
        raise SpecError(0, f"a curve is a string ({CURVE_FORMS}), got {type(spec).__name__}")
    kind, sep, arg = spec.partition(":")
    k = kind.strip()
    if k in ("linear", "smoothstep") and not sep:
        return Curve(k)
    if k == "gamma" and sep:
        g = _number(arg, len(kind) + 1, "gamma")
        if g <= 0:
            raise SpecError(len(kind) + 1, f"gamma must be > 0, got {g:g}")
        return Curve("gamma", gamma=g)
    if k == "points" and sep:
        pts = []
        at = len(kind) + 1
        for chunk in arg.split(";"):
            if chunk.strip() == "" and pts:
                at += len(chunk) + 1
                continue  # a trailing ';'
            xs, comma, ys = chunk.partition(",")
            if not comma:
                raise SpecError(at, f"points: expected 'x,y', got {chunk.strip()!r}")
            x = _number(xs, at, "points: x")
            y = _number(ys, at + len(xs) + 1, "points: y")
            if pts and x <= pts[-1][0]:
                raise SpecError(at, f"points: x must increase strictly ({x:g} after {pts[-1][0]:g})")
            pts.append((x, y))
            at += len(chunk) + 1
        if len(pts) < 2:
            raise SpecError(len(kind) + 1, "points: needs at least two points x0,y0;x1,y1")
        return Curve("points", points=tuple(pts))
    near = " (did you mean gamma:G?)" if k == "gamma" else " (points:x0,y0;x1,y1;...)" if k == "points" else ""
    raise SpecError(0, f"unknown curve {spec!r}{near} (expected {CURVE_FORMS})")


def deadzone(u: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(n,) deadzone of u in [0, 1] with per-entry d in [0, 1): 0 up to d, then linear to 1."""
    return np.maximum(u - d, 0.0) / (1.0 - d)


class CurveBank:
    """All entries' curves, applied in a few numpy calls per frame.

    curves : one Curve per entry (n entries). `apply(u)` maps (n,) -> (n,).
    """

    def __init__(self, curves: Sequence[Curve]) -> None:
        kinds = np.array([c.kind for c in curves], dtype=object)
        self.n = len(curves)
        self.smooth = np.flatnonzero(kinds == "smoothstep")
        self.gamma_idx = np.flatnonzero(kinds == "gamma")
        self.gamma = np.array([curves[i].gamma for i in self.gamma_idx], dtype=np.float64)
        self.points_idx = np.flatnonzero(kinds == "points")
        if len(self.points_idx):
            width = max(len(curves[i].points) for i in self.points_idx)
            xs = np.empty((len(self.points_idx), width))
            ys = np.empty_like(xs)
            last = np.empty(len(self.points_idx), dtype=np.int64)
            for r, i in enumerate(self.points_idx):
                p = np.asarray(curves[i].points, dtype=np.float64)
                xs[r, :len(p)], ys[r, :len(p)] = p[:, 0], p[:, 1]
                xs[r, len(p):], ys[r, len(p):] = p[-1, 0], p[-1, 1]  # pad with the last point
                last[r] = len(p) - 2  # the last segment's index
            self.xs, self.ys, self.last = xs, ys, last
            self.rows = np.arange(len(self.points_idx))

    def apply(self, u: np.ndarray) -> np.ndarray:
        y = u.copy()
        if len(self.smooth):
            s = u[self.smooth]
            y[self.smooth] = s * s * (3.0 - 2.0 * s)
        if len(self.gamma_idx):
            y[self.gamma_idx] = np.power(u[self.gamma_idx], self.gamma)
        if len(self.points_idx):
            x = u[self.points_idx]
            # segment j: the number of knots at or left of x, minus one, kept to a real segment
            j = np.clip((self.xs <= x[:, None]).sum(axis=1) - 1, 0, self.last)
            x0, x1 = self.xs[self.rows, j], self.xs[self.rows, j + 1]
            y0, y1 = self.ys[self.rows, j], self.ys[self.rows, j + 1]
            t = np.clip((x - x0) / (x1 - x0), 0.0, 1.0)
            y[self.points_idx] = y0 + t * (y1 - y0)
        return y
