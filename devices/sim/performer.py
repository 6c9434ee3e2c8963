"""Synthetic performers: deterministic, seeded channel values as functions of time.

`Performer(kind, seed, noise).values(t)` gives ``{channel: float}`` at time `t`
(seconds since start): smooth sines of per-channel frequency and phase drawn
from the seed, plus seeded Gaussian noise. Kinds: glove (5DT channel names),
tracker (three stations, metres and a unit quaternion each: s1 on the head, s2 and s3 on the
left and right wrists, hanging at y ~ 1.0 and now and then raised, held out or rolled), face (the 52 ARKit shapes),
voice (an audio input's channels, `devices.voice.visemes.channels`: a speaker saying seeded
syllables, `SYLLABLE_S` each, a vowel opening and closing as sin², and a pause every few seconds).
"""

from __future__ import annotations

import math
import random

from ..decoders.fivedt import CLASSIC_CHANNELS
from ..decoders.osc import ARKIT52
from ..voice.visemes import VISEMES, VOWELS
from ..voice.visemes import channels as voice_channels

KINDS = {
    "glove": list(CLASSIC_CHANNELS),
    "tracker": [f"s{n}.{c}" for n in (1, 2, 3) for c in ("x", "y", "z", "qw", "qx", "qy", "qz")],
    "face": list(ARKIT52),
    "voice": voice_channels(),
}
HEAD_CHANNELS = 7   # the tracker's station 1 (its head sensor)
SYLLABLE_S = 0.25
PHRASE = 8          # syllables said, then as long a pause


def _mul(a, b):
    """Hamilton product of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _axis(angle: float, axis: int):
    q = [math.cos(angle / 2), 0.0, 0.0, 0.0]
    q[1 + axis] = math.sin(angle / 2)
    return tuple(q)


def polhemus_quaternion(yaw: float, pitch: float, roll: float = 0.0) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a FASTRAK or Flock station turned by azimuth `yaw` about Z, elevation `pitch`
    about Y and `roll` about X (radians; R = Rz(yaw)·Ry(pitch)·Rx(roll))."""
    return _mul(_mul(_axis(yaw, 2), _axis(pitch, 1)), _axis(roll, 0))


def unity_quaternion(yaw: float, pitch: float, roll: float = 0.0) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the same kind of head pose for a VMC bone (Unity, Y up): yaw about Y, pitch
    about X, roll about Z (R = Ry(yaw)·Rx(pitch)·Rz(roll), Unity's eulerAngles order)."""
    w, x, y, z = _mul(_mul(_axis(yaw, 1), _axis(pitch, 0)), _axis(roll, 2))
    return x, y, z, w


class Performer:
    def __init__(self, kind: str, seed: int = 0, noise: float = 0.0) -> None:
        if kind not in KINDS:
            raise ValueError(f"sim://{kind}: expected one of {', '.join('sim://' + k for k in KINDS)}")
        self.kind = kind
        self.channels = KINDS[kind]
        rng = random.Random(f"{kind}:{seed}")
        drawn = self.channels[:HEAD_CHANNELS] if kind == "tracker" else self.channels
        self.freq = [rng.uniform(0.1, 0.8) for _ in drawn]
        self.phase = [rng.uniform(0, 2 * math.pi) for _ in drawn]
        if kind == "tracker":  # the wrists from a generator of their own: station 1 moves as it always did
            wrists = random.Random(f"{kind}:{seed}:wrists")
            self.freq += [wrists.uniform(0.2, 0.5) for _ in self.channels[HEAD_CHANNELS:]]  # 2-5 s a swing
            self.phase += [wrists.uniform(0, 2 * math.pi) for _ in self.channels[HEAD_CHANNELS:]]
        self.noise = noise
        self.rng = random.Random(seed)
        self.rng_seed = seed

    def angles(self, t: float) -> tuple[float, float, float]:
        """A tracker's (yaw, pitch, roll) in radians at `t`, noise left out (the pose its quaternion encodes)."""
        w = [math.sin(2 * math.pi * f * t + p) for f, p in zip(self.freq[3:6], self.phase[3:6])]
        return 0.8 * w[0], 0.3 * w[1], 0.3 * w[2]

    def voice(self, t: float) -> dict[str, float]:
        """The voice's channels at `t`: syllable k = floor(t / SYLLABLE_S) says vowel VOWELS[hash] at
        ``sin²(π·phase)`` of its length, silent in every second phrase's worth of syllables."""
        k = int(t // SYLLABLE_S)
        phase = t / SYLLABLE_S - k
        speaking = (k // PHRASE) % 2 == 0
        rng = random.Random(f"voice:{self.rng_seed}:{k}")
        vowel = VOWELS[rng.randrange(len(VOWELS))]
        openness = math.sin(math.pi * phase) ** 2 if speaking else 0.0
        out = {f"viseme_{v}": 0.0 for v in VISEMES}
        out[f"viseme_{vowel}"] = openness
        out["viseme_sil"] = 1.0 - openness
        out["level"] = -120.0 if openness <= 0.0 else max(-120.0, -50.0 + 26.0 * openness)
        out["voiced"] = 1.0 if openness > 0.05 else 0.0
        return out

    def values(self, t: float) -> dict[str, float]:
        if self.kind == "voice":
            return self.voice(t)
        w = [math.sin(2 * math.pi * f * t + p) for f, p in zip(self.freq, self.phase)]
        if self.noise:
            w = [v + self.rng.gauss(0.0, self.noise) for v in w]
        if self.kind == "glove":
            vals = [min(1.0, max(0.0, 0.5 + 0.5 * v)) for v in w[:5]] + [90 + 60 * w[5], 90 + 60 * w[6]]
        elif self.kind == "tracker":
            pos = [0.3 * w[0], 1.5 + 0.1 * w[1], 0.3 * w[2]]
            vals = pos + list(polhemus_quaternion(0.8 * w[3], 0.3 * w[4], 0.3 * w[5]))
            for side, u in ((1.0, w[7:14]), (-1.0, w[14:21])):  # left wrist (s2), right wrist (s3)
                pos = [side * (0.3 + 0.2 * max(0.0, u[0]) ** 2), 1.0 + 0.45 * max(0.0, u[1]) ** 2, 0.3 + 0.12 * u[2]]
                vals += pos + list(polhemus_quaternion(0.2 * u[3], 0.2 * u[4], side * 0.9 * u[5]))
        else:
            vals = [min(1.0, max(0.0, 0.5 + 0.5 * v)) for v in w]
        return dict(zip(self.channels, vals))
