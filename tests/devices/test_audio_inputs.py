"""The voice's parts: features against their equations, the streaming analyser, audiofile:// and audio://
as devices, audio chunks in takes, and the movie's sound placed by its stamps (decoded PCM, sample-exact)."""

from __future__ import annotations

import math
import wave

import numpy as np
import pytest

from devices import registry
from devices.base import DeviceState
from devices.voice import features, visemes
from devices.voice.audiotake import decode_chunk, encode_chunk
from tests.devices.conftest import wait_until


def write_wav(path, x, rate):
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(np.round(np.clip(x, -1, 1) * 32767).astype("<i2").tobytes())
    return path


def test_level_and_periodicity_follow_their_equations():
    """Catches: a level that is not RMS dBFS (a sine of amplitude A reads 20·log10(A/√2)), digital silence
    giving -inf or NaN, and a periodicity that does not tell a voice (a 150 Hz pulse train: near 1) from noise."""
    rate, win = 16000, 512
    t = np.arange(win + 1) / rate
    sine = 0.5 * np.sin(2 * np.pi * 250 * t)
    level = features.level_db(sine[None, 1:])[0]
    assert abs(level - 20 * math.log10(0.5 / math.sqrt(2))) < 0.05
    assert features.level_db(np.zeros((1, win)))[0] == features.FLOOR_DB
    pulses = np.zeros(win + 1)
    pulses[:: round(rate / 150)] = 1.0
    noise = np.random.default_rng(0).standard_normal(win + 1) * 0.1
    _, _, p = features.analyse(np.stack([pulses, noise, np.zeros(win + 1)]), rate)
    assert p[0] > 0.8 and p[1] < 0.35 and p[2] == 0.0


def test_mfcc_equals_the_recipe_computed_the_slow_way():
    """Catches: a mel bank, window, pre-emphasis or DCT that is not the documented uLipSync recipe: the MFCC
    of a window against the same steps written out with loops in float64."""
    rate, win = 16000, 512
    x = np.random.default_rng(1).standard_normal(win + 1) * 0.2
    got, _, _ = features.analyse(x[None], rate)
    y = x[1:] - 0.97 * x[:-1]
    y = y * np.array([0.54 - 0.46 * math.cos(2 * math.pi * n / (win - 1)) for n in range(win)])
    n_fft = 1024
    mag = np.abs(np.fft.rfft(y, n_fft))
    mel = lambda f: 1127.0 * math.log(1 + f / 700.0)  # noqa: E731
    inv = lambda m: 700.0 * (math.exp(m / 1127.0) - 1)  # noqa: E731
    edges = [inv(mel(8000.0) * i / (features.MEL_BANDS + 1)) for i in range(features.MEL_BANDS + 2)]
    bands = []
    for b in range(features.MEL_BANDS):
        lo, mid, hi = edges[b:b + 3]
        s = 0.0
        for k in range(len(mag)):
            f = k * rate / n_fft
            tri = max(0.0, min((f - lo) / (mid - lo), (hi - f) / (hi - mid)))
            s += mag[k] * tri * 2 / (hi - lo)
        bands.append(10 * math.log10(max(s, 1e-10)))
    want = [sum(bands[m] * math.cos(math.pi / features.MEL_BANDS * (m + 0.5) * c) for m in range(features.MEL_BANDS))
            for c in range(1, features.N_MFCC + 1)]
    np.testing.assert_allclose(got[0], want, rtol=1e-9, atol=1e-8)


def test_the_analyser_gives_the_same_windows_whatever_the_blocks():
    """Catches: a streaming buffer that drops or repeats samples between blocks (windows that depend on how
    the audio was chunked: a live card's blocks against a file's)."""
    rate = 16000
    x = np.concatenate([visemes.synth_vowel(visemes.FORMANTS["aa"], rate, 0.4), np.zeros(rate // 4),
                        visemes.synth_vowel(visemes.FORMANTS["I"], rate, 0.4)])
    whole = visemes.Analyser(rate).feed(x)
    a, out, at = visemes.Analyser(rate), [], 0
    for size in [1, 7, 100, 255, 256, 1000, 3] * 40:
        out += a.feed(x[at:at + size])
        at += size
        if at >= len(x):
            break
    assert [w.end for w in out] == [w.end for w in whole]
    assert all(w.end == a.window + 1 + k * a.hop for k, w in enumerate(whole))
    np.testing.assert_allclose([w.weights["aa"] for w in out], [w.weights["aa"] for w in whole], atol=1e-12)


def test_attack_and_release_limit_how_fast_the_mouth_moves():
    """Catches: a mouth that snaps open and shut on single windows (chatter): a weight moves at most
    hop/attack up and hop/release down per window, and is closed `release` after the voice stops."""
    rate = 16000
    an = visemes.Analyser(rate, attack=0.05, release=0.1)
    x = np.concatenate([np.zeros(rate // 4), visemes.synth_vowel(visemes.FORMANTS["aa"], rate, 0.5),
                        np.zeros(rate // 2)])
    ws = an.feed(x)
    mouth = np.array([max(w.weights[v] for v in visemes.MOUTH) for w in ws])
    step = np.diff(mouth)
    dt = an.hop / rate
    assert step.max() <= dt / 0.05 + 1e-9 and step.min() >= -dt / 0.1 - 1e-9
    assert mouth.max() > 0.5
    end = (rate // 4 + rate // 2) / rate
    after = np.array([w.end / rate for w in ws]) > end + 0.1 + visemes.WINDOW_S
    assert after.any() and mouth[after].max() == 0.0


def test_garbage_and_extreme_audio_give_finite_weights():
    """Catches: NaN or inf weights from audio no one speaks: full-scale noise, a square wave at Nyquist, DC,
    silence, NaN and inf samples (read as 0), values far beyond full scale (clipped)."""
    rate = 8000
    rng = np.random.default_rng(2)
    x = np.concatenate([rng.uniform(-1, 1, rate), np.tile([1.0, -1.0], rate // 2), np.ones(rate // 2),
                        np.zeros(rate // 2), [np.nan, np.inf, -np.inf] * 100, 1e30 * rng.standard_normal(rate)])
    ws = visemes.Analyser(rate).feed(x)
    vals = np.array([[w.level] + list(w.weights.values()) for w in ws])
    assert len(ws) > 100 and np.isfinite(vals).all()
    assert (vals[:, 1:] >= 0).all() and (vals[:, 1:] <= 1).all()


def test_calibration_finds_the_five_vowels_in_order_and_matches_them_after():
    """Catches: templates taken from the wrong runs (a pause, the wrong order): after calibrating on a
    recording of a, i, u, e, o, each vowel's own windows match its template."""
    rate = 16000
    gap = np.zeros(rate // 3)
    parts = []
    for v in visemes.VOWELS:
        parts += [visemes.synth_vowel(visemes.FORMANTS[v], rate, 0.6, f0=110), gap]
    templates = visemes.vowel_templates(np.concatenate(parts), rate)
    assert list(templates) == list(visemes.VOWELS)
    for v in visemes.VOWELS:
        ws = visemes.Analyser(rate, templates).feed(visemes.synth_vowel(visemes.FORMANTS[v], rate, 0.5, f0=130))
        late = ws[len(ws) // 2:]
        assert all(max(visemes.VOWELS, key=lambda u: w.weights[u]) == v for w in late), v
    with pytest.raises(ValueError, match="held vowels"):
        visemes.vowel_templates(np.concatenate(parts[:4]), rate)


def mouth_lag_s(x: np.ndarray, rate: int, fps: float) -> float:
    """Seconds by which the mouth a show's frames would show follows the sound of `x`: frames at `fps`, at
    8 phases, each showing the latest window that ended by its time, correlated with the RMS of the
    samples over one frame centred on the frame's time minus the lag (a 1 ms grid, curves averaged
    over the phases)."""
    ws = visemes.Analyser(rate).feed(x)
    ends = np.array([w.end for w in ws]) / rate
    mouth = np.array([max(w.weights[v] for v in visemes.MOUTH) for w in ws])
    cum = np.concatenate([[0.0], np.cumsum(x * x)])
    width = round(rate / fps)
    lags = np.arange(0.0, 0.1001, 0.001)
    curves = []
    for phase in np.arange(8) / 8 / fps:
        t = np.arange(0.2 + phase, ends[-1] - 0.2, 1 / fps)
        shown = mouth[np.searchsorted(ends, t, side="right") - 1]
        first = lambda tc: np.round(tc * rate).astype(int) - width // 2  # noqa: E731
        curves.append([np.corrcoef(np.sqrt((cum[first(t - lag) + width] - cum[first(t - lag)]) / width),
                                   shown)[0, 1] for lag in lags])
    return float(lags[int(np.argmax(np.mean(curves, axis=0)))])


@pytest.mark.parametrize("rate, fps", [(16000, 25.0), (48000, 60.0)])
def test_the_sounds_delay_is_how_far_the_mouth_follows_it(rate, fps):
    """Catches: a ``delay`` default that does not meet the mouth (the sound of takes and movies put a frame
    late or early against the pictures, as 0.08 s did): the mouth's lag behind the sound's envelope,
    measured as a movie would show it (frames reading the latest window), is `DELAY_S` within 5 ms,
    for vowels of random lengths, loudness and pitch with random pauses."""
    from devices.voice.source import DELAY_S

    rng = np.random.default_rng(5)
    parts = [np.zeros(rate // 2)]
    for i in range(24):
        v = visemes.VOWELS[i % len(visemes.VOWELS)]
        parts += [rng.uniform(0.1, 0.9) * visemes.synth_vowel(visemes.FORMANTS[v], rate, rng.uniform(0.15, 0.5),
                                                              f0=rng.uniform(100, 220)),
                  np.zeros(int(rate * rng.uniform(0.1, 0.4)))]
    lag = mouth_lag_s(np.concatenate(parts), rate, fps)
    assert abs(lag - DELAY_S) <= 0.005, lag


def test_audiofile_is_a_device_with_channels_and_audio(tmp_path):
    """Catches: an audio file that is not a device like the others: no channels in the store, its PCM not
    handed on whole, not ``ended`` at the end, a pause that reads the device stale."""
    rate = 16000
    x = np.concatenate([visemes.synth_vowel(visemes.FORMANTS["O"], rate, 0.5), np.zeros(rate)])
    wav = write_wav(tmp_path / "o.wav", x, rate)
    assert registry.channels(f"audiofile://{wav}") == visemes.channels()
    dev = registry.make(f"audiofile://{wav}?speed=0", alias="mic")
    got = []
    dev.subscribe_audio(lambda alias, ns, r, pcm: got.append((ns, r, pcm.copy())))
    dev.open()
    assert dev.wait_ended(30) and dev.state is DeviceState.ENDED
    assert dev.stale_after is None
    names = dev.store.channels()
    assert set(names) == {f"mic.{c}" for c in visemes.channels()}
    assert sum(len(p) for _, _, p in got) == len(x) and all(r == rate for _, r, _ in got)
    steps = np.diff([ns for ns, _, _ in got])
    assert np.all(np.abs(steps - round(dev.analyser.hop * 1e9 / rate)) <= 1)


@pytest.mark.parametrize("url, why", [("audiofile://{tmp}/none.wav", "not found"),
                                      ("audiofile://{tmp}/bad.wav", "not a readable WAV"),
                                      ("audio://nosuchcard", "cannot open")])
def test_an_audio_input_that_cannot_open_is_failed_with_one_line(tmp_path, url, why):
    """Catches: a missing file, a file of garbage or a sound card that is not there retried for ever, or
    said in a traceback (this machine has no sound card: audio:// fails as it would in a studio)."""
    (tmp_path / "bad.wav").write_bytes(b"RIFF\x00\x00\x00\x00WAVEjunk" * 20)
    dev = registry.make(url.format(tmp=tmp_path), alias="mic")
    dev.open()
    try:
        assert wait_until(lambda: dev.state is DeviceState.FAILED, 20)
        assert why in dev.failure and "\n" not in dev.failure and dev.counters.reconnects == 0
    finally:
        dev.close()


def test_audio_chunks_survive_a_take(tmp_path):
    """Catches: audio chunks that do not round-trip through a take (wrong byte order, channels, rate, stamp)."""
    from devices.recording import Recorder
    from devices.take import read_take
    from devices.voice.audiotake import SCHEMA, SCHEMA_NAME, take_audio, topic

    pcm = (np.arange(-300, 300, dtype=np.int16).reshape(-1, 2) * 97)
    assert np.array_equal(decode_chunk(encode_chunk(44100, pcm))[1], pcm)
    rec = Recorder(str(tmp_path / "t.mcap"), offset_ns=0)
    rec.add_topic(topic("mic"), SCHEMA_NAME, SCHEMA)
    rec.write_message(topic("mic"), 123_000, encode_chunk(44100, pcm))
    rec.close()
    [(ns, rate, back)] = take_audio(read_take(str(tmp_path / "t.mcap")), "mic")
    assert (ns, rate) == (123_000, 44100) and np.array_equal(back, pcm)


def test_the_movies_sound_starts_at_its_stamp_and_keeps_its_gaps(tmp_path):
    """Catches: sound placed by arrival instead of by its stamps, drifting against the pictures, or a lost
    input's gap closed up: in a mov (16-bit PCM, lossless), a tone stamped 0.5 s after slot 0 starts at
    sample 24000, and a second one stamped 0.4 s after the first ended starts exactly there."""
    import av

    from runtime.outputs import open_output

    out = open_output(f"video://{tmp_path}/s.mov", width=64, height=48, fps=25)
    assert out.enable_audio()
    t0 = 10**12
    out.set_audio_clock(t0)
    rate = 16000
    tone = (np.sin(2 * np.pi * 1000 * np.arange(rate // 4) / rate) * 16000).astype(np.int16)[:, None]
    out.add_audio(t0 + 500_000_000, rate, tone)
    out.add_audio(t0 + 500_000_000 + 250_000_000 + 400_000_000, rate, tone)
    for k in range(50):
        out.write(np.zeros((48, 64, 4), np.uint8))
    out.close()
    with av.open(str(tmp_path / "s.mov")) as c:
        sound = np.concatenate([f.to_ndarray().reshape(-1) for f in c.decode(audio=0)]).astype(np.float64)
    loud = np.flatnonzero(np.abs(sound) > 2000)
    assert abs(loud[0] - 24000) <= 3
    second = loud[loud > 24000 + 12000 + 1000][0]
    assert abs(second - (24000 + 12000 + int(0.4 * 48000))) <= 3
    with av.open(str(tmp_path / "s.mov")) as c:
        assert c.streams.audio[0].codec_context.name == "pcm_s16le"


def movie_pcm(path) -> np.ndarray:
    import av

    with av.open(str(path)) as c:
        return np.concatenate([f.to_ndarray().reshape(-1) for f in c.decode(audio=0)]).astype(np.float64)


def test_a_fragmented_and_a_plain_mp4_of_the_same_sound_decode_to_the_same_samples(tmp_path):
    """Catches: a live show's (fragmented) movie whose sound is not a render's (plain) of the same take: the
    AAC priming played at the start (the sound 1024 samples late), or an encoder that began on another
    frame (the same sound 1024 samples into the file, in its first encoded frame in one and its second
    in the other, coded differently: up to 0.17 apart when a voice starts 33 ms in). Vowels stamped 30 ms
    after slot 0 decode to the same samples (1e-4) from both, starting at sample 1440 (AAC's pre-echo
    reaches a few samples before)."""
    from runtime.outputs import open_output

    rate = 16000
    x = np.concatenate([visemes.synth_vowel(visemes.FORMANTS[v], rate, 0.3, f0=140) for v in visemes.VOWELS])
    pcm = np.round(x * 20000).astype(np.int16)[:, None]
    t0 = 10**12
    for name, frag in (("plain", 0), ("frag", 1)):
        out = open_output(f"video://{tmp_path}/{name}.mp4?frag={frag}", width=64, height=48, fps=25)
        assert out.enable_audio()
        out.set_audio_clock(t0)
        for k in range(0, len(pcm), 256):
            out.add_audio(t0 + 30_000_000 + round(k * 1e9 / rate), rate, pcm[k:k + 256])
        for _ in range(50):
            out.write(np.zeros((48, 64, 4), np.uint8))
        out.close()
    plain, frag = movie_pcm(tmp_path / "plain.mp4"), movie_pcm(tmp_path / "frag.mp4")
    n = min(len(plain), len(frag))
    assert n >= 48000 * 1.5 and abs(len(plain) - len(frag)) <= 1024
    assert np.abs(plain[:n] - frag[:n]).max() < 1e-4
    for sound in (plain, frag):
        loud = np.flatnonzero(np.abs(sound) > 0.02)
        assert 1440 - 64 <= loud[0] <= 1440 + 8, loud[0]


def test_audio_0_leaves_the_sound_out(tmp_path):
    """Catches: ?audio=0 ignored."""
    from runtime.outputs import open_output

    out = open_output(f"video://{tmp_path}/q.mp4?audio=0", width=64, height=48, fps=25)
    assert not out.enable_audio()
    out.write(np.zeros((48, 64, 4), np.uint8))
    out.close()
    import av

    with av.open(str(tmp_path / "q.mp4")) as c:
        assert not c.streams.audio


def test_the_simulated_voice_speaks_and_pauses():
    """Catches: a simulated voice that never opens the mouth (the Frog's mapping anywhere would not speak) or
    never stops (no pauses), or that is not deterministic."""
    from devices.sim.performer import Performer

    p, q = Performer("voice", 4), Performer("voice", 4)
    vals = [p.values(t / 50) for t in range(50 * 8)]
    assert vals == [q.values(t / 50) for t in range(50 * 8)]
    mouth = np.array([max(v[f"viseme_{m}"] for m in visemes.MOUTH) for v in vals])
    assert mouth.max() > 0.9 and (mouth == 0).sum() > 100
    assert set(vals[0]) == set(visemes.channels())


def test_keyfill_carries_the_sound_in_its_fill(tmp_path):
    """Catches: a key+fill file without the voice, or the voice in the key file of a pair (a keyer's
    signal, not the programme's): the fill of ``mode=pair`` has 16-bit PCM, the key none."""
    import av

    from runtime.outputs import open_output

    out = open_output(f"keyfill://{tmp_path}/k.mov?mode=pair&codec=qtrle", width=64, height=48, fps=25, alpha=True)
    assert out.enable_audio()
    out.set_audio_clock(0)
    tone = (np.sin(np.arange(8000) / 3.0) * 10000).astype(np.int16)[:, None]
    out.add_audio(0, 16000, tone)
    for _ in range(20):
        out.write(np.zeros((48, 64, 4), np.uint8))
    fill, key = out.close()
    with av.open(str(fill)) as c:
        assert c.streams.audio[0].codec_context.name == "pcm_s16le"
        n = sum(f.samples for f in c.decode(audio=0))
    assert n >= 24000
    with av.open(str(key)) as c:
        assert not c.streams.audio
