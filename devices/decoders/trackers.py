"""Tracker decoders: Polhemus FASTRAK records (binary and ASCII), Ascension Flock of Birds.

FASTRAK record: ``'0'``, station digit, status char (space or A-F), then the
output list's values, then a space (list item 0) and/or CR LF (item 1):

- binary (after ``f``): float32 LE, position x y z (inches, item 2), then the
  quaternion w x y z (item 11, ``orient="quat"``) or Euler az el roll (degrees,
  item 4, ``orient="euler"``);
- ASCII (the power-up default, after ``F``): each value as text (``Sxxx.xx``,
  ``Sx.xxxx``) separated by spaces, ending CR LF; 3 values are a position, 6 a
  position and Euler angles (the power-up list 2,4,1), 7 a position and quaternion.

Channels ``sN.x sN.y sN.z`` (metres), ``sN.qw .. sN.qz``, ``sN.az sN.el sN.roll``.

Flock of Birds: 16-bit words, low byte first; only the first byte of a record
has bit7 set. word = int16((msb << 9) | ((lsb & 0x7F) << 2)). Scales: position
x `range`/32768 inches (36 standard, 144 extended-range transmitter), angles x
180/32768 degrees, quaternion x 1/32768. In group mode (several birds on one
line) each record is followed by the bird's address byte (1..14), which names
its station.
"""

from __future__ import annotations

import math
import struct

from ..base import Sample
from .base import Decoder

INCH = 0.0254
_ASCII = frozenset(b" +-.0123456789")
MAX_ASCII = 120  # header + 7 values of ~10 characters + CR LF, with room
_QUAT = ("qw", "qx", "qy", "qz")
_EULER = ("az", "el", "roll")


class Fastrak(Decoder):
    """FASTRAK records, binary or ASCII (told apart per record). orient: the binary output list's
    orientation item, "quat" (11, what the adapter asks for) or "euler" (4)."""

    name = "fastrak"

    def __init__(self, stations: int = 4, orient: str = "quat") -> None:
        super().__init__()
        if orient not in ("quat", "euler"):
            raise ValueError(f"orient={orient!r}: expected quat or euler")
        self.stations = stations
        self.orient = _QUAT if orient == "quat" else _EULER
        self._binary = struct.Struct(f"<{3 + len(self.orient)}f")
        self.ascii_records = 0

    def channels(self) -> list[str]:
        return [f"s{n}.{c}" for n in range(1, self.stations + 1) for c in ("x", "y", "z") + _QUAT + _EULER]

    def _header_ok(self, buf) -> bool | None:
        """Whether buf starts with a plausible record header; None: too short to tell."""
        if len(buf) >= 2 and not 0x31 <= buf[1] <= 0x30 + self.stations:
            return False
        if len(buf) >= 3 and buf[2] not in b" ABCDEF":
            return False
        return None if len(buf) < 3 else True

    def _ascii_end(self, buf) -> int | None:
        """End (after CR LF) of an ASCII record at buf[0]; -1 if it is not one; None: not known yet."""
        j = 3
        while j < len(buf) and j < MAX_ASCII:
            b = buf[j]
            if b == 0x0D:
                if j + 1 >= len(buf):
                    return None
                return j + 2 if buf[j + 1] == 0x0A else -1
            if b not in _ASCII:
                return -1
            j += 1
        return None if j < MAX_ASCII else -1

    def _emit(self, st: int, names: tuple, vals, t_ns: int, out: list) -> None:
        s = f"s{st - 0x30}."
        out += [Sample(s + c, v * INCH, t_ns) for c, v in zip("xyz", vals[:3])]
        out += [Sample(s + c, v, t_ns) for c, v in zip(names, vals[3:])]
        self.frames += 1

    def _decode(self, t_ns: int) -> list[Sample]:
        buf, out = self.buf, []
        while buf:
            while buf[:1] in (b"\r", b"\n"):
                del buf[:1]  # the CR LF of the record before (output list item 1): not garbage
            if not buf or not self._seek(buf.find(b"0")):
                break
            head = self._header_ok(buf)
            if head is None:
                break
            if not head:
                self.errors += 1
                self._skip(1)
                continue
            st = buf[1]
            end = self._ascii_end(buf)
            if end is None:
                break
            if end > 0:  # text up to a CR LF: an ASCII record, unless no output list makes it
                try:
                    vals = [float(x) for x in bytes(buf[3:end - 2]).split()]
                except ValueError:
                    vals = []
                names = {3: (), 6: _EULER, 7: _QUAT}.get(len(vals))
                if names is not None and all(map(math.isfinite, vals)):
                    del buf[:end]
                    self.ascii_records += 1
                    self._emit(st, names, vals, t_ns, out)
                    continue
                # else a binary record whose first float bytes read as text and CR LF (0x0D 0x0A)
            size = 3 + self._binary.size
            if len(buf) < size + 1:
                break
            term = 1 if buf[size] == 0x20 else 2 if buf[size:size + 2] == b"\r\n" else 0
            if term == 0 and len(buf) < size + 2:
                break
            if term == 1 and len(buf) >= size + 3 and buf[size + 1:size + 3] == b"\r\n":
                term = 3  # space, then CR LF (output list ...,0,1)
            vals = self._binary.unpack_from(buf, 3)
            if term == 0 or not all(math.isfinite(v) for v in vals):
                self.errors += 1
                self._skip(end if end > 0 else 1)  # a broken text line goes whole, CR LF to CR LF
                continue
            del buf[:size + term]
            self._emit(st, self.orient, vals, t_ns, out)
        return out


def encode_fastrak(station: int, pos_in: tuple, quat_wxyz: tuple, status: bytes = b" ") -> bytes:
    """One binary record: position in inches, quaternion w x y z."""
    return b"0" + str(station).encode() + status + struct.pack("<3f4f", *pos_in, *quat_wxyz) + b" "


FLOCK_FORMATS = {
    # name: (command byte, channels, scale per channel)
    "pos": (b"V", ("x", "y", "z")),
    "angles": (b"W", ("az", "el", "roll")),
    "pos_angles": (b"Y", ("x", "y", "z", "az", "el", "roll")),
    "quat": (b"\\", ("qw", "qx", "qy", "qz")),
    "pos_quat": (b"]", ("x", "y", "z", "qw", "qx", "qy", "qz")),
}
_POS = 36.0 / 32768.0 * INCH
_ANG = 180.0 / 32768.0
_Q = 1.0 / 32768.0
RANGES = (36, 72, 144)  # full-scale position (inches): standard, extended-range controller modes


def _scale(ch: str, range_in: float = 36.0) -> float:
    return range_in / 32768.0 * INCH if ch in "xyz" else _ANG if ch in ("az", "el", "roll") else _Q


class Flock(Decoder):
    """Flock of Birds records in one of FLOCK_FORMATS: for one station (channels ``sN.*``), or in
    group mode each record's trailing address byte names its station. range: full-scale inches."""

    name = "flock"

    def __init__(self, format: str = "pos_angles", station: int = 1, group: bool = False,  # noqa: A002
                 range: float = 36, stations: int = 14) -> None:  # noqa: A002
        super().__init__()
        if format not in FLOCK_FORMATS:
            raise ValueError(f"format={format!r}: expected one of {', '.join(FLOCK_FORMATS)}")
        if range not in RANGES:
            raise ValueError(f"range={range}: expected a full scale of {', '.join(map(str, RANGES))} inches")
        self.command, self.fields = FLOCK_FORMATS[format]
        self.station, self.group, self.stations = station, group, stations
        self.names = [f"s{station}.{c}" for c in self.fields]
        self.scales = [_scale(c, range) for c in self.fields]
        self.words = 2 * len(self.fields)
        self.size = self.words + (1 if group else 0)

    def channels(self) -> list[str]:
        if not self.group:
            return list(self.names)
        return [f"s{n}.{c}" for n in range(1, self.stations + 1) for c in self.fields]

    def _decode(self, t_ns: int) -> list[Sample]:
        buf, out, size = self.buf, [], self.size
        while buf:
            if not self._seek(next((k for k, b in enumerate(buf) if b & 0x80), -1)):
                break
            if len(buf) < size:
                j = next((k for k in range(1, len(buf)) if buf[k] & 0x80), -1)
                if j > 0:  # a new record started early: the partial one is broken
                    self.errors += 1
                    self._skip(j)
                    continue
                break
            j = next((k for k in range(1, size) if buf[k] & 0x80), -1)
            if j > 0:
                self.errors += 1
                self._skip(j)
                continue
            names = self.names
            if self.group:
                addr = buf[self.words]
                if not 1 <= addr <= self.stations:
                    self.errors += 1  # no bird has that address: not a record boundary
                    self._skip(1)
                    continue
                names = [f"s{addr}.{c}" for c in self.fields]
            rec = buf[:self.words]
            words = []
            for k in range(0, self.words, 2):
                w = ((rec[k + 1] & 0x7F) << 9 | (rec[k] & 0x7F) << 2) & 0xFFFF
                words.append(w - 0x10000 if w & 0x8000 else w)
            del buf[:size]
            self.frames += 1
            out += [Sample(n, w * s, t_ns) for n, w, s in zip(names, words, self.scales)]
        return out


def encode_flock_words(words: list[int]) -> bytes:
    """A record from int16 words (the low 2 bits are lost on the wire, as on the device)."""
    out = bytearray()
    for k, w in enumerate(words):
        u = w & 0xFFFF
        lsb, msb = (u >> 2) & 0x7F, (u >> 9) & 0x7F
        out += bytes([lsb | (0x80 if k == 0 else 0), msb])
    return bytes(out)
