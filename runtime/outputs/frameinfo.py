"""What every frame output is told about each frame: its slot of the show, time and timecode."""

from __future__ import annotations

from dataclasses import dataclass, replace
from fractions import Fraction

from ..timecode import Timecode


@dataclass(frozen=True)
class FrameInfo:
    """One slot of a show (or of a render), as the frame pump hands it to every output.

    slot      : the slot index k; its picture is presented at ``time`` = k / rate
    time      : presentation time, seconds since slot 0 (exact)
    rate      : slots per second (exact; 30000/1001 for 29.97)
    timecode  : the slot's SMPTE label, ``HH:MM:SS:FF`` (``HH:MM:SS;FF`` drop-frame)
    tc_frames : the same timecode as a frame count since 00:00:00:00 (``Timecode(tc_frames, rate)``);
                ``tc_frames / rate`` is seconds since midnight of the timecode's clock
    repeated  : no new picture for this slot: the previous slot's picture again (a slot the show
                dropped, or one an output's full queue turned into a repeat)
    """

    slot: int
    time: Fraction
    rate: Fraction
    timecode: str
    tc_frames: int
    repeated: bool = False

    @classmethod
    def at(cls, slot: int, rate: Fraction, start: Timecode | None = None, repeated: bool = False) -> "FrameInfo":
        """Slot `slot` of a show at `rate` whose slot 0 has timecode `start` (default 00:00:00:00)."""
        rate = Fraction(rate)
        tc = (start or Timecode(0, rate)) + slot
        return cls(int(slot), Fraction(slot) / rate, rate, tc.text, tc.frames, repeated)

    @property
    def tc(self) -> Timecode:
        return Timecode(self.tc_frames, self.rate)

    def step(self, n: int = 1, repeated: bool = True) -> "FrameInfo":
        """The slot `n` later (a repeat of this picture unless told)."""
        tc = self.tc + n
        return replace(self, slot=self.slot + n, time=Fraction(self.slot + n) / self.rate, timecode=tc.text,
                       tc_frames=tc.frames, repeated=repeated)
