"""``midi://PORT?hires=0-31``: a MIDI input through mido (rtmidi); PORT matches a port name or part of it.

``hires`` names the controllers (MSB CC 0..31) sent as 14-bit pairs with
their LSB on CC n+32; by default none, every CC is its own channel (see
decoders.midi).

With mido's rtmidi backend (the default) the port is opened through
python-rtmidi *without* a Python callback and polled from the device thread
(every 2 ms at most): a Python callback would run on JACK's/ALSA's thread and
need the GIL, and closing the port while that thread waits for it deadlocks.
Other mido backends use mido's callback, which only queues bytes. Decoding
(14-bit CC pairs, NRPN; see decoders.midi) happens on the device thread. A port
missing when the device starts fails it (one line listing the ports there
are); one that disappears later is reported lost and reopened when it returns. The backend is mido's (MIDO_BACKEND, e.g.
``mido.backends.rtmidi/UNIX_JACK``).

JACK delivers MIDI between clients one process cycle at a time: in its default
asynchronous mode a client late for a cycle loses that cycle's events (a
note-off never arrives). Run jackd with realtime scheduling (the default with
``jackd -R``, and rtprio for the user) or in sync mode (``jackd -S``) for a show;
ALSA's sequencer (the rtmidi default on Linux) queues events in the kernel and
has no such loss.
"""

from __future__ import annotations

import queue
import time

from ..base import ChannelStore, Device
from ..decoders.midi import Midi, parse_hires
from ..errors import DeviceError, DeviceFailed, DeviceLost, require
from ..registry import URL, Option

FORM = "midi://PORT[?hires=0-31] (a port name, or a part of one; see `mimesys devices`)"
OPTIONS = {
    "check": Option(float, 1.0, "seconds between checks that the port still exists"),
    "hires": Option(parse_hires, frozenset(), "14-bit controllers: MSB CC numbers (0-31, or 1,7,10-12) "
                    "whose CC n+32 is their LSB (default: none)"),
}
CHANNELS = ["cc.CH.N", "note.CH.N", "bend.CH", "nrpn.CH.N", "program.CH", "pressure.CH", "aftertouch.CH.N"]


def find_port(names: list[str], wanted: str) -> str | None:
    """The port called `wanted`, else the first whose name contains it (case-insensitive)."""
    if wanted in names:
        return wanted
    low = wanted.lower()
    return next((n for n in names if low in n.lower()), None)


class MidiDevice(Device):
    scheme = "midi"

    def __init__(self, url: str, wanted: str, check: float, alias: str | None = None,
                 store: ChannelStore | None = None, hires: frozenset[int] = frozenset()) -> None:
        super().__init__(url, alias, store)
        self.wanted, self.check = wanted, check
        self.decoder = Midi(hires)
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self.port = None
        self.port_name: str | None = None
        self._next_check = 0.0
        self.stale_after = None  # a fader desk is silent while nobody touches it

    def _callback(self, msg) -> None:  # backend thread: queue only
        self.queue.put((time.monotonic_ns(), msg.bytes()))

    def _connect(self) -> None:
        mido = require("mido", "mido", "midi", "MIDI input")
        names = mido.get_input_names()
        name = find_port(names, self.wanted)
        if name is None:
            why = f"no MIDI input port matching {self.wanted!r} (ports: {', '.join(names) or 'none'})"
            raise (DeviceError if self._connected_once else DeviceFailed)(why)
        if mido.backend.name == "mido.backends.rtmidi":
            self.port = self._open_rtmidi(mido, name)
        else:
            self.port = mido.open_input(name, callback=self._callback)
        self.port_name = name
        self._next_check = time.monotonic() + self.check

    def _open_rtmidi(self, mido, name: str):
        rtmidi = require("rtmidi", "python-rtmidi", "midi", "MIDI input")
        api = mido.backend.api
        port = rtmidi.MidiIn(getattr(rtmidi, f"API_{api}") if api else rtmidi.API_UNSPECIFIED, name="mimesys")
        ports = port.get_ports()
        # mido lists the same ports in the same order (it may add " 1" to duplicates)
        index = ports.index(name) if name in ports else mido.get_input_names().index(name)
        port.ignore_types(sysex=True, timing=True, active_sense=True)
        port.open_port(index, "mimesys-in")
        return port

    def _read(self) -> list:
        out = []
        if self.port is not None and hasattr(self.port, "get_message"):  # polled python-rtmidi port
            msg = self.port.get_message()
            if msg is None:
                self._stop.wait(0.002)
            while msg is not None:
                data = bytes(msg[0])
                self.counters.bytes += len(data)
                out += self.decoder.feed(data, time.monotonic_ns())
                msg = self.port.get_message()
        else:
            try:
                t, data = self.queue.get(timeout=0.1)
                while True:
                    self.counters.bytes += len(data)
                    out += self.decoder.feed(bytes(data), t)
                    t, data = self.queue.get_nowait()
            except queue.Empty:
                pass
        self.counters.parse_errors = self.decoder.errors
        if time.monotonic() >= self._next_check:
            self._next_check = time.monotonic() + self.check
            mido = require("mido", "mido", "midi", "MIDI input")
            if self.port_name not in mido.get_input_names():
                if out:
                    self._emit(out)  # what arrived before the port went is still good
                raise DeviceLost(f"MIDI port {self.port_name!r} disappeared")
        return out

    def _disconnect(self) -> None:
        port, self.port = self.port, None
        if port is None:
            return
        if hasattr(port, "close_port"):
            port.close_port()
            port.delete()
        else:
            port.close()


def make(url: URL, opts: dict, alias, store) -> MidiDevice:
    if not url.target:
        raise ValueError(f"{url.text!r} names no port: expected {FORM}")
    return MidiDevice(url.text, url.target, opts["check"], alias, store, hires=opts["hires"])


def channels(url: URL, opts: dict) -> list[str]:
    return list(CHANNELS)
