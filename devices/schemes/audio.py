"""``audio://DEVICE?rate=48000&channels=1``: a capture device through sounddevice (PortAudio).

``audio://default`` is PortAudio's default input; otherwise DEVICE is a device index or (part of)
its name as ``python -m sounddevice`` lists it. PortAudio's callback thread only copies each
block, with its capture time on our monotonic clock, into a bounded queue; the device thread
analyses and hands it on (`devices.voice.source`). A device that cannot open at start (none
there, no PortAudio, a rate it does not take) is ``failed`` with one line and never retried; one
that stops delivering while open is ``lost`` and reopened. Blocks the device thread cannot take
in time (the queue full) are dropped and counted (`Counters.dropped_bytes`).
"""

from __future__ import annotations

import queue
import time

import numpy as np

from ..base import ChannelStore
from ..errors import DeviceFailed, DeviceLost
from ..registry import URL, Option
from ..voice.source import AudioDevice, analysis_options
from ..voice.visemes import channels as voice_channels

FORM = "audio://default|DEVICE[?rate=48000&channels=1&floor=-50&full=-24&attack=0.03&release=0.08&voice=voice.toml&delay=0.04]"
OPTIONS = {
    "rate": Option(int, 48000, "samples per second"),
    "channels": Option(int, 1, "input channels (mixed to mono for the analysis)"),
    **analysis_options(Option),
}
QUEUE_BLOCKS = 64
SILENT_S = 2.0
"""Seconds without a block from an open stream before the device reads lost."""


class AudioInputDevice(AudioDevice):
    scheme = "audio"

    def __init__(self, url: str, name: str, rate: int, nchannels: int, alias: str | None = None,
                 store: ChannelStore | None = None, analysis: dict | None = None) -> None:
        super().__init__(url, alias or "mic", store, analysis)
        if rate < 4000 or nchannels < 1:
            raise ValueError(f"{url!r}: expected rate >= 4000 and channels >= 1")
        self.name, self.want_rate, self.want_channels = name, rate, nchannels
        self.stream = None
        self._queue: queue.Queue = queue.Queue(QUEUE_BLOCKS)
        self._last_block = 0

    def _device(self):
        if self.name in ("", "default"):
            return None
        return int(self.name) if self.name.isdigit() else self.name

    def _connect(self) -> None:
        try:
            import sounddevice
        except (ImportError, OSError) as exc:  # OSError: the module is there, libportaudio is not
            raise DeviceFailed(f"audio input needs sounddevice and PortAudio (pip install mimesys[audio]; "
                               f"apt-get install libportaudio2): {exc}") from None
        if self.analyser is None:
            self._start_analysis(self.want_rate, self.want_channels)
        try:
            self.stream = sounddevice.InputStream(device=self._device(), samplerate=self.want_rate,
                                                  channels=self.want_channels, dtype="float32",
                                                  blocksize=self.analyser.hop, callback=self._callback)
            self.stream.start()
        except Exception as exc:  # PortAudioError, ValueError (no such device): the same one line
            self.stream = None
            msg = " ".join(str(exc).split())
            if not self._connected_once:
                raise DeviceFailed(f"audio input {self.name or 'default'} cannot open: {msg}") from None
            raise DeviceLost(f"audio input {self.name or 'default'}: {msg}") from None
        self._last_block = time.monotonic_ns()

    def _callback(self, indata, frames, when, status) -> None:  # PortAudio's thread: copy, stamp, queue
        now = time.monotonic_ns()
        stamp = now - round(frames * 1e9 / self.rate)  # the block's first sample, heard one block ago
        try:
            self._queue.put_nowait((stamp, np.array(indata, dtype=np.float32)))
        except queue.Full:
            self.counters.dropped_bytes += indata.size * 2

    def _read(self) -> list:
        try:
            stamp, block = self._queue.get(timeout=0.1)
        except queue.Empty:
            if time.monotonic_ns() - self._last_block > SILENT_S * 1e9:
                raise DeviceLost(f"audio input {self.name or 'default'} delivers nothing") from None
            return []
        self._last_block = time.monotonic_ns()
        self._block(block, stamp)
        return []

    def _disconnect(self) -> None:
        stream, self.stream = self.stream, None
        if stream is not None:
            try:
                stream.stop()
            finally:
                stream.close()


def make(url: URL, opts: dict, alias, store) -> AudioInputDevice:
    analysis = {k: opts[k] for k in ("floor", "full", "attack", "release", "voice", "delay")}
    return AudioInputDevice(url.text, url.target.strip("/"), opts["rate"], opts["channels"], alias, store,
                            analysis)


def channels(url: URL, opts: dict) -> list[str]:
    return voice_channels()
