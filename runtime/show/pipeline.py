"""From one snapshot to the frame's weights: mapping, mirror, expressions, director overrides, clamps.

The same pipeline runs live (`Show`) and in replays (`takes.replay_weights`):
everything it reads is in the snapshot. Director messages and window keys
enter the store as channels of the aliases ``control`` and ``window`` (and so
the take), never as side effects:

* ``control.mute.ALIAS`` > 0: the device ALIAS counts as lost (its motions
  release as if it were unplugged);
* ``control.motion.NAME`` = w >= 0: the motion is held at w; a negative value
  hands it back to the mapping with **soft takeover**: it stays at the held
  value until the mapped value reaches or crosses it (a fader picks up where
  the director left the motion, it does not jump);
* ``control.expression.NAME`` and ``window.key.K``: expression triggers.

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


class MotionOverrides:
    """Director overrides of single motions, with soft takeover on hand-back."""

    def __init__(self, names: list[str]):
        self.channels = [f"{CONTROL}.motion.{n}" for n in names]
        self.held = np.full(len(names), np.nan)     # value held by an override or a pending takeover
        self.side = np.zeros(len(names))            # sign of (mapped - held) at hand-back; 0 = overriding
        self.seq = np.full(len(names), -1, np.int64)

    def __call__(self, snap, w: np.ndarray) -> None:
        values = snap.values
        for k, ch in enumerate(self.channels):
            e = values.get(ch)
            if e is not None and e.seq != self.seq[k]:
                self.seq[k] = e.seq
                v = float(e.value) if isinstance(e.value, (int, float)) else np.nan
                if not np.isfinite(v):
                    continue
                if v >= 0:
                    self.held[k], self.side[k] = v, 0.0
                elif np.isfinite(self.held[k]):  # hand back: take over once the mapping reaches it
                    d = w[k] - self.held[k]
                    self.side[k] = np.sign(d) if abs(d) > 1e-3 else np.nan
        active = np.flatnonzero(np.isfinite(self.held))
        for k in active:
            s = self.side[k]
            if s != s or (s != 0 and np.sign(w[k] - self.held[k]) != s):  # reached or crossed: released
                self.held[k], self.side[k] = np.nan, 0.0
                continue
            w[k] = self.held[k]

    def active(self) -> dict[int, float]:
        return {int(k): float(self.held[k]) for k in np.flatnonzero(np.isfinite(self.held))}


class WeightPipeline:
    """mapping → (mirror) → expressions → overrides → the motions' clamps. One per show or replay."""

    def __init__(self, mapping, names: list[str], clamps=None, mirror: bool = False):
        self.mapping = mapping
        self.names = list(names)
        self.state = mapping.state()
        self.expressions = ExpressionLayer(parse_expressions(mapping), self.names)
        self.overrides = MotionOverrides(self.names)
        self.mirror = mirror
        self.perm = mirror_permutation(self.names) if mirror else None
        c = np.asarray(clamps if clamps is not None else [(0.0, 1.0)] * len(self.names), np.float64)
        self.lo, self.hi = c[:, 0], c[:, 1]

    @property
    def nonfinite(self) -> int:
        return int(self.state.nonfinite)

    def muted(self, snap) -> frozenset:
        prefix = f"{CONTROL}.mute."
        out = set()
        for name, e in snap.values.items():
            if name.startswith(prefix) and isinstance(e.value, (int, float)) and e.value > 0:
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
        self.overrides(snap, w)
        np.nan_to_num(w, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
        np.clip(w, self.lo, self.hi, out=w)
        return w
