"""The simulated body performer's tracker: the head sensor as before, the wrists beside it."""

from __future__ import annotations

import math
import random

from devices.sim.performer import Performer


def _head(seed: int, t: float) -> list[float]:
    """Station 1 from the equations: 7 frequencies then 7 phases drawn from Random('tracker:SEED'),
    positions 0.3·w, 1.5 + 0.1·w, 0.3·w and the quaternion Rz(0.8·w)·Ry(0.3·w)·Rx(0.3·w)."""
    rng = random.Random(f"tracker:{seed}")
    freq = [rng.uniform(0.1, 0.8) for _ in range(7)]
    phase = [rng.uniform(0, 2 * math.pi) for _ in range(7)]
    w = [math.sin(2 * math.pi * f * t + p) for f, p in zip(freq, phase)]
    yaw, pitch, roll = 0.8 * w[3], 0.3 * w[4], 0.3 * w[5]
    cy, sy, cp, sp, cr, sr = (f(a / 2) for a in (yaw, pitch, roll) for f in (math.cos, math.sin))
    quat = [cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr, cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr]
    return [0.3 * w[0], 1.5 + 0.1 * w[1], 0.3 * w[2]] + quat


def test_the_head_station_moves_as_it_did_before_the_wrists_were_added():
    """Catches wrist channels drawn from the head's generator (adding stations 2 and 3 would then change
    every take and test made with sim://tracker's station 1)."""
    p = Performer("tracker", 3)
    names = ("s1.x", "s1.y", "s1.z", "s1.qw", "s1.qx", "s1.qy", "s1.qz")
    for t in (0.0, 0.7, 3.1, 12.5):
        v = p.values(t)
        for name, want in zip(names, _head(3, t)):
            assert abs(v[name] - want) <= 1e-12, (name, t)


def test_the_wrists_hang_at_the_sides_and_now_and_then_rise_and_reach_out():
    """Catches wrists on the wrong side (station 2 is the left wrist, x > 0, as the mapping reads it),
    wrists that never move the gestures (never raised towards the wave, never out towards the point)
    or quaternions that are not unit."""
    p = Performer("tracker", 3)
    vals = [p.values(k / 10) for k in range(1200)]
    assert all(v["s2.x"] > 0.25 and v["s3.x"] < -0.25 for v in vals)
    for s in ("s2", "s3"):
        ys = [v[f"{s}.y"] for v in vals]
        assert min(ys) >= 1.0 - 1e-9 and max(ys) > 1.3          # the wave starts at 1.3 in mapping.toml
        assert max(abs(v[f"{s}.x"]) for v in vals) > 0.4        # the point starts at 0.4
        assert all(abs(sum(v[f"{s}.q{c}"] ** 2 for c in "wxyz") - 1.0) < 1e-12 for v in vals)
