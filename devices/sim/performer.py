"""Synthetic performers: deterministic, seeded channel values as functions of time.

`Performer(kind, seed, noise).values(t)` gives ``{channel: float}`` at time `t`
(seconds since start): smooth sines of per-channel frequency and phase drawn
from the seed, plus seeded Gaussian noise. Kinds: glove (5DT channel names),
tracker (one station, metres and a unit quaternion), face (the 52 ARKit shapes).
"""

from __future__ import annotations

import math
import random

from ..decoders.fivedt import CLASSIC_CHANNELS
from ..decoders.osc import ARKIT52

KINDS = {
    "glove": list(CLASSIC_CHANNELS),
    "tracker": ["s1.x", "s1.y", "s1.z", "s1.qw", "s1.qx", "s1.qy", "s1.qz"],
    "face": list(ARKIT52),
}


def polhemus_quaternion(yaw: float, pitch: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a head turned by yaw (radians) about Z, then pitched about Y: a FASTRAK or
    Flock station's azimuth and elevation (R = Rz(yaw)·Ry(pitch))."""
    cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return cy * cp, -sy * sp, cy * sp, sy * cp


def unity_quaternion(yaw: float, pitch: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the same head pose for a VMC bone (Unity, Y up): yaw about Y, pitch about X
    (R = Ry(yaw)·Rx(pitch))."""
    cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return cy * sp, sy * cp, -sy * sp, cy * cp


class Performer:
    def __init__(self, kind: str, seed: int = 0, noise: float = 0.0) -> None:
        if kind not in KINDS:
            raise ValueError(f"sim://{kind}: expected one of {', '.join('sim://' + k for k in KINDS)}")
        self.kind = kind
        self.channels = KINDS[kind]
        rng = random.Random(f"{kind}:{seed}")
        self.freq = [rng.uniform(0.1, 0.8) for _ in self.channels]
        self.phase = [rng.uniform(0, 2 * math.pi) for _ in self.channels]
        self.noise = noise
        self.rng = random.Random(seed)

    def angles(self, t: float) -> tuple[float, float]:
        """A tracker's (yaw, pitch) in radians at `t`, noise left out (the pose its quaternion encodes)."""
        w = [math.sin(2 * math.pi * f * t + p) for f, p in zip(self.freq[3:5], self.phase[3:5])]
        return 0.8 * w[0], 0.3 * w[1]

    def values(self, t: float) -> dict[str, float]:
        w = [math.sin(2 * math.pi * f * t + p) for f, p in zip(self.freq, self.phase)]
        if self.noise:
            w = [v + self.rng.gauss(0.0, self.noise) for v in w]
        if self.kind == "glove":
            vals = [min(1.0, max(0.0, 0.5 + 0.5 * v)) for v in w[:5]] + [90 + 60 * w[5], 90 + 60 * w[6]]
        elif self.kind == "tracker":
            pos = [0.3 * w[0], 1.5 + 0.1 * w[1], 0.3 * w[2]]
            vals = pos + list(polhemus_quaternion(0.8 * w[3], 0.3 * w[4]))
        else:
            vals = [min(1.0, max(0.0, 0.5 + 0.5 * v)) for v in w]
        return dict(zip(self.channels, vals))
