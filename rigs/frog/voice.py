"""The Frog's voice in the weather report: espeak-ng speaks `weather.LINES` at build time.

Each line is synthesised by the ``espeak-ng`` program (``-w``: a WAV; nothing is shipped as a
binary) and laid at its start time on one 22.05 kHz track of the take's length. The track goes
through the same analysis a live ``audio://`` input runs (`devices.voice.visemes.Analyser`), so
the take holds what a show with a microphone records: the ``mic`` device's samples (``level``,
``voiced``, ``viseme_*``, each window at its end on the take's clock, the channels that changed,
as the device sends them) and the PCM in chunks of one
hop (``/mimesys/audio/mic``, `DELAY_S` later, as a show puts them). Without espeak-ng the take
has no voice (`available` says so) and the demo is silent, as before.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import wave
from pathlib import Path

import numpy as np

URL = "audio://default"
VOICE = "en-us"
SPEED = 150  # words per minute


def available() -> bool:
    return shutil.which("espeak-ng") is not None


def speak(text: str) -> tuple[np.ndarray, int]:
    """(int16 samples, rate) of `text` from the espeak-ng program."""
    with tempfile.TemporaryDirectory(prefix="mimesys-voice-") as tmp:
        out = Path(tmp) / "line.wav"
        subprocess.run(["espeak-ng", "-v", VOICE, "-s", str(SPEED), "-w", str(out), text], check=True,
                       capture_output=True, timeout=60)
        with wave.open(str(out), "rb") as w:
            rate = w.getframerate()
            pcm = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
    return pcm.copy(), rate


def track(lines, duration: float) -> tuple[np.ndarray, int]:
    """The spoken lines on one track of `duration` seconds: ((n,) int16, rate)."""
    parts = [(start, *speak(text)) for start, text in lines]
    rate = parts[0][2]
    x = np.zeros(int(duration * rate), np.int16)
    for start, pcm, _ in parts:
        at = int(round(start * rate))
        n = max(0, min(len(pcm), len(x) - at))
        x[at:at + n] = pcm[:n]
    return x, rate


QUANTUM = 2.0 ** -12
"""The take's voice values are rounded to this step. The analysis (FFT, a mel bank and a DCT as
matrix products, logarithms, powers) runs through BLAS and numpy's SIMD functions, whose last bits
differ by CPU kernel (``OPENBLAS_CORETYPE`` Prescott against SandyBridge gave another weather.mcap);
rounded to 1/4096 (far below what a mouth shows), a difference of a few ulps lands on the same step
unless a value sits within ~1e-15 of a step's edge. So the Frog is the same on every CPU."""


def _quantised(sample):
    v = sample.value
    if isinstance(v, float):
        return sample._replace(value=round(v / QUANTUM) * QUANTUM)
    return sample


def write_voice(rec, t0_ns: int, lines, duration: float, alias: str = "mic") -> int:
    """Record the voice into `rec` (a `devices.recording.Recorder` of the take); returns its windows."""
    from devices.voice.audiotake import SCHEMA, SCHEMA_NAME, encode_chunk, topic
    from devices.voice.source import DELAY_S, RESEND, window_samples
    from devices.voice.visemes import Analyser

    x, rate = track(lines, duration)
    rec.add_device(alias, URL)
    rec.add_topic(topic(alias), SCHEMA_NAME, SCHEMA)
    analyser = Analyser(rate)
    hop, windows, last = analyser.hop, 0, {}
    for at in range(0, len(x), hop):
        block = x[at:at + hop]
        t_ns = t0_ns + round(at * 1e9 / rate)
        rec.write_message(topic(alias), t_ns + round(DELAY_S * 1e9), encode_chunk(rate, block[:, None]))
        for w in analyser.feed(block / 32768.0):
            windows += 1
            t = t0_ns + round(w.end * 1e9 / rate)
            batch = [s for s in map(_quantised, window_samples(w, t))
                     if windows % RESEND == 1 or last.get(s.channel) != s.value]
            last.update((s.channel, s.value) for s in batch)
            if batch:
                rec.write(alias, batch)
    return windows
