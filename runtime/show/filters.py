"""Per-entry smoothing filters, vectorised over all entries of a mapping.

* ``one_euro:min_cutoff=F,beta=B,d_cutoff=D`` — the 1€ filter of Casiez,
  Roussel and Vogel (CHI 2012). With Te the time since the previous sample (s)
  and α(fc) = 1 / (1 + τ/Te), τ = 1 / (2π fc):

      dx  = (x_i − x̂_{i−1}) / Te
      ê_i = α(d_cutoff)·dx + (1 − α(d_cutoff))·ê_{i−1}
      fc  = min_cutoff + β·|ê_i|
      x̂_i = α(fc)·x_i + (1 − α(fc))·x̂_{i−1}

  The first sample initialises x̂ = x, ê = 0. Defaults: min_cutoff 1 Hz, β 0,
  d_cutoff 1 Hz (the paper's). The derivative uses the previous *filtered*
  value, as the paper and the authors' current reference code do.
* ``ema:alpha=A`` — x̂_i = A·x_i + (1 − A)·x̂_{i−1}, once per new sample.
* ``none`` — x̂_i = x_i.

Te comes from sample timestamps (ns, the newest sample among the channels an
entry reads), never from the frame clock, so a replay on a virtual clock filters
exactly as the live show did.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from .curves import SpecError

__all__ = ["Filter", "parse_filter", "FilterBank", "one_euro_alpha", "FILTER_FORMS"]

FILTER_FORMS = "one_euro:min_cutoff=F,beta=B,d_cutoff=D, ema:alpha=A or none"
_ONE_EURO = {"min_cutoff": 1.0, "beta": 0.0, "d_cutoff": 1.0}
_NO_TIME = np.iinfo(np.int64).min  # t_last of an entry without a sample time


class Filter(NamedTuple):
    kind: str                   # none | ema | one_euro
    min_cutoff: float = 1.0     # Hz
    beta: float = 0.0           # 1/(unit/s)
    d_cutoff: float = 1.0       # Hz
    alpha: float = 1.0          # ema


def _params(arg: str, at: int, allowed: dict) -> dict:
    out = {}
    if not arg.strip():
        return out
    for chunk in arg.split(","):
        key, eq, value = chunk.partition("=")
        k = key.strip()
        if not eq:
            raise SpecError(at, f"expected name=value, got {chunk.strip()!r}")
        if k not in allowed:
            raise SpecError(at, f"unknown parameter {k!r} (expected {', '.join(allowed)})")
        if k in out:
            raise SpecError(at, f"parameter {k!r} given twice")
        try:
            v = float(value)
        except ValueError:
            raise SpecError(at + len(key) + 1, f"{k} = {value.strip()!r} is not a number") from None
        if not math.isfinite(v):
            raise SpecError(at + len(key) + 1, f"{k} must be finite")
        out[k] = v
        at += len(chunk) + 1
    return out


def parse_filter(spec: str) -> Filter:
    """A filter spec string -> Filter. Raises SpecError(offset, message)."""
    if not isinstance(spec, str):
        raise SpecError(0, f"a filter is a string ({FILTER_FORMS}), got {type(spec).__name__}")
    kind, sep, arg = spec.partition(":")
    k = kind.strip()
    at = len(kind) + 1
    if k == "none" and not arg.strip():
        return Filter("none")
    if k == "one_euro":
        p = {**_ONE_EURO, **_params(arg, at, _ONE_EURO)}
        if p["min_cutoff"] <= 0:
            raise SpecError(at, f"min_cutoff must be > 0 Hz, got {p['min_cutoff']:g}")
        if p["d_cutoff"] <= 0:
            raise SpecError(at, f"d_cutoff must be > 0 Hz, got {p['d_cutoff']:g}")
        if p["beta"] < 0:
            raise SpecError(at, f"beta must be >= 0, got {p['beta']:g}")
        return Filter("one_euro", p["min_cutoff"], p["beta"], p["d_cutoff"])
    if k == "ema":
        p = _params(arg, at, {"alpha": None})
        if "alpha" not in p:
            raise SpecError(0, "ema needs alpha: ema:alpha=A with 0 < A <= 1")
        if not 0 < p["alpha"] <= 1:
            raise SpecError(at, f"alpha must be in (0, 1], got {p['alpha']:g}")
        return Filter("ema", alpha=p["alpha"])
    raise SpecError(0, f"unknown filter {spec!r} (expected {FILTER_FORMS})")


def one_euro_alpha(cutoff: np.ndarray, te: np.ndarray) -> np.ndarray:
    """α = 1 / (1 + τ/Te) with τ = 1/(2π·cutoff); cutoff in Hz, te in s."""
    tau = 1.0 / (2.0 * math.pi * cutoff)
    return 1.0 / (1.0 + tau / te)


class FilterBank:
    """The filter state of n entries: x̂ (n,), ê (n,), last sample time (n,) int64 ns.

    `update(upd, x, t_ns, first)` advances the entries where `upd` (n,) is set
    with their inputs `x` (n,) at sample times `t_ns` (n,) int64; entries
    marked `first` (n,) — and any that never started — (re)start with x̂ = x,
    ê = 0. `value` is x̂ (NaN before the first sample). An entry that is not
    restarting must have t_ns > its previous time (Te > 0).
    """

    def __init__(self, filters: Sequence[Filter]) -> None:
        n = len(filters)
        kinds = np.array([f.kind for f in filters], dtype=object)
        self.n = n
        self.euro = np.flatnonzero(kinds == "one_euro")
        self.ema = np.flatnonzero(kinds == "ema")
        self.plain = np.flatnonzero(kinds == "none")
        pick = lambda idx, attr: np.array([getattr(filters[i], attr) for i in idx], dtype=np.float64)  # noqa: E731
        self.min_cutoff = pick(self.euro, "min_cutoff")
        self.beta = pick(self.euro, "beta")
        self.d_cutoff = pick(self.euro, "d_cutoff")
        self.alpha = pick(self.ema, "alpha")
        self.reset()

    def reset(self) -> None:
        self.value = np.full(self.n, np.nan)
        self.dx = np.zeros(self.n)
        self.t_last = np.full(self.n, _NO_TIME, dtype=np.int64)
        self.started = np.zeros(self.n, dtype=bool)

    def update(self, upd: np.ndarray, x: np.ndarray, t_ns: np.ndarray, first: np.ndarray) -> None:
        # restart also where no sample time is known yet (started by a fresh() switch without samples)
        first = first | ~self.started | (self.t_last == _NO_TIME)
        go = upd & ~first
        if len(self.euro):
            m = go[self.euro]
            if m.any():
                sel = self.euro if m.all() else self.euro[m]
                mc, beta, dc = (a if m.all() else a[m] for a in (self.min_cutoff, self.beta, self.d_cutoff))
                te = (t_ns[sel] - self.t_last[sel]) / 1e9
                prev = self.value[sel]
                xs = x[sel]
                ad = one_euro_alpha(dc, te)
                edx = ad * ((xs - prev) / te) + (1.0 - ad) * self.dx[sel]
                a = one_euro_alpha(mc + beta * np.abs(edx), te)
                self.value[sel] = a * xs + (1.0 - a) * prev
                self.dx[sel] = edx
        if len(self.ema):
            m = go[self.ema]
            if m.any():
                sel, a = self.ema[m], self.alpha[m]
                self.value[sel] = a * x[sel] + (1.0 - a) * self.value[sel]
        if len(self.plain):
            sel = self.plain[go[self.plain]]
            self.value[sel] = x[sel]
        init = upd & first
        if init.any():
            self.value[init] = x[init]
            self.dx[init] = 0.0
        self.t_last[upd] = t_ns[upd]
        self.started |= upd
