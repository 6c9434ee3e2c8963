"""``midifile://take.mid?speed=1&loop=0&hires=``: a Standard MIDI File played with its timing.

mido yields the messages with delta times in seconds (tempo applied); they are
scheduled against the host clock divided by `speed` (0: as fast as possible):
each against the start of its pass, never against the one before it, so
lateness does not add up, and a loop's next pass starts one file length
(mido's, end of track included) after the last one started,
and decoded like a live port's bytes (``hires`` as for ``midi://``).
"""

from __future__ import annotations

import os
import time

from ..base import ChannelStore, Device
from ..decoders.midi import Midi, parse_hires
from ..errors import DeviceError, DeviceFailed, EndOfStream, require
from ..registry import URL, Option, flag

FORM = "midifile://FILE.mid[?speed=1&loop=0&hires=0-31]"
OPTIONS = {
    "speed": Option(float, 1.0, "time factor (0: as fast as possible)"),
    "loop": Option(flag, False, "start over at the end"),
    "hires": Option(parse_hires, frozenset(), "14-bit controllers (MSB CC numbers 0-31; default none)"),
}


class MidiFileDevice(Device):
    scheme = "midifile"

    def __init__(self, url: str, path: str, speed: float, loop: bool, alias: str | None = None,
                 store: ChannelStore | None = None, hires: frozenset[int] = frozenset()) -> None:
        super().__init__(url, alias, store)
        self.path, self.speed, self.loop = path, speed, loop
        self.events: list | None = None  # (seconds from start, bytes)
        self.decoder = Midi(hires)
        self.index, self.t0 = 0, 0
        self.length = 0.0  # seconds of one pass (the end of track)
        self.stale_after = None
        self._clock = time.monotonic_ns  # the host clock and the wait on it (a virtual pair in tests)
        self._sleep = self._stop.wait

    def _connect(self) -> None:
        if self.events is None:
            mido = require("mido", "mido", "midi", "MIDI files")
            try:
                mf = mido.MidiFile(self.path)
            except (OSError, ValueError, EOFError, KeyError, IndexError) as exc:  # mido on garbage
                raise DeviceFailed(f"{self.path} is not a readable MIDI file: {exc}") from exc
            t, events = 0.0, []
            for msg in mf:
                t += msg.time
                if not msg.is_meta and msg.type != "sysex":
                    events.append((t, bytes(msg.bytes())))
            self.events = events
            self.length = t
        self.index, self.t0 = 0, self._clock()

    def _read(self) -> list:
        if self.index >= len(self.events):
            if not self.loop or not self.events:
                raise EndOfStream(self.path)
            self.index = 0
            self.t0 = self.t0 + round(self.length / self.speed * 1e9) if self.speed > 0 else self._clock()
        t, data = self.events[self.index]
        if self.speed > 0:
            wait = (self.t0 + t / self.speed * 1e9 - self._clock()) / 1e9
            if wait > 0 and (self._sleep(min(wait, 0.1)) or wait > 0.1):
                return []
        self.index += 1
        self.counters.bytes += len(data)
        return self.decoder.feed(data, self._clock())


def make(url: URL, opts: dict, alias, store) -> MidiFileDevice:
    if not url.target:
        raise DeviceError(f"{url.text!r} names no file: expected {FORM}")
    if not os.path.isfile(url.target):
        raise DeviceError(f"MIDI file {url.target} not found (from {url.text!r})")
    return MidiFileDevice(url.text, url.target, opts["speed"], opts["loop"], alias, store, hires=opts["hires"])


def channels(url: URL, opts: dict) -> list[str]:
    from .midi import CHANNELS

    return list(CHANNELS)
