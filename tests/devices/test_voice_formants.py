"""The uncalibrated voice: formants by LPC against the resonators a vowel was synthesised with, and the
speaker's tract fitted as they speak (a shorter tract's vowels still read as the vowels said)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from devices.voice import features, formants, visemes

SHORT = (1.2, 1.35)
"""A short vocal tract: F1 ×1.2, F2 ×1.35 (espeak-ng's female variants scale them so)."""


def said(vowel: str, rate: int, seconds: float, tract=(1.0, 1.0), f0: float = 120.0) -> tuple[np.ndarray, tuple]:
    f1, f2, f3 = visemes.FORMANTS[vowel]
    ff = (f1 * tract[0], f2 * tract[1], f3 * 1.25)
    return visemes.synth_vowel(ff, rate, seconds, f0=f0), ff


@pytest.mark.parametrize("rate", [16000, 22050, 48000])
def test_formants_are_the_resonators_the_vowel_was_made_with(rate):
    """Catches: an LPC that does not find the formants (a spectrum cut in bins instead of Hz, normal
    equations off by one lag or with a sign wrong, frequencies converted at the wrong rate, poles of the
    glottal tilt or wide bandwidths taken for F1): each window's F1 is within 10 % and F2 within 5 % of
    the resonators of `synth_vowel`, for a low and a high voice, a long and a short tract, at three
    sample rates."""
    win, hop = round(visemes.WINDOW_S * rate), round(visemes.HOP_S * rate)
    for v in visemes.VOWELS:
        for f0, tract in ((110.0, (1.0, 1.0)), (210.0, SHORT)):
            x, ff = said(v, rate, 0.2, tract, f0)
            frames = visemes.frames_of(x, win, hop)[3:]  # past the filters' onset
            _, _, _, power, n_fft = features.spectral(frames, rate)
            f12 = formants.formants(power, rate, n_fft)
            assert np.isfinite(f12).all(), (v, f0)
            np.testing.assert_allclose(f12[:, 0], ff[0], rtol=0.10, err_msg=f"{v} F1 at {f0} Hz")
            np.testing.assert_allclose(f12[:, 1], ff[1], rtol=0.05, err_msg=f"{v} F2 at {f0} Hz")


def test_silence_noise_and_a_pure_tone_give_no_nan_formants():
    """Catches: normal equations that are singular (digital silence) or nearly so (a pure tone, DC) raising
    in the device thread, or NaN from the roots of a degenerate polynomial: formants are finite or inf,
    never NaN, and silence has none."""
    rate, win = 16000, 512
    t = np.arange(win + 1) / rate
    rows = np.stack([np.zeros(win + 1), np.sin(2 * np.pi * 440 * t), np.ones(win + 1),
                     np.random.default_rng(4).uniform(-1, 1, win + 1), np.tile([1.0, -1.0], win)[:win + 1]])
    _, _, _, power, n_fft = features.spectral(rows, rate)
    f12 = formants.formants(power, rate, n_fft)
    assert not np.isnan(f12).any() and np.isinf(f12[0]).all()


def shares_of(fit, vowel, tract, f0=180.0):
    """The vowel a fitted `SpeakerFit` gives (largest share) for a spoken vowel's measured formants."""
    x, _ = said(vowel, 16000, 0.25, tract, f0)
    frames = visemes.frames_of(x, 512, 256)[3:]
    _, _, _, power, n_fft = features.spectral(frames, 16000)
    return [visemes.VOWELS[int(np.argmax(fit.shares(f)))] for f in formants.formants(power, 16000, n_fft)]


def test_the_fit_finds_a_short_tract_and_reads_its_vowels_though_one_vowel_is_said_most():
    """Catches: vowels compared with the textbook's formants as measured (a short tract's u reads o, its
    e reads i), and a speaker normalisation by the mean of what was said (a speaker who says a most
    drags the mean towards a): after a few seconds of speech that is mostly a, the fitted shift is the
    tract's (log 1.2, log 1.35) within a grid step, and every vowel of that tract reads as itself."""
    fit = formants.SpeakerFit([visemes.FORMANTS[v][:2] for v in visemes.VOWELS], visemes.HOP_S)
    np.testing.assert_allclose(fit.shift, 0.0)
    for v in ["aa", "aa", "aa", "I", "aa", "U", "aa", "aa", "E", "aa", "O"] * 3:
        shares_of(fit, v, SHORT)
    np.testing.assert_allclose(fit.shift, np.log(SHORT), atol=formants.STEP * 0.75)
    for v in visemes.VOWELS:
        got = shares_of(fit, v, SHORT)
        assert got.count(v) >= 0.9 * len(got), (v, got)


def test_an_uncalibrated_analyser_reads_the_vowels_of_a_voice_unlike_its_defaults():
    """Catches: an analyser that reads an uncalibrated speaker by the MFCC defaults of one synthetic
    voice (a short-tracted, high voice's u and e come out as other vowels), or that loses the fit
    between blocks: a short tract at 200 Hz speaks the five vowels twice; the second time round every
    vowel's held part reads as itself. A speaker's templates still switch to MFCC matching."""
    rate = 16000
    an = visemes.Analyser(rate)
    assert an.templates is None and an.fit is not None
    gap = np.zeros(rate // 4)
    for rnd in range(2):
        for v in visemes.VOWELS:
            x, _ = said(v, rate, 0.4, SHORT, f0=200.0)
            ws = an.feed(x)
            an.feed(gap)
            if rnd:
                late = [w for w in ws[len(ws) // 3:] if w.voiced]
                assert len(late) >= 10
                assert all(max(visemes.VOWELS, key=lambda u: w.weights[u]) == v for w in late), v
    cal = visemes.Analyser(rate, visemes.default_templates(rate))
    assert cal.fit is None and cal.templates.shape == (len(visemes.VOWELS), features.N_MFCC)
    assert math.isfinite(cal.feed(said("aa", rate, 0.2)[0])[-1].weights["aa"])
