"""The voice's journey: espeak-ng speaks a line of known vowels and pauses, and `mimesys perform frog
--input mic=audiofile://...` records a take and a movie, with no calibration (the vowels from formants);
the take's viseme weights are scored against espeak-ng's own phoneme timing (its phoneme events,
`tests.speech`: which vowel when, independent of our analysis). A second line in another voice (a
female variant: F1 ×1.2, F2 ×1.35) shows the defaults are not fitted to the first; a calibration
(`mimesys calibrate frog --visemes`) gives that speaker's templates, which read the line as well.
"""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from tests import speech
from tests.helpers import espeak_ng, need
from tests.journeys.journey import ROOT, Perform, mimesys, read_take

pytestmark = [pytest.mark.slow]
pytest.importorskip("mcap")

VOWEL = {"a": "aa", "e": "E", "i": "I", "o": "O", "u": "U"}
MOUTH = ("PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "I", "O", "U")
LINE = ('<speak>mapa <break time="700ms"/> pipi <break time="700ms"/> lulu <break time="700ms"/> '
        'pepe <break time="700ms"/> tomo <break time="700ms"/> la luna <break time="700ms"/> mi sopa</speak>')
LINE2 = ('<speak>casa <break time="700ms"/> dime <break time="700ms"/> su mula <break time="700ms"/> '
         'este peso <break time="700ms"/> ojo <break time="700ms"/> nada <break time="700ms"/> vino duro</speak>')
VOICE2 = "es+f3"
WINDOW_S, HOP_S = 0.032, 0.016  # devices.voice.visemes: window k ends at sample round(W*rate) + 1 + k*round(H*rate)


def vowels_wav(path, voice="es"):
    """The calibration: a, i, u, e, o each said alone, slowly, 0.5 s of silence between."""
    parts = []
    for v in "aiueo":
        pcm, rate, _ = speech.speak(f'<speak><prosody rate="20%">{v}</prosody></speak>', voice)
        parts += [pcm, np.zeros(rate // 2, np.int16)]
    return speech.write_wav(path, np.concatenate(parts), rate)


def segments(phonemes, names):
    return [(s, e) for s, e, n in phonemes if n in names and e > s]


def perform(tmp_path, wav, seconds, extra=()):
    argv = mimesys() + ["perform", "frog", "--input", f"mic=audiofile://{wav}", "--duration", f"{seconds:.1f}",
                        "--record", "take.mcap", "--output", "video://show.mp4", "--size", "320x180", "--fps", "25",
            "--quiet", "--no-reload", *extra]
    with Perform(argv, tmp_path) as show:
        assert show.wait(400) == 0, "\n".join(show.err[-30:])
    return show


def say(tmp, line, voice="es"):
    """espeak-ng says `line` into a WAV, and the show performs it uncalibrated: the take and show.mp4."""
    espeak_ng()
    need(speech.available(), "espeak-ng's library libespeak-ng (apt-get install espeak-ng)")
    pcm, rate, phonemes = speech.speak(line, voice)
    wav = speech.write_wav(tmp / "line.wav", pcm, rate)
    show = perform(tmp, wav, len(pcm) / rate + 2.0)  # the file ends first: every window is in the take
    return {"dir": tmp, "rate": rate, "pcm": pcm, "phonemes": phonemes, "take": read_take(tmp / "take.mcap"),
            "show": show, "wav": wav}


@pytest.fixture(scope="module")
def spoken(tmp_path_factory):
    return say(tmp_path_factory.mktemp("voice"), LINE)


@pytest.fixture(scope="module")
def spoken2(tmp_path_factory):
    return say(tmp_path_factory.mktemp("voice2"), LINE2, VOICE2)


def _env():
    import os

    return dict(os.environ)


def mic_windows(take) -> tuple[np.ndarray, dict[str, np.ndarray], list[int]]:
    """(end time in the file (s) of each analysis window, {viseme: weights}, log_ns) from the take's mic samples."""
    batches = [(t, {s["channel"]: s["value"] for s in b}) for t, b in take["samples"]["mic"]]
    batches = [(t, b) for t, b in batches if "viseme_aa" in b]
    weights = {v: np.array([b[f"viseme_{v}"] for _, b in batches]) for v in MOUTH + ("sil",)}
    return np.array([t for t, _ in batches]), weights, [t for t, _ in batches]


def window_ends(n, rate):
    return (round(WINDOW_S * rate) + 1 + np.arange(n) * round(HOP_S * rate)) / rate


def vowel_score(w, ends, phonemes) -> tuple[int, int, list[float], np.ndarray]:
    """(windows whose largest vowel weight is the spoken vowel, windows inside a vowel, the mouth's most in
    each vowel, the mouth per window) of weights {viseme: (n,)} at window `ends` (s)."""
    mouth = np.max([w[v] for v in MOUTH], axis=0)
    hits, total, opened = 0, 0, []
    names = [VOWEL[c] for c in "aeiou"]
    for s, e, ph in phonemes:
        if ph not in VOWEL:
            continue
        inside = (ends - WINDOW_S >= s) & (ends <= e)
        if inside.any():
            opened.append(mouth[inside].max())
        for k in np.flatnonzero(inside):
            total += 1
            hits += max(names, key=lambda v: w[v][k]) == VOWEL[ph]
    return hits, total, opened, mouth


@pytest.mark.parametrize("line", ["spoken", "spoken2"])
def test_the_mouth_is_closed_in_the_pauses_open_in_the_vowels_and_says_the_spoken_vowel(line, request):
    """Catches: a mouth that chatters or stays open through the pauses, that does not open on a vowel,
    or that makes the wrong vowel's shape before anyone calibrated (vowels read against one synthetic
    voice's templates, a speaker's tract taken as the textbook's, formants at the wrong rate, a window
    taken from the wrong end of the buffer): the largest vowel weight must be espeak-ng's vowel in
    >= 80 % of the windows that lie inside a vowel, for two lines in two voices."""
    spoken = request.getfixturevalue(line)
    take, rate = spoken["take"], spoken["rate"]
    _, w, _ = mic_windows(take)
    n = len(w["aa"])
    ends = window_ends(n, rate)
    assert abs(n - (len(spoken["pcm"]) - round(WINDOW_S * rate) - 1) // round(HOP_S * rate) - 1) <= 1
    hits, total, opened, mouth = vowel_score(w, ends, spoken["phonemes"])
    pauses = segments(spoken["phonemes"], {"_:"})
    assert len(pauses) >= 6
    in_pause = np.zeros(n, bool)
    for s, e in pauses:  # 0.15 s in: the release (0.08 s) has closed the mouth by then
        in_pause |= (ends - WINDOW_S >= s + 0.15) & (ends <= e)
    assert in_pause.sum() > 100
    assert mouth[in_pause].max() < 0.05, mouth[in_pause].max()
    print(f"{line}: the spoken vowel in {hits}/{total} windows")
    assert total >= 40 and len(opened) >= 12
    assert min(opened) > 0.3, opened
    assert hits / total >= 0.8, (hits, total)


def test_a_calibrated_speaker_reads_the_line_with_their_own_templates(spoken2):
    """Catches: a calibration that no longer records or no longer serves (`calibrate --visemes` writing
    templates of the wrong runs, an analyser that ignores a profile): the second voice says a, i, u, e,
    o; the profile the command wrote reads that voice's line, window for window as a show's input does,
    with the spoken vowel in >= 80 % of the vowels' windows."""
    from devices.voice.profile import read_profile
    from devices.voice.visemes import Analyser

    tmp = spoken2["dir"]
    vowels = vowels_wav(tmp / "vowels.wav", VOICE2)
    r = subprocess.run(mimesys() + ["calibrate", "frog", "--input", f"mic=audiofile://{vowels}", "--visemes",
                                    "--voice", str(tmp / "voice.toml")],
                       cwd=str(tmp), capture_output=True, text=True, timeout=300, env={"PYTHONPATH": str(ROOT),
                                                                                        **_env()})
    assert r.returncode == 0, r.stderr[-2000:]
    rate = spoken2["rate"]
    an = Analyser(rate, read_profile(tmp / "voice.toml"))
    assert an.fit is None
    ws = an.feed(spoken2["pcm"] / 32768.0)
    w = {v: np.array([x.weights[v] for x in ws]) for v in MOUTH + ("sil",)}
    hits, total, _, _ = vowel_score(w, np.array([x.end for x in ws]) / rate, spoken2["phonemes"])
    print(f"calibrated: the spoken vowel in {hits}/{total} windows")
    assert total >= 40 and hits / total >= 0.8, (hits, total)


def test_the_frogs_jaw_follows_the_voice(spoken):
    """Catches: the Frog's mapping not reading the mic (a jaw that stays shut while it speaks), or one that
    keeps it open after the voice went quiet. Frames and mic samples are compared on the take's one clock
    (both are stamped by the show's store), so a slow, loaded machine's dropped slots do not matter."""
    take = spoken["take"]
    log_f = np.array([t for t, _ in take["frames"]])
    jaw = np.array([f["weights"]["jawOpen"] for _, f in take["frames"]])
    _, w, log_ns = mic_windows(take)
    log_m = np.array(log_ns)
    mouth = np.max([w[v] for v in MOUTH], axis=0)
    quiet, loud = [], []
    for k, t in enumerate(log_f):
        recent = (log_m > t - 0.5e9) & (log_m <= t)
        if recent.sum() >= 5 and mouth[recent].max() < 0.01:
            quiet.append(jaw[k])
        if recent.any() and mouth[recent][-1] > 0.6:
            loud.append(jaw[k])
    assert len(quiet) >= 10 and max(quiet) < 0.05, quiet
    assert len(loud) >= 3 and max(loud) > 0.3, loud


def test_a_garbage_wav_gives_no_nan_weight_and_a_missing_file_is_one_line(tmp_path):
    """Catches: NaN weights from a file of full-scale noise, a DC offset and digital silence (a log of 0,
    a division by a zero level), and a missing audio file that stops the show instead of one line."""
    rng = np.random.default_rng(3)
    rate = 16000
    junk = np.concatenate([rng.integers(-32768, 32767, rate), np.full(rate // 2, 32767), np.zeros(rate // 2),
                           np.tile([32767, -32768], rate // 2)]).astype(np.int16)
    wav = speech.write_wav(tmp_path / "junk.wav", junk, rate)
    show = perform(tmp_path, wav, 3.5, ["--input", f"gone=audiofile://{tmp_path / 'nope.wav'}"])
    lines = [ln for ln in show.err if ln.startswith("perform:") and "nope.wav" in ln and "cannot open" in ln]
    assert len(lines) == 1 and "not found" in lines[0] and "goes on" in lines[0], show.err
    take = read_take(tmp_path / "take.mcap")
    values = [s["value"] for _, b in take["samples"]["mic"] for s in b]
    assert len(values) > 1000 and np.isfinite(values).all()
    frames = [v for _, f in take["frames"] for v in f["weights"].values()]
    assert np.isfinite(frames).all()


def movie_sound(path) -> tuple[np.ndarray, int]:
    """The first audio stream of a movie, decoded: ((n,) float32, rate)."""
    import av

    with av.open(str(path)) as c:
        stream = c.streams.audio[0]
        rate = stream.codec_context.sample_rate
        parts = [f.to_ndarray().reshape(-1) for f in c.decode(stream)]
    return np.concatenate(parts).astype(np.float32), rate


def lateness_s(take, rate, fps) -> float:
    """Median seconds the mouth was late on this machine, from the take: the mic's windows reached the show
    (their stamps, the store's, at arrival) after they were due (the file's sample clock: the sound's
    stamps, `DELAY_S` earlier), less how late the frames took their snapshot after their slot (a frame
    late by that much reads sound that much newer). On a machine whose cores are all busy the device
    thread runs late; the mouth is then late by as much, the sound is not (it is placed by its stamps)."""
    from devices.voice.source import DELAY_S

    chunks = take["audio"]["mic"]
    due0 = chunks[0][0] - DELAY_S * 1e9
    _, _, log_ns = mic_windows(take)
    due = due0 + window_ends(len(log_ns), rate) * 1e9
    windows = np.median((np.array(log_ns) - due) / 1e9)
    t0 = take["frames"][0][0] - take["frames"][0][1]["t"] * 1e9  # slot 0 on the show's clock
    snap = [(t - t0 - int(f["frame"]) * 1e9 / fps) / 1e9 for t, f in take["frames"]]
    return float(windows - np.median(snap))


def sound_to_jaw_lag_s(sound, rate, frames, fps) -> tuple[float, float]:
    """(seconds, correlation) of the best lag of the jaw behind the sound: the jaw of each frame against the
    RMS of the movie's sound over one frame centred on the frame's time minus the lag, on a 1 ms grid."""
    s0 = min(frames)
    pts = np.array([(k - s0) / fps for k in sorted(frames)])
    jaw = np.array([frames[k] for k in sorted(frames)])
    cum = np.concatenate([[0.0], np.cumsum(np.square(sound, dtype=np.float64))])
    width = round(rate / fps)
    lags = np.arange(-0.3, 0.3001, 0.001)
    ok = (pts > 0.35) & (pts < len(sound) / rate - 0.35)  # every lag's window inside the movie's sound
    scores = []
    for lag in lags:
        first = np.round((pts[ok] - lag) * rate).astype(int) - width // 2
        scores.append(np.corrcoef(np.sqrt((cum[first + width] - cum[first]) / width), jaw[ok])[0, 1])
    best = int(np.argmax(scores))
    return float(lags[best]), float(scores[best])


def test_the_movies_sound_lines_up_with_the_mouth_within_one_frame(spoken):
    """Catches: a movie without the voice, or with it shifted against the pictures (sound placed by arrival
    or not at all by its stamps, the AAC priming of a fragmented file left in, the file's time 0 taken at
    the wrong slot, a delay far from the mouth's latency; the unit test pins `DELAY_S` to 5 ms): the jaw weight of the frames the show made follows the movie's audio envelope by a lag,
    measured to 1 ms, within one frame of the mouth's own lateness on this machine (about 0 on an idle
    one; the take records it: `lateness_s`. The lead's test suites on the same two cores made the
    device thread 50 ms late, median)."""
    take = spoken["take"]
    sound, rate = movie_sound(spoken["dir"] / "show.mp4")
    fps = 25
    frames = {int(f["frame"]): f["weights"]["jawOpen"] for _, f in take["frames"]}
    assert np.sqrt(np.max(sound ** 2)) > 0.05 and max(frames.values()) > 0.3
    lag, score = sound_to_jaw_lag_s(sound, rate, frames, fps)
    late = lateness_s(take, spoken["rate"], fps)
    print(f"sound/jaw lag {lag * 1000:.0f} ms (correlation {score:.2f}), the mouth's lateness {late * 1000:.0f} ms")
    assert score > 0.4 and abs(lag - late) <= 1.0 / fps, (lag, late, score)


def test_render_of_the_take_gives_the_same_weights_and_the_same_sound(spoken):
    """Catches: a take whose voice does not replay (its mic samples or audio chunks not recorded, a render
    that leaves the sound out or places it elsewhere than the show did): `mimesys render frog TAKE.mcap`
    re-maps the take into the recorded weights (1e-6) and writes the same audio samples as the show's movie
    (both plain AAC at 48 kHz, decoded)."""
    from runtime.rig import load_rig
    from runtime.show.takes import take_timeline

    tmp = spoken["dir"]
    rig = load_rig("frog")
    timeline = take_timeline(rig, str(tmp / "take.mcap"))
    names = list(rig.library.names)
    take = spoken["take"]
    s0 = int(take["frames"][0][1]["frame"])
    worst = 0.0
    for _, f in take["frames"]:
        row = timeline.weights[int(f["frame"]) - s0]
        worst = max(worst, max(abs(row[i] - f["weights"][m]) for i, m in enumerate(names) if m in f["weights"]))
    assert worst <= 1e-6
    r = subprocess.run(mimesys() + ["render", "frog", str(tmp / "take.mcap"), "--output", "video://render.mp4",
                                    "--size", "160x90"], cwd=str(tmp), capture_output=True, text=True, timeout=400,
                       env={**_env(), "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr[-2000:]
    live, rate = movie_sound(tmp / "show.mp4")
    again, rate2 = movie_sound(tmp / "render.mp4")
    assert rate == rate2 == 48000
    n = min(len(live), len(again))
    assert n > 0.9 * len(spoken["pcm"]) / spoken["rate"] * rate and abs(len(live) - len(again)) <= 2048
    assert np.abs(live[:n] - again[:n]).max() < 1e-4
    r = subprocess.run(mimesys() + ["render", "frog", str(tmp / "take.mcap"), "--output",
                                    "video://silent.mp4?audio=0", "--size", "160x90"], cwd=str(tmp),
                       capture_output=True, text=True, timeout=400, env={**_env(), "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr[-2000:]
    import av

    with av.open(str(tmp / "silent.mp4")) as c:
        assert not c.streams.audio and c.streams.video


def test_the_demo_speaks_the_weather_report(tmp_path):
    """Catches: a demo video without the Frog's voice, or with the voice where nobody speaks: espeak-ng says
    the first line at 1.2 s (rigs/frog/weather.py LINES), so the sound is silent before it and loud in it,
    and the take's mic heard its vowels (what the Frog's voice_* expressions follow)."""
    import os

    espeak_ng()
    from rigs.frog.weather import LINES

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run(mimesys() + ["demo", "--duration", "4", "--size", "160x90", "--output",
                                    f"video://{tmp_path}/demo.mp4"], capture_output=True, text=True,
                       cwd=tmp_path, env={**env, "PYTHONPATH": str(ROOT)}, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    sound, rate = movie_sound(tmp_path / "demo.mp4")
    start = LINES[0][0]
    before = sound[: int((start - 0.2) * rate)]
    during = sound[int((start + 0.2) * rate): int((start + 1.5) * rate)]
    assert np.sqrt(np.mean(during ** 2)) > 0.02 and np.abs(before).max() < 0.01
    from runtime.rig import load_rig

    rig = load_rig("frog")
    from devices.take import read_take

    mic = [s.value for b in read_take(str(rig.file("take"))).batches if b.alias == "mic" for s in b.samples
           if s.channel == "viseme_aa"]
    assert max(mic) > 0.3  # the analysis heard the vowels of the spoken lines
