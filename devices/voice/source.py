"""`AudioDevice`: what ``audio://`` and ``audiofile://`` share: blocks of PCM in, analysis samples out.

A subclass's `_read` hands blocks of samples ``(n, channels)`` in -1..1 to `_block`, with the
host time (monotonic ns) of the block's first sample. `_block` mixes them to mono, feeds the
`visemes.Analyser` and emits one batch per analysis window (``level``, ``voiced``,
``viseme_NAME``), stamped with the host time of the window's last sample: the moment it was heard.
The PCM itself goes to the audio listeners (`subscribe_audio`: the show's take and its video
files) as int16 chunks with the host time of their first sample plus ``delay`` (default
`DELAY_S`): the mouth follows the sound, so the sound of a take and of its movies is put that
much later, as a studio delays the microphone to the picture (``delay=0``: as heard).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..base import ChannelStore, Device, Sample
from .visemes import Analyser, channels

AudioListener = Callable[[str, int, int, np.ndarray], None]
"""``listener(alias, host_ns of the first sample, rate, pcm (n, channels) int16)``, on the device thread."""

DELAY_S = 0.04
"""How far the mouth follows the sound on an idle machine: a window's weights, stamped at its end, lag
the sound's envelope by ~32 ms (the window's centre is `WINDOW_S`/2 before its end, and the attack
and release smooth the edges), and a frame reads the latest window, on average half a hop (8 ms)
old. The cross-correlation of the mouth with the envelope peaks at 37-41 ms (synthetic vowels at
16 and 48 kHz, espeak-ng's voices; tests/devices/test_audio_inputs.py). The mapping's own filters
(an ema on a viseme channel) add theirs: ``delay=`` per input."""
RESEND = 63
"""For takes written offline with only the channels that changed (rigs/frog/voice.py): windows between
batches of every channel (about 1 s), so a replay finds them all soon."""


def window_samples(w, t: int) -> list:
    """The samples of one analysed window (`visemes.Window`), stamped `t`."""
    batch = [Sample("level", w.level, t), Sample("voiced", 1.0 if w.voiced else 0.0, t)]
    return batch + [Sample(f"viseme_{k}", v, t) for k, v in w.weights.items()]
OPTIONS_HELP = {
    "delay": "seconds the sound is put later in takes and movies, to meet the mouth",
    "floor": "dBFS of a closed mouth",
    "full": "dBFS of a fully open mouth",
    "attack": "seconds for a viseme to open fully",
    "release": "seconds for a viseme to close fully",
    "voice": "a voice profile (voice.toml, from calibrate --visemes)",
}


def analysis_options(Option) -> dict:
    return {
        "floor": Option(float, -50.0, OPTIONS_HELP["floor"]),
        "full": Option(float, -24.0, OPTIONS_HELP["full"]),
        "attack": Option(float, 0.03, OPTIONS_HELP["attack"]),
        "release": Option(float, 0.08, OPTIONS_HELP["release"]),
        "voice": Option(str, "", OPTIONS_HELP["voice"]),
        "delay": Option(float, DELAY_S, OPTIONS_HELP["delay"]),
    }


class AudioDevice(Device):
    """rate, channels: of the PCM. analysis : keyword arguments of `Analyser` (templates, floor, ...)."""

    def __init__(self, url: str, alias: str | None = None, store: ChannelStore | None = None,
                 analysis: dict | None = None) -> None:
        super().__init__(url, alias, store)
        self.analysis = dict(analysis or {})
        self.rate = 0
        self.nchannels = 1
        self.analyser: Analyser | None = None
        self.audio_listeners: list[AudioListener] = []
        self.audio_samples = 0       # PCM frames handed on
        self.windows = 0             # analysis windows emitted
        self._voice_path = self.analysis.pop("voice", "") or ""
        delay = float(self.analysis.pop("delay", DELAY_S))
        if not 0.0 <= delay <= 2.0:
            raise ValueError(f"delay={delay} in {url!r}: expected 0..2 seconds")
        self.delay_ns = round(delay * 1e9)

    def channels(self) -> list[str]:
        return channels()

    def subscribe_audio(self, listener: AudioListener) -> None:
        self.audio_listeners.append(listener)

    def set_templates(self, templates: dict) -> None:
        """A voice profile's templates (the show passes the rig's, unless the URL names one)."""
        if not self._voice_path:
            self.analysis["templates"] = templates
            if self.analyser is not None:
                self.analyser.set_templates(templates)

    def _start_analysis(self, rate: int, nchannels: int) -> None:
        if self._voice_path and "templates" not in self.analysis:
            from .profile import read_profile

            self.analysis["templates"] = read_profile(self._voice_path)
        self.rate, self.nchannels = int(rate), int(nchannels)
        self.analyser = Analyser(self.rate, **self.analysis)

    def _block(self, block: np.ndarray, host_ns: int) -> None:
        """Analyse and hand on one block (n, channels) of samples in -1..1 starting at `host_ns`."""
        block = np.asarray(block, dtype=np.float32)
        if block.ndim == 1:
            block = block[:, None]
        block = np.clip(np.nan_to_num(block, nan=0.0, posinf=0.0, neginf=0.0), -1.0, 1.0)
        n = len(block)
        if not n:
            return
        self.counters.bytes += block.size * 2
        if self.audio_listeners:
            pcm = np.round(block * 32767.0).astype(np.int16)
            for fn in self.audio_listeners:
                try:
                    fn(self.alias, host_ns + self.delay_ns, self.rate, pcm)
                except Exception as exc:  # a listener never stops the device
                    self.counters.listener_errors += 1
                    self._log_limited("audio listener failed: %r", exc)
        first = self.audio_samples
        self.audio_samples += n
        for w in self.analyser.feed(block.mean(axis=1)):
            t = host_ns + round((w.end - first) * 1e9 / self.rate)
            self.windows += 1
            self._emit(window_samples(w, t))  # every channel, every window: a take's windows are countable
