"""``loop://NAME?protocol=P``: an in-process device for tests and tools.

Bytes written with `write(data)` (or `devices.schemes.loop.write(NAME, data)`
from anywhere in the process) are decoded by the serial protocol `P`
(``protocol=samples``: `push` samples directly) on the device's thread, like
bytes from a port.
"""

from __future__ import annotations

import queue
import time

from ..base import ChannelStore, Device, Sample
from ..decoders import SERIAL
from ..registry import URL, Option
from . import serial as serial_scheme

FORM = "loop://NAME[?protocol=samples|" + "|".join(SERIAL) + "]"
OPTIONS = {k: v for k, v in serial_scheme.OPTIONS.items() if k not in ("baud", "handshake", "answer")}
OPTIONS["protocol"] = Option(str, "samples", "samples, or a serial protocol to decode")
_loops: dict[str, "LoopDevice"] = {}


class LoopDevice(Device):
    scheme = "loop"

    def __init__(self, url: str, name: str, protocol: str, opts: dict,
                 alias: str | None = None, store: ChannelStore | None = None) -> None:
        super().__init__(url, alias or name, store)
        self.name = name
        self.decoder = None if protocol == "samples" else serial_scheme.decoder_for(protocol, opts)
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        _loops[name] = self

    def write(self, data: bytes) -> None:
        self.queue.put(bytes(data))

    def push(self, channel: str, value) -> None:
        self.queue.put(Sample(channel, value, time.monotonic_ns()))

    def fail(self, exc: Exception) -> None:
        """Make the device thread raise `exc` (to exercise supervision)."""
        self.queue.put(exc)

    def _read(self) -> list:
        try:
            item = self.queue.get(timeout=0.1)
        except queue.Empty:
            return []
        if item is None:
            return []  # close() woke us
        if isinstance(item, Exception):
            raise item
        if isinstance(item, Sample):
            return [item]
        self.counters.bytes += len(item)
        if self.decoder is None:
            raise TypeError("loop://?protocol=samples takes push(), not bytes")
        out = self.decoder.feed(item, time.monotonic_ns())
        self.counters.parse_errors = self.decoder.errors
        return out

    def _interrupt(self) -> None:
        self.queue.put(None)

    def close(self, timeout: float = 2.0) -> None:
        super().close(timeout)
        if _loops.get(self.name) is self:
            del _loops[self.name]


def write(name: str, data: bytes) -> None:
    _loops[name].write(data)


def make(url: URL, opts: dict, alias, store) -> LoopDevice:
    proto = opts["protocol"]
    if proto != "samples" and proto not in SERIAL:
        raise ValueError(f"protocol={proto!r} in {url.text!r}: expected {FORM}")
    return LoopDevice(url.text, url.target or "loop", proto, opts, alias, store)
