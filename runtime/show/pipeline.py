"""From one snapshot to the frame's weights: mapping, mirror, expressions, director overrides, clamps.

The same pipeline runs live (`Show`) and in replays (`takes.replay_weights`):
everything it reads is in the snapshot. Director messages and window keys
enter the store as channels of the aliases ``control`` and ``window`` (and so
the take), never as side effects:

* ``control.mute.ALIAS`` > 0: the device ALIAS counts as lost (its motions
  release as if it were unplugged);
* ``control.motion.NAME`` = w >= 0: the motion is held at w; a negative value
  hands it back to the mapping by the kind of its input (`handback`): **soft
  takeover** for absolute controls (MIDI, HID, ``takeover = "soft"``): it stays
  at the held value until the mapped value reaches or crosses it (a fader picks
  up where the director left the motion, it does not jump); an **ease** of the
  entry's ``release`` seconds back to the live value for everything else (a
  face, a glove, a tracker moves by itself: waiting for it to cross would freeze it);
* ``control.neutral`` > 0: every motion eases to rest and stays there until 0 (`Neutral`);
* ``control.expression.NAME`` (every expression, whatever its own trigger) and
  ``window.key.K``: expression triggers.

A mapping reload goes on from the running pipeline (`WeightPipeline.carry`).

``mirror`` swaps left and right motions of the mapped weights (a performer
facing the camera), before expressions, which are presets of the character.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

from .expressions import ExpressionLayer, parse_expressions

CONTROL = "control"
WINDOW = "window"
_SIDES = [(re.compile(a), b) for a, b in (
    (r"Left", "Right"), (r"Right", "Left"), (r"left", "right"), (r"right", "left"),
    (r"_L\b", "_R"), (r"_R\b", "_L"), (r"_l\b", "_r"), (r"_r\b", "_l"))]


def mirror_permutation(names: list[str]) -> np.ndarray:
    """perm with w_mirrored = w[perm]: each left motion takes its right twin's weight and back."""
    index = {n: k for k, n in enumerate(names)}
    perm = np.arange(len(names))
    for k, n in enumerate(names):
        for rx, other in _SIDES:
            twin = rx.sub(other, n)
            if twin != n and twin in index:
                perm[k] = index[twin]
                break
    return perm


DEFAULT_RELEASE = 0.3
"""Seconds a motion without a mapping entry takes to ease (hand-back, neutral): the entries' default."""
SOFT_SCHEMES = ("midi", "hid")
"""Devices whose channels are absolute controls (faders, knobs, axes): a hand-back waits for them."""


def _smoothstep(tau):
    return tau * tau * (3.0 - 2.0 * tau)


def handback(mapping, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(soft (K,) bool, release (K,) s) per motion: how a director's hand-back returns it to its input.

    Soft takeover where the entry says ``takeover = "soft"`` or reads only absolute controls (MIDI,
    HID devices); an ease over the entry's ``release`` for everything else (face, glove, tracker,
    replays) and for motions without an entry."""
    soft = np.zeros(len(names), dtype=bool)
    release = np.full(len(names), DEFAULT_RELEASE)
    for e in mapping.entries:
        release[e.motion] = e.release
        if e.takeover is not None:
            soft[e.motion] = e.takeover == "soft"
            continue
        schemes = {mapping.devices.get(r.split(".", 1)[0], "").split("://", 1)[0].lower() for r in e.refs}
        soft[e.motion] = bool(schemes) and schemes <= set(SOFT_SCHEMES)
    return soft, release


class MotionOverrides:
    """Director overrides of single motions; a hand-back returns each motion to the live value by its
    input's kind: soft takeover (held until the mapped value reaches or crosses the held one: a fader
    picks up where the director left the motion) or an ease of `release` seconds (smoothstep in
    time, from the held value to the moving live one; exact at the hand-back sample's stamp + release).

    soft : (K,) bool, release : (K,) seconds (see `handback`)."""

    def __init__(self, names: list[str], soft=None, release=None):
        n = len(names)
        self.channels = [f"{CONTROL}.motion.{n}" for n in names]
        self.held = np.full(n, np.nan)     # value held by an override, a pending takeover or an ease's start
        self.side = np.zeros(n)            # soft: sign of (mapped - held) at hand-back; 0 = overriding
        self.ease_t0 = np.full(n, np.nan)  # ease: the hand-back's time (s); NaN = not easing
        self.seq = np.full(n, -1, np.int64)
        self.soft = np.ones(n, dtype=bool) if soft is None else np.asarray(soft, dtype=bool)
        self.release = np.full(n, DEFAULT_RELEASE) if release is None else np.asarray(release, np.float64)

    def carry(self, old: "MotionOverrides") -> None:
        """Overrides, pending takeovers and eases go on through a mapping reload (same library)."""
        for name in ("held", "side", "ease_t0", "seq"):
            setattr(self, name, getattr(old, name).copy())

    def __call__(self, snap, w: np.ndarray, t: float | None = None) -> None:
        t = snap.taken_ns / 1e9 if t is None else t
        values = snap.values
        for k, ch in enumerate(self.channels):
            e = values.get(ch)
            if e is not None and e.seq != self.seq[k]:
                self.seq[k] = e.seq
                v = float(e.value) if isinstance(e.value, (int, float)) else np.nan
                if not np.isfinite(v):
                    continue
                if v >= 0:
                    self.held[k], self.side[k], self.ease_t0[k] = v, 0.0, np.nan
                elif np.isfinite(self.held[k]) and self.side[k] == 0 and not np.isfinite(self.ease_t0[k]):
                    if self.soft[k]:  # hand back: take over once the mapping reaches it
                        d = w[k] - self.held[k]
                        self.side[k] = np.sign(d) if abs(d) > 1e-3 else np.nan
                    else:             # hand back: ease to the live value from the sample's stamp on
                        self.ease_t0[k] = e.host_ns / 1e9
        active = np.flatnonzero(np.isfinite(self.held))
        for k in active:
            t0 = self.ease_t0[k]
            if t0 == t0:
                r = self.release[k]
                tau = 1.0 if r <= 0 else min(max((t - t0) / r, 0.0), 1.0)
                if tau >= 1.0:
                    self.held[k], self.ease_t0[k] = np.nan, np.nan
                else:
                    w[k] = self.held[k] + (w[k] - self.held[k]) * _smoothstep(tau)
                continue
            s = self.side[k]
            if s != s or (s != 0 and np.sign(w[k] - self.held[k]) != s):  # reached or crossed: released
                self.held[k], self.side[k] = np.nan, 0.0
                continue
            w[k] = self.held[k]

    def active(self) -> dict[int, float]:
        """Motions held by the director or on their way back to the input, with the held value."""
        return {int(k): float(self.held[k]) for k in np.flatnonzero(np.isfinite(self.held))}


class Neutral:
    """``control.neutral`` > 0 (``/mimesys/neutral 1``, the panic button): every motion eases to rest
    over its release time (smoothstep in time, from the sample's stamp) and stays there until
    ``control.neutral`` is 0, when it eases back to the live weights the same way."""

    CHANNEL = f"{CONTROL}.neutral"

    def __init__(self, release: np.ndarray):
        self.release = np.asarray(release, np.float64)
        self.on = False
        self.t0: float | None = None    # the latest change (s); None: live, no ease in progress
        self.g0 = np.ones(len(self.release))  # the gain when it changed
        self.seq = -1

    def carry(self, old: "Neutral") -> None:
        self.on, self.t0, self.g0, self.seq = old.on, old.t0, old.g0.copy(), old.seq

    def gain(self, t: float) -> np.ndarray:
        """(K,) factor on the weights at time t: 1 live, 0 at rest."""
        if self.t0 is None:
            return np.ones(len(self.release))
        tau = np.ones(len(self.release))
        np.divide(t - self.t0, self.release, out=tau, where=self.release > 0)
        s = _smoothstep(np.clip(tau, 0.0, 1.0))
        return self.g0 * (1.0 - s) if self.on else self.g0 + (1.0 - self.g0) * s

    def __call__(self, snap, w: np.ndarray, t: float) -> None:
        e = snap.values.get(self.CHANNEL)
        if e is not None and e.seq != self.seq:
            self.seq = e.seq
            on = isinstance(e.value, (int, float)) and e.value > 0
            if on != self.on:
                at = e.host_ns / 1e9
                self.g0, self.t0, self.on = self.gain(at), at, on
        if self.t0 is None:
            return
        g = self.gain(t)
        if not self.on and (g >= 1.0).all():
            self.t0 = None  # back to live
            return
        w *= g


class WeightPipeline:
    """mapping → (mirror) → expressions → overrides → neutral → the motions' clamps. One per show or replay."""

    def __init__(self, mapping, names: list[str], clamps=None, mirror: bool = False):
        self.mapping = mapping
        self.names = list(names)
        self.state = mapping.state()
        self.expressions = ExpressionLayer(parse_expressions(mapping), self.names)
        soft, release = handback(mapping, self.names)
        self.overrides = MotionOverrides(self.names, soft, release)
        self.neutral = Neutral(release)
        self.mirror = mirror
        self.perm = mirror_permutation(self.names) if mirror else None
        c = np.asarray(clamps if clamps is not None else [(0.0, 1.0)] * len(self.names), np.float64)
        self.lo, self.hi = c[:, 0], c[:, 1]

    def carry(self, old: "WeightPipeline") -> list[str]:
        """Go on from `old` (the pipeline before a mapping reload), by name: each entry's filter and
        loss easing, expressions with their envelopes, overrides, pending takeovers, neutral.
        Returns the entries whose filter restarts (their input, range or filter kind changed)."""
        restarted = self.state.carry(old.state)
        self.expressions.carry(old.expressions)
        self.overrides.carry(old.overrides)
        self.neutral.carry(old.neutral)
        return restarted

    @property
    def nonfinite(self) -> int:
        return int(self.state.nonfinite)

    def reads(self) -> set[str]:
        """Every channel name this pipeline may read (the mapping's inputs and their other spellings,
        the expressions' triggers and cues, the overrides, neutral): what the store must never retire."""
        c = self.state._c
        out = set(c.leaf_names)
        for alt, parent, _ in c.fallback:
            out.update(n for n in (alt, parent) if n is not None)
        out.update(self.expressions.channel)
        out.update(n for n in self.expressions.cue if n is not None)
        out.update(self.overrides.channels)
        out.add(Neutral.CHANNEL)
        return out

    def muted(self, snap) -> frozenset:
        prefix = f"{CONTROL}.mute."
        out = set()
        values = snap.values
        for name in snap.channels(CONTROL):  # the control channels only, never every name held
            if name.startswith(prefix):
                e = values[name]
                if isinstance(e.value, (int, float)) and e.value > 0:
                    out.add(name[len(prefix):])
        return frozenset(out)

    def evaluate(self, snap) -> np.ndarray:
        """(K,) finite float64 weights of the frame whose snapshot is `snap`."""
        muted = self.muted(snap)
        if muted:
            snap = dataclasses.replace(snap, _lost=snap._lost | muted)
        w = self.state.evaluate(snap)
        if self.perm is not None:
            w = w[self.perm]
        t = snap.taken_ns / 1e9
        self.expressions(snap, w, t)
        self.overrides(snap, w, t)
        self.neutral(snap, w, t)
        np.nan_to_num(w, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
        np.clip(w, self.lo, self.hi, out=w)
        return w
