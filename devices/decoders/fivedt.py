"""5DT Data Glove decoders: classic 5-sensor serial, Data Glove 16 serial, 5DT USB (HID).

Layouts (reference/devices.md):
- classic: 9 bytes ``0x80 thumb index middle ring little pitch roll checksum``,
  sometimes a 10th trailer byte (0x55, 0x40, 0x01); fingers /255, pitch and roll
  180*b/255 degrees. Data bytes may be 0x80 too, so a sync byte alone proves
  nothing (see `FiveDTClassic`). The checksum algorithm is unconfirmed (the low
  byte of the sum of bytes 0..7 is assumed): mismatches are counted by default
  and dropped only with ``checksum="sum8"``.
- 16: ``< D`` + 16 x uint16 BE + checksum + ``>`` (36 bytes), info packets
  ``< I v1 v2 hand wired >`` (7 bytes) interleaved.
- USB: 64-byte HID reports of 16 x int16 BE, 12-bit (/4096).
"""

from __future__ import annotations

import struct

from ..base import Sample
from .base import Decoder, sum8

CLASSIC_CHANNELS = ("thumb", "index", "middle", "ring", "little", "pitch", "roll")
SENSOR14 = ("thumb_near", "thumb_far", "thumb_index", "index_near", "index_far", "index_middle",
            "middle_near", "middle_far", "middle_ring", "ring_near", "ring_far", "ring_little",
            "little_near", "little_far")
_TRAILERS = (0x55, 0x40, 0x01)


class FiveDTClassic(Decoder):
    """5DT Data Glove 5 classic serial reports.

    A report starts with 0x80, but so may any data byte (a finger at 128, the
    glove at 90 degrees), so a sync byte alone proves nothing. After garbage,
    at start or mid-stream the decoder hunts: a candidate is taken only when the
    next report's sync (0x80, or a trailer and 0x80) follows it exactly, and a
    candidate whose checksum fails gives way to a later 0x80 within it whose
    report checks out. Locked, a report that starts where the last one ended is
    taken at once when its checksum agrees; a byte that is not a sync where one
    is due sends the decoder hunting again (one report of latency, then locked).

    checksum (the algorithm is unconfirmed: the low byte of the sum of bytes
    0..7 is assumed):
    - ``count`` (default): verify and count mismatches (`checksum_errors`); a
      mismatching report is taken once the next sync confirms its place. After
      `PROVEN` reports in a row check out the glove evidently sends that
      checksum, and from then on a mismatch drops the report and resyncs;
    - ``sum8``: a mismatch always drops the report and resyncs (counted in
      `errors` too);
    - ``none``: no checksum; alignment alone decides.
    """

    name = "5dt"
    MODES = ("count", "sum8", "none")
    PROVEN = 3

    def __init__(self, checksum: str = "count") -> None:
        super().__init__()
        if checksum not in self.MODES:
            raise ValueError(f"checksum={checksum!r}: expected one of {', '.join(self.MODES)}")
        self.mode = checksum
        self.checksum_errors = 0
        self.locked = False
        self.strict = checksum == "sum8"
        self._good_run = 0

    def channels(self) -> list[str]:
        return list(CLASSIC_CHANNELS)

    def _next_sync_follows(self) -> bool | None:
        """Whether the report at buf[0] is followed by another's sync; None: not known yet."""
        buf = self.buf
        if len(buf) <= 9:
            return None
        nxt = 10 if buf[9] in _TRAILERS else 9
        if len(buf) <= nxt:
            return None
        return buf[nxt] == 0x80

    def _better_ahead(self) -> bool | None:
        """Whether a 0x80 among bytes 1..8 starts a report whose checksum agrees; None: not known yet."""
        buf = self.buf
        for k in range(1, 9):
            if buf[k] == 0x80:
                if len(buf) < k + 9:
                    return None
                if sum8(buf[k:k + 8]) == buf[k + 8]:
                    return True
        return False

    def _resync(self) -> None:
        self.errors += 1
        self.locked = False
        self._good_run = 0
        self._skip(1)

    def _decode(self, t_ns: int) -> list[Sample]:
        buf, out = self.buf, []
        while buf:
            if buf[0] != 0x80 and self.locked and buf[0] in _TRAILERS:
                if len(buf) < 2:
                    break  # a trailer where one may be: is the next sync behind it?
                if buf[1] == 0x80:
                    del buf[:1]  # the 10th byte some units append: not garbage
            if buf[0] != 0x80:
                self.locked = False
                if not self._seek(buf.find(0x80)):
                    break
            if len(buf) < 9:
                break
            frame = bytes(buf[:9])
            ok = self.mode == "none" or sum8(frame[:8]) == frame[8]
            if not ok and self.strict:
                if self.locked:
                    self.checksum_errors += 1  # a report in its place; hunting, it is just not one
                self._resync()
                continue
            if not (self.locked and ok):
                if not ok:
                    better = self._better_ahead()
                    if better is None:
                        break
                    if better:
                        self._resync()  # this 0x80 was data: a real report starts inside
                        continue
                follows = self._next_sync_follows()
                if follows is None:
                    break  # decided once the next report's first byte is here
                if not follows:
                    self._resync()  # not a report here (a data byte 0x80 taken for a sync)
                    continue
            del buf[:9]
            self.locked = True
            self.frames += 1
            if ok:
                self._good_run += 1
                if self.mode == "count" and self._good_run >= self.PROVEN:
                    self.strict = True
            else:
                self.checksum_errors += 1  # in place, but the (unconfirmed) checksum disagrees
                self._good_run = 0
            out += [Sample(CLASSIC_CHANNELS[k], frame[1 + k] / 255.0, t_ns) for k in range(5)]
            out.append(Sample("pitch", 180.0 * frame[6] / 255.0, t_ns))
            out.append(Sample("roll", 180.0 * frame[7] / 255.0, t_ns))
        return out


def encode_classic(fingers: list[int], pitch: int, roll: int, trailer: int | None = None) -> bytes:
    """One classic report from raw bytes (fingers: 5 ints 0..255), sum8 checksum."""
    body = bytes([0x80, *fingers, pitch, roll])
    return body + bytes([sum8(body)]) + (bytes([trailer]) if trailer is not None else b"")


class FiveDT16(Decoder):
    """5DT Data Glove 16 serial stream; raw values scaled by 1/`maximum` (12-bit: 4095)."""

    name = "5dt16"

    def __init__(self, maximum: int = 4095) -> None:
        super().__init__()
        self.maximum = float(maximum)
        self.info: dict | None = None

    def channels(self) -> list[str]:
        return list(SENSOR14)

    def _decode(self, t_ns: int) -> list[Sample]:
        buf, out = self.buf, []
        while buf:
            if not self._seek(buf.find(b"<")):
                break
            if len(buf) < 2:
                break
            kind = buf[1]
            size = 36 if kind == 0x44 else 7 if kind == 0x49 else 0  # 'D', 'I'
            if size == 0:
                self.errors += 1
                self._skip(1)
                continue
            if len(buf) < size:
                break
            if buf[size - 1] != 0x3E:  # '>'
                self.errors += 1
                self._skip(1)
                continue
            frame = bytes(buf[:size])
            del buf[:size]
            self.frames += 1
            if kind == 0x49:
                self.info = {"version": frame[2] << 8 | frame[3], "right_hand": bool(frame[4]),
                             "wireless": not frame[5]}
                continue
            raw = struct.unpack(">16H", frame[2:34])
            m = self.maximum
            out += [Sample(SENSOR14[k], min(raw[k] / m, 1.0), t_ns) for k in range(14)]
        return out


def encode_16(values: list[int]) -> bytes:
    """One Data Glove 16 data packet from 16 raw uint16 values."""
    body = struct.pack(">16H", *values)
    return b"<D" + body + bytes([sum8(body)]) + b">"


def encode_16_info(version: int = 0x0102, right: bool = True, wired: bool = True) -> bytes:
    return bytes([0x3C, 0x49, version >> 8, version & 0xFF, int(right), int(wired), 0x3E])


class FiveDTUSB(Decoder):
    """5DT USB glove HID reports (one report per `feed`): 16 x int16 BE, 12-bit.

    sensors: 5 (slots 0, 3, 6, 9, 12 -> thumb..little) or 14.
    """

    name = "5dt-usb"

    def __init__(self, sensors: int = 14) -> None:
        super().__init__()
        if sensors not in (5, 14):
            raise ValueError(f"sensors={sensors}: expected 5 or 14")
        self.sensors = sensors

    def channels(self) -> list[str]:
        return list(CLASSIC_CHANNELS[:5] if self.sensors == 5 else SENSOR14)

    def feed(self, data: bytes, t_ns: int = 0) -> list[Sample]:
        report = bytes(data)
        if len(report) == 65:  # a leading report id
            report = report[1:]
        if len(report) < 32:
            self.errors += 1
            return []
        raw = struct.unpack(">16h", report[:32])
        self.frames += 1
        if self.sensors == 5:
            return [Sample(CLASSIC_CHANNELS[k], max(0.0, min(raw[3 * k] / 4096.0, 1.0)), t_ns)
                    for k in range(5)]
        return [Sample(SENSOR14[k], max(0.0, min(raw[k] / 4096.0, 1.0)), t_ns) for k in range(14)]
