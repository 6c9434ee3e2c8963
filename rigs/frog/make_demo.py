"""Writes ``demo.csv``, the Frog's bundled 12-second performance (committed; rerun after edits).

    python -m rigs.frog.make_demo

A small story, sampled at 30 rows per second (frames interpolate linearly between
rows): asleep, breathing with the vocal sac; wakes with a start and blinks; looks
left and right; smiles; talks (jaw and lip flaps at syllable rate, brows on the
stressed words, a blink); frowns; puffs the cheeks; croaks three times; ends with a
smile and a slow blink.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

RATE = 30
DURATION = 12.0
# the story is told in the first library's words; each becomes one or two of the evolved motions
STORY = [
    "jaw_open", "smile_l", "smile_r", "frown_l", "frown_r", "mouth_narrow",
    "brow_raise_l", "brow_raise_r", "brow_frown", "blink_l", "blink_r",
    "look_l", "look_r", "look_up", "look_down", "cheek_puff", "throat_pulse", "croak",
]
MOTIONS = {
    "jaw_open": ["jawOpen"], "smile_l": ["mouthSmileLeft"], "smile_r": ["mouthSmileRight"],
    "frown_l": ["mouthFrownLeft"], "frown_r": ["mouthFrownRight"], "mouth_narrow": ["mouthPucker"],
    "brow_raise_l": ["brow_raise_l"], "brow_raise_r": ["brow_raise_r"], "brow_frown": ["brow_knit"],
    "blink_l": ["eyeBlinkLeft"], "blink_r": ["eyeBlinkRight"],
    "look_l": ["eyeLookOutLeft", "eyeLookInRight"],  # both eyes to the frog's left (+x)
    "look_r": ["eyeLookInLeft", "eyeLookOutRight"],
    "look_up": ["eyeLookUpLeft", "eyeLookUpRight"], "look_down": ["eyeLookDownLeft", "eyeLookDownRight"],
    "cheek_puff": ["cheekPuff"], "throat_pulse": ["throat_pulse"], "croak": ["croak"],
}
COLUMNS = [m for k in STORY for m in MOTIONS[k]]


def ease(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def env(t: np.ndarray, t0: float, t1: float, t2: float, t3: float, peak: float = 1.0) -> np.ndarray:
    """0 before t0, eased up to `peak` by t1, held to t2, eased down to 0 by t3."""
    up = ease((t - t0) / max(t1 - t0, 1e-9))
    down = 1.0 - ease((t - t2) / max(t3 - t2, 1e-9))
    return peak * np.minimum(up, down)


def blink(t: np.ndarray, at: float, close: float = 0.07, hold: float = 0.04, open_: float = 0.12) -> np.ndarray:
    return env(t, at, at + close, at + close + hold, at + close + hold + open_)


def timeline() -> tuple[np.ndarray, dict[str, np.ndarray]]:
    t = np.round(np.arange(0, int(DURATION * RATE) + 1) / RATE, 6)
    w = {name: np.zeros_like(t) for name in STORY}

    # asleep: lids shut, slow breathing in the throat; wakes at 1.0 s with raised brows
    sleep = 1.0 - ease((t - 0.95) / 0.25)
    for side in ("l", "r"):
        w[f"blink_{side}"] += sleep
    w["throat_pulse"] += 0.3 * (0.5 - 0.5 * np.cos(2 * np.pi * t / 1.0)) * (t < 1.0)
    w["brow_raise_l"] += env(t, 1.0, 1.2, 1.6, 2.1, 1.1)
    w["brow_raise_r"] += env(t, 1.0, 1.2, 1.6, 2.1, 1.1)
    w["jaw_open"] += env(t, 1.05, 1.2, 1.35, 1.7, 0.25)
    for side in ("l", "r"):
        w[f"blink_{side}"] += blink(t, 1.85)

    # looks to its left, then to its right, back to the camera
    w["look_l"] += env(t, 2.2, 2.45, 2.9, 3.1)
    w["look_r"] += env(t, 3.05, 3.3, 3.7, 3.95)
    w["look_up"] += env(t, 2.3, 2.5, 2.8, 3.0, 0.4)

    # a big smile with the cheeks lifting
    for side in ("l", "r"):
        w[f"smile_{side}"] += env(t, 3.9, 4.3, 4.8, 5.2)
    w["brow_raise_l"] += env(t, 4.0, 4.3, 4.7, 5.0, 0.4)
    w["brow_raise_r"] += env(t, 4.0, 4.3, 4.7, 5.0, 0.4)
    for side in ("l", "r"):
        w[f"blink_{side}"] += blink(t, 4.55)

    # talks: syllables at ~4.5 Hz with varying openness; some "oo" shapes; stressed words
    syll = [(5.2, 0.7), (5.42, 0.45), (5.65, 0.85), (5.9, 0.35), (6.1, 0.6), (6.55, 0.9), (6.8, 0.5),
            (7.02, 0.7), (7.25, 0.3), (7.45, 0.8), (7.7, 0.55)]
    for k, (s0, a) in enumerate(syll):
        w["jaw_open"] += env(t, s0, s0 + 0.08, s0 + 0.1, s0 + 0.2, a)
        if k in (1, 4, 8):
            w["mouth_narrow"] += env(t, s0 - 0.03, s0 + 0.06, s0 + 0.12, s0 + 0.24, 0.9)
    talk = env(t, 5.1, 5.3, 7.7, 8.0)
    w["smile_l"] += 0.35 * talk
    w["smile_r"] += 0.35 * talk
    w["brow_raise_l"] += env(t, 5.55, 5.7, 5.9, 6.1, 0.8) + env(t, 6.45, 6.6, 6.9, 7.1, 0.9)
    w["brow_raise_r"] += env(t, 5.55, 5.7, 5.9, 6.1, 0.8) + env(t, 6.45, 6.6, 6.9, 7.1, 0.6)
    for side in ("l", "r"):
        w[f"blink_{side}"] += blink(t, 6.3)

    # frowns: grumpy brows, mouth corners down, eyes narrowed
    for side in ("l", "r"):
        w[f"frown_{side}"] += env(t, 8.0, 8.35, 8.9, 9.2, 0.9)
        w[f"blink_{side}"] += env(t, 8.1, 8.4, 8.9, 9.2, 0.3)
    w["brow_frown"] += env(t, 8.0, 8.3, 8.9, 9.2)
    w["look_down"] += env(t, 8.2, 8.5, 8.9, 9.2, 0.5)

    # puffs the cheeks, then croaks three times (the vocal sac inflates)
    w["cheek_puff"] += env(t, 9.2, 9.5, 9.7, 9.85, 1.2)
    w["mouth_narrow"] += env(t, 9.2, 9.45, 9.7, 9.85, 0.4)
    for k, c0 in enumerate((9.85, 10.25, 10.65)):
        w["croak"] += env(t, c0, c0 + 0.12, c0 + 0.18, c0 + 0.36, 1.3 - 0.1 * k)
        w["jaw_open"] += env(t, c0, c0 + 0.06, c0 + 0.14, c0 + 0.3, 0.12)
    w["brow_raise_l"] += env(t, 9.8, 10.0, 10.8, 11.0, 0.3)
    w["brow_raise_r"] += env(t, 9.8, 10.0, 10.8, 11.0, 0.3)

    # ends with a smile and a slow blink
    for side in ("l", "r"):
        w[f"smile_{side}"] += env(t, 10.9, 11.3, 12.0, 12.5, 0.9)
        w[f"blink_{side}"] += blink(t, 11.35, 0.15, 0.1, 0.25)
    w["look_up"] += env(t, 11.0, 11.3, 12.0, 12.5, 0.25)
    return t, w


def _fmt(x: float) -> str:
    s = f"{x:.4f}".rstrip("0").rstrip(".")
    return "0" if s in ("", "-0") else s


def write(path: Path) -> None:
    from .targets import SPECS

    clamp_hi = {s.name: s.clamp[1] for s in SPECS} | {s.mirror: s.clamp[1] for s in SPECS if s.mirror}
    t, w = timeline()
    lines = ["time," + ",".join(COLUMNS)]
    for i, ti in enumerate(t):
        vals = [_fmt(min(w[k][i], clamp_hi[m])) for k in STORY for m in MOTIONS[k]]
        lines.append(_fmt(ti) + "," + ",".join(vals))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


if __name__ == "__main__":
    write(Path(__file__).resolve().parent / "demo.csv")
