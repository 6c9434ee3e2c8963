"""MIDI byte-stream decoder: CCs (14-bit pairs where asked), notes, NRPN.

Channels (CH is the MIDI channel 1..16): ``cc.CH.N`` (value/127), ``note.CH.N``
(velocity/127, 0 on release), ``aftertouch.CH.N`` (polyphonic pressure/127),
``bend.CH`` (-1..1), ``nrpn.CH.N`` (CC99/98 select, CC6/38 data),
``program.CH`` (program number), ``pressure.CH`` (channel pressure/127).

Every CC is its own channel unless `hires` names it: many desks use CC 32-63
as ordinary controls (a factory nanoKONTROL2 has faders on CC 0-7 and Solo
buttons on CC 32-39), so a 14-bit pair (MSB CC n, LSB CC n+32) is joined only
for the controllers n in `hires` (0..31): ``cc.CH.n`` = (MSB << 7 | LSB)/16383,
the MSB alone (a new MSB resets the LSB) as (MSB << 7)/16383; an LSB before any
MSB only waits for it. Running status, realtime bytes and SysEx are handled; a
status byte cutting a message short counts as an error.
"""

from __future__ import annotations

from ..base import Sample
from .base import Decoder

_LEN = {0x80: 2, 0x90: 2, 0xA0: 2, 0xB0: 2, 0xC0: 1, 0xD0: 1, 0xE0: 2}
_SYSCOM = {0xF1: 1, 0xF2: 2, 0xF3: 1, 0xF6: 0}


class Midi(Decoder):
    name = "midi"

    def __init__(self, hires: frozenset[int] | set[int] = frozenset()) -> None:
        super().__init__()
        bad = sorted(n for n in hires if not 0 <= n <= 31)
        if bad:
            raise ValueError(f"hires={bad}: 14-bit controllers are MSB CC numbers 0..31")
        self.hires = frozenset(hires)
        self.status = 0
        self.data: list[int] = []
        self.skip = 0  # system-common data bytes to skip
        self.in_sysex = False
        self.msb: dict = {}     # (ch, cc) -> msb of a hires controller
        self.nrpn_sel: dict = {}  # ch -> [msb, lsb]
        self.nrpn_val: dict = {}  # (ch, n) -> msb
        self.nrpn_on: dict = {}   # ch -> True when an NRPN (not RPN) is selected

    def feed(self, data: bytes, t_ns: int = 0) -> list[Sample]:
        out: list[Sample] = []
        for b in bytes(data):
            if b >= 0xF8:
                continue  # realtime: may appear anywhere
            if b == 0xF0:
                self._status(b)
                self.in_sysex = True
                continue
            if self.in_sysex:
                if b == 0xF7:
                    self.in_sysex = False
                elif b & 0x80:
                    self.in_sysex = False
                    self.errors += 1
                    self._status(b)
                continue
            if b & 0x80:
                self._status(b)
                continue
            if self.skip:
                self.skip -= 1
                continue
            if not self.status:
                self.dropped += 1
                continue
            self.data.append(b)
            if len(self.data) == _LEN[self.status & 0xF0]:
                self.frames += 1
                self._message(self.status, self.data, t_ns, out)
                self.data = []  # running status keeps self.status
        return out

    def _status(self, b: int) -> None:
        if self.data or self.skip:
            self.errors += 1  # a message (channel or system common) cut short
        self.data = []
        self.skip = 0  # a status byte ends pending system-common data too
        if b < 0xF0:
            self.status = b
        else:
            self.status = 0
            self.skip = _SYSCOM.get(b, 0)

    def _message(self, st: int, d: list, t: int, out: list) -> None:
        kind, ch = st & 0xF0, (st & 0x0F) + 1
        if kind == 0x90 and d[1]:
            out.append(Sample(f"note.{ch}.{d[0]}", d[1] / 127.0, t))
        elif kind in (0x80, 0x90):
            out.append(Sample(f"note.{ch}.{d[0]}", 0.0, t))
        elif kind == 0xE0:
            v = ((d[1] << 7 | d[0]) - 8192) / 8192.0
            out.append(Sample(f"bend.{ch}", max(-1.0, v), t))
        elif kind == 0xC0:
            out.append(Sample(f"program.{ch}", float(d[0]), t))
        elif kind == 0xD0:
            out.append(Sample(f"pressure.{ch}", d[0] / 127.0, t))
        elif kind == 0xA0:
            out.append(Sample(f"aftertouch.{ch}.{d[0]}", d[1] / 127.0, t))
        elif kind == 0xB0:
            self._cc(ch, d[0], d[1], t, out)

    def _cc(self, ch: int, cc: int, v: int, t: int, out: list) -> None:
        if cc in (99, 98):
            sel = self.nrpn_sel.setdefault(ch, [0, 0])
            sel[0 if cc == 99 else 1] = v
            self.nrpn_on[ch] = sel != [127, 127]
            return
        if cc in (101, 100):
            self.nrpn_on[ch] = False  # an RPN selection ends NRPN data entry
            return
        if cc in (6, 38) and self.nrpn_on.get(ch):
            sel = self.nrpn_sel[ch]
            n = sel[0] << 7 | sel[1]
            if cc == 6:
                self.nrpn_val[(ch, n)] = v
                out.append(Sample(f"nrpn.{ch}.{n}", v / 127.0, t))
            else:
                msb = self.nrpn_val.get((ch, n), 0)
                out.append(Sample(f"nrpn.{ch}.{n}", (msb << 7 | v) / 16383.0, t))
            return
        if cc in self.hires:
            self.msb[(ch, cc)] = v
            out.append(Sample(f"cc.{ch}.{cc}", (v << 7) / 16383.0, t))
        elif 32 <= cc < 64 and cc - 32 in self.hires:
            msb = self.msb.get((ch, cc - 32))
            if msb is not None:
                out.append(Sample(f"cc.{ch}.{cc - 32}", (msb << 7 | v) / 16383.0, t))
        else:
            out.append(Sample(f"cc.{ch}.{cc}", v / 127.0, t))


def parse_hires(text: str) -> frozenset[int]:
    """``0-31`` / ``1,7,10-12`` -> the MSB controller numbers whose CC n+32 is their LSB."""
    out: set[int] = set()
    for part in filter(None, (p.strip() for p in text.split(","))):
        lo, sep, hi = part.partition("-")
        try:
            a, b = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise ValueError(f"hires={text!r}: expected controller numbers 0..31 like 0-31 or 1,7,10-12") from None
        if not 0 <= a <= b <= 31:
            raise ValueError(f"hires={text!r}: {part} is not a range within 0..31 (MSB controllers)")
        out.update(range(a, b + 1))
    return frozenset(out)
