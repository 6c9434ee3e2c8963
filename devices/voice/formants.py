"""Vowels from formants, for a speaker nobody calibrated: LPC over the window's spectrum, F1/F2, and a
fit of the speaker's vocal tract that runs as they speak (numpy only).

**Formants.** The power spectrum of the pre-emphasised, Hamming-windowed window (the one the MFCC
come from, `features.spectral`) is cut at `F_LPC` Hz; its inverse FFT is the autocorrelation of the
band-limited window, sampled at ``2·F_LPC`` (the same as resampling first), and its Toeplitz normal
equations (what Levinson-Durbin solves; here one batched solve for every window) give an all-pole
model of `ORDER` (about two poles per kHz: five formants and the glottal tilt).
The roots of the polynomial (eigenvalues of its companion matrix, for every window at once) with a
bandwidth ``-ln|z|·fs/π`` under `MAX_BW` Hz and a frequency above `F_MIN` are the formants; F1 and
F2 are the lowest two (inf where a window has fewer).

**Vowels.** A speaker's formants are the textbook's scaled: a shorter vocal tract (a woman, a child)
raises them all, by about 15-35 %, and F2 more than F1 (espeak-ng's female voices: F1 ×1.2, F2
×1.35), which moves an u onto an o and an e onto an i when compared with the textbook as they are.
So `SpeakerFit` compares ``log F - β`` with the textbook's ``log F`` of each vowel, for each shift
``β = (β1, β2)`` on a grid of ±`SHIFT` (×0.67..×1.49), and keeps for each shift a running mean (time
constant `TAU_S` of voiced speech) of the squared distance to the nearest vowel. The shift of the
least mean is the speaker's tract: a fit, not an average, so it does not lean towards the vowel a
speaker says most (the five vowels do not map onto one another under any shift). Before the
speaker has said much, the running means start at ``PRIOR·|β/SHIFT|²``, which holds the textbook's
tract (β = 0) for the first few tenths of a second of voice. Within the fitted tract, the nearer a vowel the larger its share: ``(d_min/d)^4``,
normalised, as the MFCC templates' shares.
"""

from __future__ import annotations

import numpy as np

F_LPC = 5000.0
ORDER = 12
MAX_BW = 500.0
F_MIN = 150.0
SHIFT, STEP = 0.4, 0.05
TAU_S = 4.0
PRIOR = 0.02
SHARPNESS = 4.0
_TOEPLITZ = np.abs(np.arange(ORDER)[:, None] - np.arange(ORDER)[None, :])


def formants(power: np.ndarray, rate: int, n_fft: int) -> np.ndarray:
    """(n, 2) F1, F2 in Hz (inf where not found) from (n, n_fft//2+1) power spectra of windows at `rate`."""
    n = len(power)
    k = min(int(F_LPC * n_fft / rate), power.shape[1] - 1)
    fs = 2.0 * k * rate / n_fft
    r = np.fft.irfft(power[:, :k + 1], 2 * k, axis=1)[:, :ORDER + 1]
    out = np.full((n, 2), np.inf)
    ok = np.isfinite(r).all(axis=1) & (r[:, 0] > 1e-20)
    if not ok.any():
        return out
    r = r[ok]
    r[:, 0] *= 1.0 + 1e-9  # a white-noise floor: a pure tone still gives a stable model
    # the normal equations R a = -r (R Toeplitz, positive definite): what Levinson-Durbin solves, in one call
    try:
        a = np.linalg.solve(r[:, _TOEPLITZ], -r[:, 1:, None])[:, :, 0]
    except np.linalg.LinAlgError:  # not with the floor above; no formants rather than a stopped show
        return out
    comp = np.zeros((len(r), ORDER, ORDER))
    comp[:, 0, :] = -a
    comp[:, np.arange(1, ORDER), np.arange(ORDER - 1)] = 1.0
    good = np.isfinite(comp).all(axis=(1, 2))
    roots = np.zeros((len(r), ORDER), complex)
    if good.any():
        roots[good] = np.linalg.eigvals(comp[good])
    f = np.angle(roots) * fs / (2.0 * np.pi)
    bw = -np.log(np.maximum(np.abs(roots), 1e-12)) * fs / np.pi
    f = np.where((f > F_MIN) & (f < fs / 2.0 - 100.0) & (bw < MAX_BW), f, np.inf)
    f.sort(axis=1)
    out[ok] = f[:, :2]
    return out


class SpeakerFit:
    """Vowel shares from F1/F2 within the speaker's tract, fitted as they speak.

    prototypes : (k, 2) F1, F2 in Hz of each vowel (the textbook's adult). hop_s : seconds per window.
    """

    def __init__(self, prototypes, hop_s: float) -> None:
        self.logp = np.log(np.asarray(prototypes, dtype=np.float64))  # (k, 2)
        steps = round(SHIFT / STEP)
        self.grid = np.arange(-steps, steps + 1) * STEP  # (g,) one formant's shifts; the grid is g × g
        self.rate = hop_s / TAU_S
        g2 = self.grid ** 2
        self.cost = PRIOR * ((g2[:, None] + g2[None, :]) / SHIFT ** 2).reshape(-1)  # (g·g,) (β1, β2) row-major
        self.last = np.full(len(self.logp), 1.0 / len(self.logp))

    @property
    def shift(self) -> np.ndarray:
        """(2,) the fitted log shift of F1 and F2 (0: the textbook's tract)."""
        i, j = divmod(int(np.argmin(self.cost)), len(self.grid))
        return np.array([self.grid[i], self.grid[j]])

    def shares(self, f12: np.ndarray) -> np.ndarray:
        """(k,) the vowels' shares for one voiced window's (2,) F1, F2 (Hz); the last window's when inf."""
        if not np.isfinite(f12).all():
            return self.last
        lf = np.log(f12)
        d1 = np.square(lf[0] - self.grid[:, None] - self.logp[None, :, 0])  # (g, k): F1 shifted by β1
        d2 = np.square(lf[1] - self.grid[:, None] - self.logp[None, :, 1])  # (g, k): F2 shifted by β2
        d = d1[:, None, :] + d2[None, :, :]                                  # (g, g, k)
        self.cost += self.rate * (d.min(axis=2).reshape(-1) - self.cost)
        i, j = divmod(int(np.argmin(self.cost)), len(self.grid))
        dist = np.sqrt(d[i, j])
        share = (dist.min() / np.maximum(dist, 1e-9)) ** SHARPNESS
        self.last = share / share.sum()
        return self.last
