"""Serial devices simulated on a pty pair, byte-exact, answering their handshakes.

`PtyDevice(protocol, link)` opens a pty and points the symlink `link` at its
slave (like /dev/serial/by-id/...), so ``serial://LINK?protocol=...`` survives
`unplug()` (pty closed, link removed) and `plug()` (a new pty, the link moved).
The simulator streams only once the host sent the protocol's start command,
as the real device does; `sent` counts the frames written, `commands` logs the
bytes the host sent.
"""

from __future__ import annotations

import math
import os
import select
import struct
import threading
import time
import tty

from ..decoders import cyberglove, fivedt, opengloves, trackers
from .performer import Performer

STREAM_UNASKED = ("5dt16", "opengloves")
FLOCK_COMMANDS = {v[0]: k for k, v in trackers.FLOCK_FORMATS.items()}


def _word(v: float, full_scale: float) -> int:
    return max(-32768, min(32767, round(v / full_scale * 32768)))  # a real bird saturates, it does not wrap


def euler(values: dict, station: int = 1) -> tuple[float, float, float]:
    """(azimuth, elevation, roll) in degrees of a tracker's quaternion (azimuth about Z, then elevation
    about Y, then roll about X)."""
    w, x, y, z = (values[f"s{station}.q{c}"] for c in "wxyz")
    az = math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    el = math.degrees(math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x)))))
    roll = math.degrees(math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    return az, el, roll


def _flock_words(values: dict, range_in: float, fmt: str = "pos_angles") -> list[int]:
    """The record's words in format `fmt`: position within the transmitter's range (inches), angles
    (degrees), quaternion w x y z."""
    fields = trackers.FLOCK_FORMATS[fmt][1]
    angles = dict(zip(("az", "el", "roll"), euler(values)))
    out = []
    for f in fields:
        if f in "xyz":
            out.append(_word(values[f"s1.{f}"] / trackers.INCH, range_in))
        elif f in angles:
            out.append(_word(angles[f], 180.0))
        else:
            out.append(_word(values[f"s1.{f}"], 1.0))
    return out


def fastrak_ascii(values: dict, quat: bool, station: int = 1) -> bytes:
    """A FASTRAK ASCII record for `station`: position (Sxxx.xx inches), then the quaternion
    (Sx.xxxx) or Euler angles (Sxxx.xx degrees), each value followed by a space, then CR LF."""
    s = f"s{station}."
    pos = [values[s + c] / trackers.INCH for c in "xyz"]
    rest = [f"{values[s + 'q' + c]:7.4f} " for c in "wxyz"] if quat else [f"{a:7.2f} " for a in euler(values, station)]
    return (f"0{station} " + "".join(f"{v:7.2f} " for v in pos) + "".join(rest) + "\r\n").encode()


def frame(protocol: str, values: dict, k: int, flock_range: float = 36.0, flock_format: str = "pos_angles",
          stations: int = 1) -> bytes:
    """The bytes of frame `k` for `protocol` from performer values (glove or tracker); a FASTRAK's
    frame holds one record per station, 1 to `stations`, in station order (as the device sends them)."""
    if protocol == "5dt":
        f = [min(255, int(values[c] * 255)) for c in fivedt.CLASSIC_CHANNELS[:5]]
        return fivedt.encode_classic(f, int(values["pitch"] * 255 / 180), int(values["roll"] * 255 / 180))
    if protocol == "5dt16":
        base = [values[c] for c in fivedt.CLASSIC_CHANNELS[:5]]
        return fivedt.encode_16([int(base[i % 5] * 4095) for i in range(16)])
    if protocol == "cyberglove":
        base = [values[c] for c in fivedt.CLASSIC_CHANNELS[:5]]
        return cyberglove.encode([1 + int(base[i % 5] * 253) for i in range(18)], status=4 | 2 * (k // 100 % 2))
    if protocol == "opengloves":
        keys = dict(zip("ABCDE", (int(values[c] * 1023) for c in fivedt.CLASSIC_CHANNELS[:5])))
        return opengloves.encode(keys, flags=("L",) if values["thumb"] > 0.7 else ())
    if protocol == "fastrak":
        out = b""
        for n in range(1, stations + 1):
            pos = tuple(values[f"s{n}.{c}"] / trackers.INCH for c in "xyz")
            quat = tuple(values[f"s{n}.q{c}"] for c in "wxyz")
            out += trackers.encode_fastrak(n, pos, quat)
        return out
    if protocol == "flock":
        return trackers.encode_flock_words(_flock_words(values, flock_range, flock_format))
    raise ValueError(f"no pty simulator for protocol {protocol!r}")


class PtyDevice:
    """A wire-level serial device on a pty. rate: frames per second.

    A FASTRAK starts in ASCII with the power-up output list (position, Euler angles,
    CR LF); ``f``/``F`` switch to binary/ASCII, ``O1,...\\r`` sets station 1's list
    (quaternion with item 11), ``C``/``c`` start/stop streaming.

    flock_range: the bird's transmitter range in inches (36 standard, 144 extended); positions
    beyond it saturate. A bird answers ``B`` with one record and stops streaming, takes
    ``P`` 35 1 as group mode (its address byte, `flock_address`, after each record),
    the format commands (``V W Y \\ ]``), ``@`` to stream and ``?`` to stop.
    `flock_format` is its format before any command (a bird set up by an earlier session).
    streaming: already streaming when plugged (left on by an earlier session).
    stations: a FASTRAK's stations (1-3: the head, the left and the right wrist of the body
    performer, `Performer`'s s1-s3), each frame a record of each.
    """

    def __init__(self, protocol: str, link: str, rate: float = 100.0, seed: int = 0,
                 flock_range: float = 36.0, flock_address: int = 1, flock_format: str = "pos_angles",
                 streaming: bool = False, stations: int = 1) -> None:
        self.protocol = protocol
        if not 1 <= stations <= 3:
            raise ValueError(f"stations={stations}: the simulated FASTRAK has 1 to 3")
        self.stations = stations
        self.flock_range = flock_range
        self.flock_address = flock_address
        self.flock_format = flock_format
        self.stream_at_plug = streaming
        self.group = False
        self.binary = False  # FASTRAK: ASCII at power-up
        self.quat = False    # FASTRAK: station 1's list has the quaternion (item 11), not Euler (4)
        self._line = bytearray()  # a FASTRAK O command being received
        self._param: bytearray | None = None  # a Flock change-value command being received
        self.link = link
        self.rate = rate
        kind = "tracker" if protocol in ("fastrak", "flock") else "glove"
        self.performer = Performer(kind, seed)
        frame(protocol, self.performer.values(0.0), 0)  # an unknown protocol fails here
        self.sent = 0
        self.unsent = 0  # frames the line could not take (nobody read the port)
        self.partial = 0  # of those, frames cut off mid-way (the host sees a broken frame)
        self.commands = bytearray()
        self.master = self.slave = -1
        self.streaming = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> "PtyDevice":
        self.plug()
        self._thread = threading.Thread(target=self._run, name=f"pty-{self.protocol}", daemon=True)
        self._thread.start()
        return self

    def plug(self) -> None:
        """Attach: a fresh pty, the link pointing at its slave, streaming off until asked."""
        with self._lock:
            master, slave = os.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            tmp = self.link + ".tmp"
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(os.ttyname(slave), tmp)
            os.replace(tmp, self.link)
            self.master, self.slave = master, slave
            self.streaming = self.protocol in STREAM_UNASKED or self.stream_at_plug

    def unplug(self) -> None:
        """Detach: close both ends (the host's reads fail) and remove the link."""
        with self._lock:
            for fd in (self.master, self.slave):
                if fd >= 0:
                    os.close(fd)
            self.master = self.slave = -1
            self.streaming = False
            if os.path.lexists(self.link):
                os.unlink(self.link)

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(2)
        self.unplug()

    def __enter__(self) -> "PtyDevice":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _answer(self, data: bytes) -> None:
        self.commands += data
        p = self.protocol
        for b in data:
            c = bytes([b])
            if p == "5dt":
                if c == b"A":
                    self._write(b"U")
                elif c == b"D":
                    self.streaming = True
                elif c == b"C":
                    self._write(self._frame(self.sent))
            elif p == "cyberglove":
                self.streaming = c == b"S" or (self.streaming and b != 0x03)
            elif p == "fastrak":
                if self._line or c == b"O":
                    self._line += c
                    if c == b"\r":
                        station, _, items = bytes(self._line[1:-1]).partition(b",")
                        if station == b"1":
                            self.quat = b"11" in items.split(b",")
                        self._line = bytearray()
                elif c in (b"f", b"F"):
                    self.binary = c == b"f"
                else:
                    self.streaming = c == b"C" or (self.streaming and c != b"c")
            elif p == "flock":
                if self._param is not None:
                    self._param.append(b)
                    if len(self._param) == 2:
                        if self._param[0] == 35:
                            self.group = bool(self._param[1])
                        self._param = None
                elif c == b"P":
                    self._param = bytearray()
                elif c == b"B":
                    self.streaming = False
                    self._write(self._frame(self.sent))
                elif c in FLOCK_COMMANDS:
                    self.flock_format = FLOCK_COMMANDS[c]
                else:
                    self.streaming = c == b"@" or (self.streaming and c != b"?")

    def _frame(self, k: int) -> bytes:
        values = self.performer.values(k / self.rate)
        if self.protocol == "fastrak":
            ns = range(1, self.stations + 1)
            if not self.binary:
                return b"".join(fastrak_ascii(values, self.quat, n) for n in ns)
            if not self.quat:
                out = b""
                for n in ns:
                    pos = tuple(values[f"s{n}.{c}"] / trackers.INCH for c in "xyz")
                    out += f"0{n} ".encode() + struct.pack("<6f", *pos, *euler(values, n)) + b" "
                return out
        data = frame(self.protocol, values, k, self.flock_range, self.flock_format, self.stations)
        if self.protocol == "flock" and self.group:
            data += bytes([self.flock_address])
        return data

    def _write(self, data: bytes) -> bool:
        """Write a whole frame or none of it: a device does not send half a frame because the
        host is slow. The line (the pty's buffer) full: the frame is lost, False."""
        try:
            if not select.select([], [self.master], [], 0)[1]:
                return False  # nobody reads: the frame is lost on the line, as on a real port
            n = os.write(self.master, data)
            while n < len(data):  # a partial write: finish the frame once the line drains a little
                if not select.select([], [self.master], [], 0.05)[1]:
                    self.partial += 1
                    return False
                n += os.write(self.master, data[n:])
            return True
        except (BlockingIOError, OSError):
            return False

    def _run(self) -> None:
        period = 1.0 / self.rate
        next_t = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                master = self.master
            if master < 0:
                self._stop.wait(0.01)
                continue
            timeout = max(0.0, next_t - time.monotonic())
            try:
                ready, _, _ = select.select([master], [], [], timeout)
                with self._lock:
                    if self.master != master:
                        continue
                    if ready:
                        self._answer(os.read(master, 1024))
                    now = time.monotonic()
                    if now >= next_t:
                        next_t = max(next_t + period, now - period)
                        if self.streaming:
                            k = self.sent
                            if self._write(self._frame(k)):
                                self.sent += 1
                            else:
                                self.unsent += 1  # the host did not read: lost on the line
            except OSError:
                self._stop.wait(0.01)  # unplugged between select and read
