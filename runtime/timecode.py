"""SMPTE 12M timecode: frame counts ↔ ``HH:MM:SS:FF`` labels, drop-frame at 29.97 and 59.94.

A timecode is a *frame count* since 00:00:00:00 at a frame rate; its label
counts frames at the rate's *nominal* integer rate (30 for 29.97). At the NTSC
rates 30000/1001 and 60000/1001 the label is drop-frame: frame numbers 0 and 1
(0–3 at 59.94) are skipped at the start of every minute except each tenth, so
the label stays within 86 ms a day of the clock on the wall; drop-frame labels
are written with ``;`` before the frames (``00:01:00;02``). Every other rate
(23.976 included) counts without dropping. Labels wrap at 24 hours.

    tc = Timecode.parse("10:00:00;00", Fraction(30000, 1001))
    (tc + 1800).text        # '10:01:00;02'
    Timecode.of_time_of_day(seconds_since_midnight, rate)

The arithmetic is small and checked against independently computed values in
``tests/unit/test_timecode.py`` (frame 17982 at 29.97 DF is 00:10:00;00).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from fractions import Fraction

__all__ = ["Timecode", "TimecodeError", "nominal_rate", "is_drop_frame"]

_LABEL = re.compile(r"^(\d{1,2}):(\d{2}):(\d{2})([:;.,])(\d{2,3})$")


class TimecodeError(ValueError):
    """A timecode label that is not HH:MM:SS:FF at its rate (names the label and the rate)."""


def nominal_rate(rate: Fraction) -> int:
    """The integer frame rate a label counts at: 30 for 30000/1001, 25 for 25, at least 1."""
    return max(1, round(rate))


def is_drop_frame(rate: Fraction) -> bool:
    """Drop-frame applies at the NTSC rates whose nominal rate is a multiple of 30 (29.97, 59.94, ...)."""
    return Fraction(rate).denominator == 1001 and nominal_rate(rate) % 30 == 0


@dataclass(frozen=True)
class Timecode:
    """``frames`` since 00:00:00:00 at ``rate`` (an exact Fraction); ``text`` is its SMPTE label."""

    frames: int
    rate: Fraction

    def __post_init__(self):
        object.__setattr__(self, "rate", Fraction(self.rate))
        object.__setattr__(self, "frames", int(self.frames) % self.per_day(self.rate))

    # -- construction --------------------------------------------------------
    @staticmethod
    def per_day(rate: Fraction) -> int:
        """Labels in 24 hours (2589408 at 29.97 drop-frame, 2592000 at 30)."""
        n = nominal_rate(rate)
        if is_drop_frame(rate):
            return 144 * _per_10_minutes(n)
        return n * 86400

    @classmethod
    def parse(cls, text: str, rate: Fraction) -> "Timecode":
        """``HH:MM:SS:FF`` (``;`` or ``.`` before FF accepted) at `rate`; TimecodeError names a bad label."""
        rate = Fraction(rate)
        n, drop = nominal_rate(rate), is_drop_frame(rate)
        m = _LABEL.match(str(text).strip())
        form = f"HH:MM:SS{';' if drop else ':'}FF, frames 00..{n - 1} at {float(rate):g} frames/s"
        if not m:
            raise TimecodeError(f"timecode {text!r}: expected {form}")
        h, mi, s, f = (int(m.group(i)) for i in (1, 2, 3, 5))
        if h > 23 or mi > 59 or s > 59 or f >= n:
            raise TimecodeError(f"timecode {text!r}: out of range, expected {form}")
        count = ((h * 60 + mi) * 60 + s) * n + f
        if drop:
            d = n // 15
            if s == 0 and f < d and mi % 10:
                raise TimecodeError(f"timecode {text!r}: frames 00..{d - 1:02d} are dropped at the start of "
                                    f"minute {mi} at {float(rate):g} frames/s (drop-frame), expected {form}")
            minutes = h * 60 + mi
            count -= d * (minutes - minutes // 10)
        return cls(count, rate)

    @classmethod
    def of_time_of_day(cls, seconds: float, rate: Fraction) -> "Timecode":
        """The frame that is showing `seconds` after midnight: floor(seconds · rate)."""
        rate = Fraction(rate)
        return cls(int(Fraction(seconds) * rate), rate)

    @classmethod
    def of_wall_clock(cls, wall_ns: int, rate: Fraction) -> "Timecode":
        """The frame showing at wall-clock time `wall_ns` (ns since the epoch), in local time of day."""
        import datetime

        moment = datetime.datetime.fromtimestamp(wall_ns // 10**9).astimezone()
        midnight = moment.replace(hour=0, minute=0, second=0, microsecond=0)
        whole = int((moment - midnight).total_seconds())  # a DST day's midnight is still its start
        return cls(int((Fraction(whole) + Fraction(wall_ns % 10**9, 10**9)) * Fraction(rate)), rate)

    # -- reading -------------------------------------------------------------
    @property
    def drop_frame(self) -> bool:
        return is_drop_frame(self.rate)

    @property
    def fields(self) -> tuple[int, int, int, int]:
        """(hours, minutes, seconds, frames) of the label."""
        n = nominal_rate(self.rate)
        count = self.frames
        if self.drop_frame:
            d = n // 15
            per10, per1 = _per_10_minutes(n), n * 60 - d
            tens, rest = divmod(count, per10)
            count += 9 * d * tens + (d * ((rest - d) // per1) if rest > d else 0)
        f = count % n
        s = count // n
        return s // 3600 % 24, s // 60 % 60, s % 60, f

    @property
    def text(self) -> str:
        h, m, s, f = self.fields
        width = 3 if nominal_rate(self.rate) > 100 else 2
        return f"{h:02d}:{m:02d}:{s:02d}{';' if self.drop_frame else ':'}{f:0{width}d}"

    def __str__(self) -> str:
        return self.text

    def __add__(self, frames: int) -> "Timecode":
        return Timecode(self.frames + int(frames), self.rate)


def _per_10_minutes(n: int) -> int:
    """Drop-frame labels in ten minutes at nominal rate n: 17982 at 30."""
    return n * 600 - 9 * (n // 15)
