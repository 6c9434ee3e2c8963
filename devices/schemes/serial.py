"""``serial:///dev/ttyUSB0?protocol=5dt|5dt16|cyberglove|opengloves|fastrak|flock``.

Opens the port with pyserial (any pyserial URL works as the path too, e.g.
``loop://``), performs the protocol's handshake and streams:

- 5dt: ``A`` -> expects ``U`` (0x55) within `answer` seconds, then ``D`` (stream);
- cyberglove: ``S`` (stream), 0x03 on close;
- fastrak: ``O<n>,2,11,0\\r`` per station (xyz + quaternion; ``orient=euler``:
  ``O<n>,2,4,0\\r``), ``f`` (binary) + ``C`` (continuous), ``c`` on close; ASCII
  records (the power-up default, e.g. ``handshake=0``) are decoded too;
- flock: ``B`` (point mode: a bird still streaming from an earlier session stops),
  then in group mode ``P`` 35 1 (group mode on; unconfirmed), the format command
  (``Y`` for pos_angles...) + ``@`` (stream), ``?`` on close;
- 5dt16, opengloves: stream unasked.

A closed or vanished port (pty closed, USB pulled) raises in the read; the
supervisor reopens the same path with backoff, handshake included. A port that
cannot be opened when the device starts (no such path, not a serial port,
busy, no permission) fails the device for good with one line saying so.
"""

from __future__ import annotations

import os
import time

from ..base import ChannelStore, Device
from ..decoders import SERIAL, CyberGlove, Fastrak, FiveDT16, FiveDTClassic, Flock, OpenGloves
from ..decoders.trackers import FLOCK_FORMATS
from ..errors import DeviceError, DeviceFailed, require
from ..registry import URL, Option, flag

FORM = "serial:///dev/ttyUSB0?protocol=" + "|".join(SERIAL)
OPTIONS = {
    "protocol": Option(str, None, "one of " + ", ".join(SERIAL)),
    "baud": Option(int, 0, "baud rate (default: the protocol's)"),
    "handshake": Option(flag, True, "send the protocol's start commands"),
    "answer": Option(float, 1.0, "seconds to wait for a handshake answer"),
    "checksum": Option(str, "count", "5dt: count (verify, count mismatches), sum8 (drop them) or none"),
    "sensors": Option(int, 0, "cyberglove: 18 or 22 (0: either)"),
    "max": Option(int, 1023, "opengloves/5dt16: the raw maximum (1023, 4095)"),
    "format": Option(str, "pos_angles", "flock: " + ", ".join(FLOCK_FORMATS)),
    "station": Option(int, 1, "flock: station number of the channels"),
    "stations": Option(int, 4, "fastrak: number of stations; flock group mode: birds' addresses 1..N"),
    "orient": Option(str, "quat", "fastrak: the binary orientation item, quat (11) or euler (4)"),
    "group": Option(flag, False, "flock: group mode (several birds, each record followed by its address)"),
    "range": Option(float, 36.0, "flock: position full scale in inches (36; 144: extended-range transmitter)"),
}
BAUD = {"5dt": 19200, "5dt16": 115200, "cyberglove": 115200, "opengloves": 115200,
        "fastrak": 115200, "flock": 115200}


def decoder_for(protocol: str, opts: dict):
    if protocol == "5dt":
        return FiveDTClassic(checksum=opts["checksum"])
    if protocol == "5dt16":
        return FiveDT16(maximum=opts["max"] if opts["max"] != 1023 else 4095)
    if protocol == "cyberglove":
        return CyberGlove(sensors=opts["sensors"])
    if protocol == "opengloves":
        return OpenGloves(maximum=opts["max"])
    if protocol == "fastrak":
        return Fastrak(stations=opts["stations"], orient=opts["orient"])
    return Flock(format=opts["format"], station=opts["station"], group=opts["group"], range=opts["range"],
                 stations=opts["stations"])


class SerialDevice(Device):
    scheme = "serial"

    def __init__(self, url: str, path: str, protocol: str, opts: dict,
                 alias: str | None = None, store: ChannelStore | None = None) -> None:
        super().__init__(url, alias, store)
        self.path = path
        self.protocol = protocol
        self.opts = opts
        self.baud = opts["baud"] or BAUD[protocol]
        self.decoder = decoder_for(protocol, opts)
        self.port = None
        self._opened_once = False  # the port opened once: a later failure to open is an unplug

    def channels(self) -> list[str]:
        return self.decoder.channels()

    def _connect(self) -> None:
        serial = require("serial", "pyserial", "serial", "serial input")
        try:
            self.port = serial.serial_for_url(self.path, baudrate=self.baud, timeout=0.05,
                                              write_timeout=0.5)
        except (serial.SerialException, OSError, ValueError) as exc:
            if not self._opened_once:
                errno_ = getattr(exc, "errno", None)
                why = os.strerror(errno_) if errno_ else str(exc)
                raise DeviceFailed(f"cannot open serial port {self.path}: {why}") from exc
            raise DeviceError(f"cannot open serial port {self.path}: {exc}") from exc
        self._opened_once = True
        self.decoder.buf.clear()  # bytes of a previous connection are not part of this one
        if self.opts["handshake"]:
            self._handshake()

    def _handshake(self) -> None:
        p, proto = self.port, self.protocol
        if proto == "5dt":
            p.reset_input_buffer()
            p.write(b"A")
            deadline = time.monotonic() + self.opts["answer"]
            got = b""
            while time.monotonic() < deadline and b"U" not in got:
                got += p.read(max(1, p.in_waiting))
            if b"U" not in got:
                raise DeviceError(f"5DT glove on {self.path} did not answer 'A' with 'U' "
                                  f"(got {got[:16]!r})")
            p.write(b"D")
        elif proto == "cyberglove":
            p.write(b"S")
        elif proto == "fastrak":
            # per station: output list xyz (2), quaternion (11) or Euler (4), space (0); binary, continuous
            item = 11 if self.opts["orient"] == "quat" else 4
            lists = b"".join(b"O%d,2,%d,0\r" % (n, item) for n in range(1, self.opts["stations"] + 1))
            p.write(lists + b"fC")
        elif proto == "flock":
            p.write(b"B")  # point mode first: a bird left streaming takes the set-up that follows
            time.sleep(0.02)
            p.reset_input_buffer()  # its stream, and the one record B answers with
            group = b"P\x23\x01" if self.opts["group"] else b""
            p.write(group + FLOCK_FORMATS[self.opts["format"]][0] + b"@")

    def _read(self) -> list:
        p = self.port
        data = p.read(p.in_waiting or 1)
        if not data:
            return []
        n = p.in_waiting
        if n:
            data += p.read(n)
        self.counters.bytes += len(data)
        out = self.decoder.feed(data, time.monotonic_ns())
        self.counters.parse_errors = self.decoder.errors
        self.counters.dropped_bytes = self.decoder.dropped
        return out

    def _disconnect(self) -> None:
        p, self.port = self.port, None
        if p is None:
            return
        try:
            stop = {"cyberglove": b"\x03", "fastrak": b"c", "flock": b"?"}.get(self.protocol)
            if stop and self.opts["handshake"]:
                p.write(stop)
        except Exception:
            self.counters.errors += 1  # the port is already gone: nothing to stop
        finally:
            p.close()


def _protocol(url: URL, opts: dict) -> str:
    proto = opts["protocol"]
    if proto not in SERIAL:
        raise ValueError(f"{url.text!r} needs protocol=one of {', '.join(SERIAL)} "
                         f"(got {proto!r}): expected {FORM}")
    return proto


def make(url: URL, opts: dict, alias, store) -> SerialDevice:
    proto = _protocol(url, opts)
    if not url.target:
        raise ValueError(f"{url.text!r} names no port: expected {FORM}")
    decoder_for(proto, opts)  # bad protocol options fail here, not on the device thread
    return SerialDevice(url.text, url.target, proto, opts, alias, store)


def channels(url: URL, opts: dict) -> list[str]:
    return decoder_for(_protocol(url, opts), opts).channels()
