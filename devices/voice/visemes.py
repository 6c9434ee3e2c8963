"""Viseme weights from speech, window by window: uLipSync's method over `features` (numpy only).

Per analysis window (`WINDOW_S` long, every `HOP_S`), each vowel gets a share. A calibrated speaker's
MFCC are compared with their own templates (recorded by ``mimesys calibrate RIG --visemes``; a vowel
the profile lacks takes the formant-synthesised default of `default_templates`): the nearer a
template, the larger its share (``(d_min/d)^4``, normalised), as uLipSync does. A speaker nobody
calibrated is read by their formants instead (`formants`: F1/F2 by LPC against the textbook's
`FORMANTS`, within the speaker's vocal tract fitted as they speak): the MFCC defaults of one
synthetic voice matched the vowels of espeak-ng's Spanish voices in 40-75 % of the windows (the
spectral tilt and the tract's length move every coefficient), formants in 94-100 %. The shares are scaled by how open the
mouth is from the level:
``open = clip((level - floor) / (full - floor), 0, 1)``, in a voiced window only (periodicity above
`VOICED`). An unvoiced loud window (a fricative: s, f, sh) opens ``SS`` instead; a quiet one is
silence (``sil = 1 - max of the others``).

Each weight then follows its target at a limited rate (the attack and release of the mouth: it
opens from 0 to 1 in no less than `attack` seconds and closes in no less than `release`), so the
mouth does not chatter on single windows. Everything is a pure function of the samples: the same
file gives the same weights, window for window.

Visemes are named as the Oculus/Meta 15 (``sil PP FF TH DD kk CH SS nn RR aa E I O U``, the Frog's
expressions); the five vowels are VRM's ``aa ih ou ee oh`` and uLipSync's A I U E O. This method
tells apart the vowels, fricatives (``SS``) and silence; the plosives, nasals and the rest are
always 0 here (a MIDI lip-sync operator plays them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from . import features, formants

VISEMES = ("sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "I", "O", "U")
VOWELS = ("aa", "I", "U", "E", "O")
"""In the order a speaker says them for calibration: a, i, u, e, o (uLipSync's and the Japanese order)."""
MOUTH = tuple(v for v in VISEMES if v != "sil")
SPOKEN = VOWELS + ("SS",)
"""The mouth visemes this analysis gives (the others stay 0)."""
WINDOW_S = 0.032
HOP_S = 0.016
VOICED = 0.45
SHARPNESS = 4.0

# textbook adult formants (Hz: F1, F2, F3; Spanish/Japanese five-vowel systems, after Peterson & Barney)
FORMANTS = {"aa": (730, 1250, 2500), "I": (290, 2300, 3000), "U": (320, 800, 2300),
            "E": (450, 1900, 2550), "O": (480, 900, 2450)}


def channels() -> list[str]:
    """The channels an audio device gives: ``level`` (RMS dBFS), ``voiced`` (0/1), ``viseme_NAME``."""
    return ["level", "voiced"] + [f"viseme_{v}" for v in VISEMES]


def _all_pole(gain: float, a: tuple, x: np.ndarray) -> np.ndarray:
    """y[n] = gain·x[n] - a1·y[n-1] - a2·y[n-2] (scipy.signal.lfilter's recursion, without its 2 s import)."""
    a1, a2 = (tuple(a) + (0.0, 0.0))[:2]
    y = np.zeros(len(x))
    y1 = y2 = 0.0
    for i, v in enumerate(x.tolist()):
        y0 = gain * v - a1 * y1 - a2 * y2
        y[i] = y0
        y2, y1 = y1, y0
    return y


def synth_vowel(formants: tuple, rate: int, seconds: float = 0.3, f0: float = 120.0) -> np.ndarray:
    """(n,) a vowel from a source-filter model: a 120 Hz pulse train, two poles of glottal tilt, one
    resonator per formant (and a fixed F4 at 3500 Hz), lip radiation (a first difference)."""
    lfilter = lambda b, a, x: _all_pole(b[0], a[1:], x)  # noqa: E731

    n = int(rate * seconds)
    x = np.zeros(n)
    x[::max(1, int(rate / f0))] = 1.0
    x = lfilter([1.0], [1.0, -0.98], lfilter([1.0], [1.0, -0.98], x))
    for fc, bw in zip(tuple(formants) + (3500.0,), (80.0, 100.0, 120.0, 150.0)):
        r, th = math.exp(-math.pi * bw / rate), 2 * math.pi * fc / rate
        a1, a2 = -2 * r * math.cos(th), r * r
        x = lfilter([1.0 + a1 + a2], [1.0, a1, a2], x)
    x = np.diff(x, prepend=0.0)
    return 0.5 * x / max(np.abs(x).max(), 1e-12)


@lru_cache(maxsize=1)
def _defaults(rate: int) -> tuple:
    return tuple(sorted(_default_templates(rate).items()))


def default_templates(rate: int = 16000) -> dict[str, np.ndarray]:
    """{vowel: (N_MFCC,)} from `synth_vowel` with `FORMANTS`: a neutral voice, before calibration.
    Made at 16 kHz whatever `rate` is (the mel bank is laid out in Hz, so the features agree)."""
    return {k: v.copy() for k, v in _defaults(16000)}


def _default_templates(rate: int) -> dict[str, np.ndarray]:
    out = {}
    win, hop = round(WINDOW_S * rate), round(HOP_S * rate)
    for v, f in FORMANTS.items():
        x = synth_vowel(f, rate)
        mfcc, _, _ = features.analyse(frames_of(x, win, hop), rate)
        out[v] = mfcc[4:].mean(axis=0)
    return out


def frames_of(x: np.ndarray, window: int, hop: int) -> np.ndarray:
    """(n, window + 1) every window of `x` (with the sample before it), one per hop."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) < window + 1:
        return np.zeros((0, window + 1))
    starts = np.arange(0, len(x) - window, hop)
    return np.lib.stride_tricks.sliding_window_view(x, window + 1)[starts]


@dataclass
class Window:
    """One analysed window: its end (sample index from the start of the stream), level (dBFS),
    voiced (bool) and the weights {viseme: 0..1}."""

    end: int
    level: float
    voiced: bool
    weights: dict = field(default_factory=dict)


class Analyser:
    """Streams mono samples in, windows out (`feed`). rate : samples per second.

    templates : {vowel: (N_MFCC,)} a calibrated speaker's (missing vowels come from `default_templates`);
                none: the vowels come from formants (`formants.SpeakerFit`).
    floor, full : dBFS of a closed and of a fully open mouth. attack, release : seconds for 0 -> 1
    and 1 -> 0 (rate limits on every weight).
    """

    def __init__(self, rate: int, templates: dict | None = None, floor: float = -50.0, full: float = -24.0,
                 attack: float = 0.03, release: float = 0.08) -> None:
        if rate < 4000:
            raise ValueError(f"rate={rate}: expected at least 4000 samples per second")
        self.rate = int(rate)
        self.window = round(WINDOW_S * rate)
        self.hop = round(HOP_S * rate)
        self.floor, self.full = float(floor), float(max(full, floor + 1.0))
        dt = self.hop / self.rate
        self.up = dt / attack if attack > 0 else 1.0
        self.down = dt / release if release > 0 else 1.0
        self.set_templates(templates or {})
        self._buf = np.zeros(0)
        self._start = 0        # stream index of _buf[0]
        self._next_end = self.window + 1
        self._state = np.zeros(len(VISEMES))
        self._state[0] = 1.0

    def set_templates(self, templates: dict) -> None:
        """A speaker's MFCC templates; {} (or none of the vowels): formants, with a new fit of the tract."""
        given = {k: np.asarray(v, dtype=np.float64) for k, v in templates.items() if k in VOWELS}
        self.fit = None if given else formants.SpeakerFit([FORMANTS[v][:2] for v in VOWELS], self.hop / self.rate)
        if not given:
            self.templates = None
            return
        base = default_templates(self.rate) if set(VOWELS) - set(given) else {}
        merged = {**base, **given}
        self.templates = np.stack([merged[v] for v in VOWELS])

    def feed(self, samples: np.ndarray) -> list[Window]:
        """Append (n,) samples in -1..1 (NaN/inf read as 0, beyond ±1 clipped); the windows that end within."""
        x = np.clip(np.nan_to_num(np.asarray(samples, dtype=np.float64).reshape(-1), nan=0.0, posinf=0.0,
                                  neginf=0.0), -1.0, 1.0)
        self._buf = np.concatenate([self._buf, x])
        total = self._start + len(self._buf)
        ends = []
        while self._next_end <= total:
            ends.append(self._next_end)
            self._next_end += self.hop
        if not ends:
            return []
        idx = np.asarray(ends) - self._start
        frames = np.stack([self._buf[i - self.window - 1:i] for i in idx])
        out = self.analyse(frames, ends)
        keep = self._next_end - self.window - 1 - self._start  # the next window's first sample
        self._buf = self._buf[keep:]
        self._start += keep
        return out

    def analyse(self, frames: np.ndarray, ends: list[int]) -> list[Window]:
        mfcc, level, period, power, n_fft = features.spectral(frames, self.rate)
        opening = np.clip((level - self.floor) / (self.full - self.floor), 0.0, 1.0)
        voiced = (period > VOICED) & (opening > 0.0)
        if self.templates is not None:
            d = np.linalg.norm(mfcc[:, None, :] - self.templates[None, :, :], axis=2)  # (n, vowels)
            share = (d.min(axis=1, keepdims=True) / np.maximum(d, 1e-9)) ** SHARPNESS
            share /= share.sum(axis=1, keepdims=True)
        else:  # the fit runs window by window, voiced ones only
            f12 = np.full((len(ends), 2), np.inf)
            if voiced.any():
                f12[voiced] = formants.formants(power[voiced], self.rate, n_fft)
        out = []
        vi = [VISEMES.index(v) for v in VOWELS]
        ss = VISEMES.index("SS")
        for k in range(len(ends)):
            target = np.zeros(len(VISEMES))
            if voiced[k]:
                target[vi] = opening[k] * (share[k] if self.templates is not None else self.fit.shares(f12[k]))
            else:
                target[ss] = 0.5 * opening[k]
            target[0] = 1.0 - target[1:].max()
            s = self._state
            s += np.clip(target - s, -self.down, self.up)
            np.clip(s, 0.0, 1.0, out=s)
            out.append(Window(int(ends[k]), float(level[k]), bool(voiced[k]),
                              {v: float(s[j]) for j, v in enumerate(VISEMES)}))
        return out


def vowel_templates(x: np.ndarray, rate: int, count: int = len(VOWELS)) -> dict[str, np.ndarray]:
    """Templates from a calibration recording: the speaker says a, i, u, e, o, each held, with a pause
    between. The `count` longest voiced runs, in the order spoken, are the vowels; each template is the
    mean MFCC of its run's inner half (onsets and offsets left out). Raises ValueError when fewer runs."""
    win, hop = round(WINDOW_S * rate), round(HOP_S * rate)
    frames = frames_of(np.clip(np.nan_to_num(np.asarray(x, dtype=np.float64)), -1.0, 1.0), win, hop)
    if not len(frames):
        raise ValueError("the calibration recording is shorter than one analysis window")
    mfcc, level, period = features.analyse(frames, rate)
    voiced = (period > VOICED) & (level > level.max() - 20.0)
    runs, start = [], None
    for k, v in enumerate(np.append(voiced, False)):
        if v and start is None:
            start = k
        elif not v and start is not None:
            if k - start >= 3:
                runs.append((start, k))
            start = None
    if len(runs) < count:
        raise ValueError(f"the calibration recording has {len(runs)} held vowels, expected {count} "
                         f"({', '.join(VOWELS[:count])}, each held, with a pause between)")
    longest = sorted(sorted(runs, key=lambda r: r[0] - r[1])[:count])
    out = {}
    for v, (a, b) in zip(VOWELS, longest):
        q = (b - a) // 4
        out[v] = mfcc[a + q:b - q].mean(axis=0)
    return out
