"""``audiofile://speech.wav?loop=0&speed=1``: a WAV or FLAC file played in real time, as a microphone.

The file is read whole at connect (soundfile/libsndfile; without it the ``wave`` module reads
16-bit PCM WAV) and handed on in blocks of one analysis hop, each when the host clock reaches
its time: sample i of a pass is due at ``t0 + i / rate / speed`` (``speed=0``: as fast as
possible, stamped as if in real time). Channels, analysis and audio as `devices.voice.source`;
a file that cannot be read is ``failed`` with one line, never retried.
"""

from __future__ import annotations

import os
import time
import wave

import numpy as np

from ..base import ChannelStore
from ..errors import DeviceError, DeviceFailed, EndOfStream
from ..registry import URL, Option, flag
from ..voice.source import AudioDevice, analysis_options
from ..voice.visemes import channels as voice_channels

FORM = "audiofile://FILE.wav|flac[?loop=0&speed=1&floor=-50&full=-24&attack=0.03&release=0.08&voice=voice.toml&delay=0.04]"
OPTIONS = {
    "loop": Option(flag, False, "start over at the end"),
    "speed": Option(float, 1.0, "time factor (0: as fast as possible)"),
    **analysis_options(Option),
}


def read_audio(path: str) -> tuple[np.ndarray, int]:
    """((n, channels) float32 in -1..1, rate); DeviceFailed naming the file when it is no audio."""
    try:
        import soundfile
    except (ImportError, OSError):
        soundfile = None
    if soundfile is not None:
        try:
            data, rate = soundfile.read(path, dtype="float32", always_2d=True)
        except (RuntimeError, OSError, ValueError, TypeError) as exc:  # soundfile.LibsndfileError is a RuntimeError
            raise DeviceFailed(f"{path} is not a readable WAV or FLAC file: {exc}") from exc
    else:
        try:
            with wave.open(path, "rb") as w:
                if w.getsampwidth() != 2:
                    raise DeviceFailed(f"{path}: {8 * w.getsampwidth()}-bit WAV needs soundfile "
                                       "(pip install soundfile)")
                raw = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
                data = (raw.reshape(-1, w.getnchannels()) / 32768.0).astype(np.float32)
                rate = w.getframerate()
        except (wave.Error, EOFError, OSError) as exc:
            raise DeviceFailed(f"{path} is not a readable WAV file: {exc}") from exc
    if rate < 4000 or not len(data):
        raise DeviceFailed(f"{path}: {len(data)} samples at {rate} Hz, expected audio of at least 4000 Hz")
    return data, int(rate)


class AudioFileDevice(AudioDevice):
    scheme = "audiofile"

    def __init__(self, url: str, path: str, loop: bool, speed: float, alias: str | None = None,
                 store: ChannelStore | None = None, analysis: dict | None = None) -> None:
        super().__init__(url, alias, store, analysis)
        if speed < 0:
            raise ValueError(f"speed={speed} in {url!r}: expected a factor >= 0")
        self.path, self.loop, self.speed = path, loop, speed
        self.data: np.ndarray | None = None
        self.pos = 0
        self.t0 = 0
        self.stale_after = None  # a file's pauses are silence, not a lost device
        self._clock = time.monotonic_ns

    def _connect(self) -> None:
        if self.data is None:
            if not os.path.isfile(self.path):  # failed, not an error of the command: the show goes on without it
                raise DeviceFailed(f"audio file {self.path} not found")
            self.data, rate = read_audio(self.path)
            self._start_analysis(rate, self.data.shape[1])
        self.pos, self.t0 = 0, self._clock()

    def _due_ns(self, pos: int) -> int:
        return self.t0 + round(pos * 1e9 / self.rate / (self.speed or 1.0))

    def _read(self) -> list:
        data, hop = self.data, self.analyser.hop
        if self.pos >= len(data):
            if not self.loop:
                raise EndOfStream(self.path)
            self.t0, self.pos = self._due_ns(len(data)), 0
        end = min(self.pos + hop, len(data))
        if self.speed > 0:
            wait = (self._due_ns(end) - self._clock()) / 1e9
            if wait > 0 and (self._stop.wait(min(wait, 0.1)) or wait > 0.1):
                return []
        start_ns = self._due_ns(self.pos)
        self._block(data[self.pos:end], start_ns)
        self.pos = end
        return []


def make(url: URL, opts: dict, alias, store) -> AudioFileDevice:
    if not url.target:
        raise DeviceError(f"{url.text!r} names no file: expected {FORM}")
    analysis = {k: opts[k] for k in ("floor", "full", "attack", "release", "voice", "delay")}
    return AudioFileDevice(url.text, url.target, opts["loop"], opts["speed"], alias, store, analysis)


def channels(url: URL, opts: dict) -> list[str]:
    return voice_channels()
