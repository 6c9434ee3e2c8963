"""Tracker decoders: Polhemus FASTRAK binary records, Ascension Flock of Birds.

FASTRAK binary record (32 bytes): ``'0'``, station digit, status char (space or
A-F), 3 x float32 LE position (inches), 4 x float32 LE quaternion w x y z, a
trailing space. Output channels ``sN.x sN.y sN.z`` (metres), ``sN.qw .. sN.qz``.

Flock of Birds: 16-bit words, low byte first; only the first byte of a record
has bit7 set. word = int16((msb << 9) | ((lsb & 0x7F) << 2)). Scales: position
x 36/32768 inches, angles x 180/32768 degrees, quaternion x 1/32768.
"""

from __future__ import annotations

import math
import struct

from ..base import Sample
from .base import Decoder

INCH = 0.0254
_FT = struct.Struct("<3f4f")


class Fastrak(Decoder):
    name = "fastrak"

    def __init__(self, stations: int = 4) -> None:
        super().__init__()
        self.stations = stations

    def channels(self) -> list[str]:
        return [f"s{n}.{c}" for n in range(1, self.stations + 1)
                for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]

    def _decode(self, t_ns: int) -> list[Sample]:
        buf, out = self.buf, []
        while buf:
            if not self._seek(buf.find(b"0")):
                break
            if len(buf) < 32:
                # a partial record can only start with '0' digit status
                if len(buf) >= 2 and not 0x31 <= buf[1] <= 0x39 or len(buf) >= 3 and buf[2] not in b" ABCDEF":
                    self.errors += 1
                    self._skip(1)
                    continue
                break
            st, status, end = buf[1], buf[2], buf[31]
            if not (0x31 <= st <= 0x30 + self.stations) or status not in b" ABCDEF" or end != 0x20:
                self.errors += 1
                self._skip(1)
                continue
            vals = _FT.unpack_from(buf, 3)
            if not all(math.isfinite(v) for v in vals):
                self.errors += 1
                self._skip(1)
                continue
            del buf[:32]
            self.frames += 1
            s = f"s{st - 0x30}."
            out += [Sample(s + "x", vals[0] * INCH, t_ns), Sample(s + "y", vals[1] * INCH, t_ns),
                    Sample(s + "z", vals[2] * INCH, t_ns), Sample(s + "qw", vals[3], t_ns),
                    Sample(s + "qx", vals[4], t_ns), Sample(s + "qy", vals[5], t_ns),
                    Sample(s + "qz", vals[6], t_ns)]
        return out


def encode_fastrak(station: int, pos_in: tuple, quat_wxyz: tuple, status: bytes = b" ") -> bytes:
    """One binary record: position in inches, quaternion w x y z."""
    return b"0" + str(station).encode() + status + _FT.pack(*pos_in, *quat_wxyz) + b" "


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


def _scale(ch: str) -> float:
    return _POS if ch in "xyz" else _ANG if ch in ("az", "el", "roll") else _Q


class Flock(Decoder):
    """Flock of Birds records in one of FLOCK_FORMATS, for one station (channels ``sN.*``)."""

    name = "flock"

    def __init__(self, format: str = "pos_angles", station: int = 1) -> None:  # noqa: A002
        super().__init__()
        if format not in FLOCK_FORMATS:
            raise ValueError(f"format={format!r}: expected one of {', '.join(FLOCK_FORMATS)}")
        self.command, names = FLOCK_FORMATS[format]
        self.names = [f"s{station}.{c}" for c in names]
        self.scales = [_scale(c) for c in names]
        self.size = 2 * len(names)

    def channels(self) -> list[str]:
        return list(self.names)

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
            rec = buf[:size]
            words = []
            for k in range(0, size, 2):
                w = ((rec[k + 1] & 0x7F) << 9 | (rec[k] & 0x7F) << 2) & 0xFFFF
                words.append(w - 0x10000 if w & 0x8000 else w)
            del buf[:size]
            self.frames += 1
            out += [Sample(n, w * s, t_ns) for n, w, s in zip(self.names, words, self.scales)]
        return out


def encode_flock_words(words: list[int]) -> bytes:
    """A record from int16 words (the low 2 bits are lost on the wire, as on the device)."""
    out = bytearray()
    for k, w in enumerate(words):
        u = w & 0xFFFF
        lsb, msb = (u >> 2) & 0x7F, (u >> 9) & 0x7F
        out += bytes([lsb | (0x80 if k == 0 else 0), msb])
    return bytes(out)
