"""Spectral features of speech, per analysis window: MFCC, level and periodicity (numpy only).

The MFCC follow uLipSync's recipe (hecomi/uLipSync ``Algorithm.cs``; the same one
pylipsync ports): pre-emphasis 0.97, a Hamming window, the magnitude spectrum of the
window zero-padded to twice its length, a mel filter bank of `MEL_BANDS` triangles up
to `F_MAX` Hz, the log power in dB and a DCT-II, keeping coefficients 1..`N_MFCC`
(c0, the level, is left out: the templates do not depend on how loud one speaks).

The filter bank is laid out in Hz, not in bins, so the features of a 48 kHz stream
and of a 16 kHz or 22.05 kHz file agree (uLipSync resamples to 16 kHz first; here
each rate gets its own bank over the same 0..`F_MAX` Hz, which costs nothing per
window). Periodicity is the normalised autocorrelation peak at lags of 2.5..16 ms
(62-400 Hz voices), from the same spectrum (Wiener-Khinchin): near 1 in a vowel,
near 0 in noise and fricatives.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

N_MFCC = 12
MEL_BANDS = 26
F_MAX = 8000.0
PRE_EMPHASIS = 0.97
PITCH_HZ = (62.5, 400.0)
FLOOR_DB = -120.0


def mel(hz):
    return 1127.0 * np.log1p(np.asarray(hz, dtype=np.float64) / 700.0)


def hz(m):
    return 700.0 * np.expm1(np.asarray(m, dtype=np.float64) / 1127.0)


@lru_cache(maxsize=16)
def plan(rate: int, window: int) -> tuple:
    """(n_fft, hamming (window,), mel bank (MEL_BANDS, n_fft//2+1), DCT (N_MFCC, MEL_BANDS), lag range,
    the window's normalised autocorrelation over that range)."""
    n_fft = 1 << max(int(math.ceil(math.log2(2 * window))), 4)
    freqs = np.arange(n_fft // 2 + 1) * rate / n_fft
    top = min(F_MAX, rate / 2.0)
    edges = hz(np.linspace(0.0, float(mel(top)), MEL_BANDS + 2))
    bank = np.zeros((MEL_BANDS, len(freqs)))
    for b in range(MEL_BANDS):
        lo, mid, hi = edges[b], edges[b + 1], edges[b + 2]
        up = (freqs - lo) / (mid - lo)
        down = (hi - freqs) / (hi - mid)
        bank[b] = np.maximum(0.0, np.minimum(up, down)) * (2.0 / (hi - lo))
    k = np.arange(MEL_BANDS)
    dct = np.cos(np.pi / MEL_BANDS * (k[None, :] + 0.5) * np.arange(1, N_MFCC + 1)[:, None])
    lags = (max(1, int(rate / PITCH_HZ[1])), min(window - 1, int(math.ceil(rate / PITCH_HZ[0]))))
    ham = np.hamming(window)
    # the window's own autocorrelation: dividing by it makes a periodic signal's peak ~1 at any lag
    w_ac = np.fft.irfft(np.abs(np.fft.rfft(ham, n_fft)) ** 2, n_fft)
    w_ac = np.maximum(w_ac[lags[0]:lags[1] + 1] / w_ac[0], 1e-3)
    return n_fft, ham, bank, dct, lags, w_ac


def analyse(frames: np.ndarray, rate: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Features of analysis windows.

    frames : (n, window + 1) float samples in -1..1: each window with the sample before it (for the
             pre-emphasis)
    rate   : samples per second
    Returns (mfcc (n, N_MFCC), level (n,) RMS dBFS of the window, periodicity (n,) 0..1).
    """
    return spectral(frames, rate)[:3]


def spectral(frames: np.ndarray, rate: int) -> tuple:
    """`analyse`'s three and the spectrum they come from: (mfcc, level, periodicity, power (n, n_fft//2+1)
    of the pre-emphasised Hamming-windowed window, n_fft), for what else reads it (`formants`)."""
    raw = np.asarray(frames, dtype=np.float64)
    frames = raw[:, 1:] - PRE_EMPHASIS * raw[:, :-1]
    n, window = frames.shape
    n_fft, ham, bank, dct, (lag_lo, lag_hi), w_ac = plan(int(rate), window)
    spec = np.fft.rfft(frames * ham, n_fft, axis=1)
    power = spec.real ** 2 + spec.imag ** 2
    mel_db = 10.0 * np.log10(np.maximum(np.sqrt(power) @ bank.T, 1e-10))
    mfcc = mel_db @ dct.T
    ac = np.fft.irfft(power, n_fft, axis=1)
    zero = ac[:, 0]
    peak = (ac[:, lag_lo:lag_hi + 1] / w_ac).max(axis=1) if lag_hi > lag_lo else np.zeros(n)
    periodicity = np.where(zero > 1e-12, np.clip(peak / np.maximum(zero, 1e-300), 0.0, 1.0), 0.0)
    return mfcc, level_db(raw[:, 1:]), periodicity, power, n_fft


def level_db(samples: np.ndarray) -> np.ndarray:
    """(n,) RMS dBFS of each row of (n, m) samples in -1..1 (`FLOOR_DB` for digital silence)."""
    ms = np.mean(np.square(np.asarray(samples, dtype=np.float64)), axis=-1)
    return np.maximum(10.0 * np.log10(np.maximum(ms, 1e-30)), FLOOR_DB)
