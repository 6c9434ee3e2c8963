"""SMPTE timecode: labels against values worked out by hand and against a brute-force label counter."""

from __future__ import annotations

from fractions import Fraction

import pytest

from runtime.outputs.frameinfo import FrameInfo
from runtime.timecode import Timecode, TimecodeError, is_drop_frame

NTSC = Fraction(30000, 1001)
NTSC60 = Fraction(60000, 1001)


@pytest.mark.parametrize("rate,frames,label", [
    (NTSC, 0, "00:00:00;00"),
    (NTSC, 1799, "00:00:59;29"),
    (NTSC, 1800, "00:01:00;02"),        # ;00 and ;01 of minute 1 are dropped
    (NTSC, 3598, "00:02:00;02"),        # 1800 + 1798 labels in minute 1
    (NTSC, 17981, "00:09:59;29"),
    (NTSC, 17982, "00:10:00;00"),       # a tenth minute drops nothing
    (NTSC, 17982 + 1800, "00:11:00;02"),
    (NTSC, 6 * 17982, "01:00:00;00"),
    (NTSC, 144 * 17982 - 1, "23:59:59;29"),
    (NTSC, 144 * 17982, "00:00:00;00"),  # 24 h wrap
    (NTSC60, 3600, "00:01:00;04"),      # four labels dropped at 59.94
    (NTSC60, 35964, "00:10:00;00"),
    (Fraction(30), 1800, "00:01:00:00"),
    (Fraction(25), 90000, "01:00:00:00"),
    (Fraction(24000, 1001), 86400, "01:00:00:00"),  # 23.976 counts at 24 without dropping
])
def test_known_labels(rate, frames, label):
    """Catches: drop-frame arithmetic off at minute or ten-minute boundaries, or at the day's wrap."""
    tc = Timecode(frames, rate)
    assert tc.text == label
    assert Timecode.parse(label, rate).frames == frames % Timecode.per_day(rate)


def _labels(n: int, drop: int):
    """The first n drop-frame labels at nominal 30 (or 60), counted one by one, skipping the dropped."""
    nominal = 30 if drop == 2 else 60
    h = m = s = f = 0
    out = []
    while len(out) < n:
        if not (drop and s == 0 and f < drop and m % 10):
            out.append(f"{h:02d}:{m:02d}:{s:02d};{f:02d}")
        f += 1
        if f == nominal:
            f, s = 0, s + 1
            if s == 60:
                s, m = 0, m + 1
                if m == 60:
                    m, h = 0, h + 1
    return out


@pytest.mark.parametrize("rate,drop", [(NTSC, 2), (NTSC60, 4)])
def test_every_label_of_the_first_twenty_minutes_matches_a_label_counter(rate, drop):
    """Catches: any frame whose label is not the next one a drop-frame counter shows."""
    n = 20 * 60 * (30 if drop == 2 else 60)
    expected = _labels(n, drop)
    assert [Timecode(i, rate).text for i in range(n)] == expected
    for i in range(0, n, 97):
        assert Timecode.parse(expected[i], rate).frames == i


@pytest.mark.parametrize("label,rate,message", [
    ("00:01:00;00", NTSC, "dropped at the start of minute 1"),
    ("00:01:00;01", NTSC, "dropped"),
    ("00:01:00;03", NTSC60, "dropped"),
    ("24:00:00:00", Fraction(25), "out of range"),
    ("00:00:00:25", Fraction(25), "out of range"),
    ("10:00:00", Fraction(25), "expected HH:MM:SS:FF"),
    ("ten o'clock", Fraction(30), "expected HH:MM:SS:FF"),
])
def test_bad_labels_name_the_label_and_the_form(label, rate, message):
    with pytest.raises(TimecodeError, match=message):
        Timecode.parse(label, rate)


def test_a_drop_frame_label_may_be_given_with_a_colon():
    assert Timecode.parse("10:00:00:00", NTSC).text == "10:00:00;00"
    assert is_drop_frame(NTSC) and is_drop_frame(NTSC60) and not is_drop_frame(Fraction(24000, 1001))


def test_time_of_day_is_the_frame_showing_then():
    """Catches: a wall-clock timecode rounded up (a frame that has not started yet) or at the wrong rate."""
    assert Timecode.of_time_of_day(36000.0, Fraction(25)).text == "10:00:00:00"
    assert Timecode.of_time_of_day(36000.0 + 0.0399, Fraction(25)).text == "10:00:00:00"
    assert Timecode.of_time_of_day(36000.0 + 0.04, Fraction(25)).text == "10:00:00:01"
    # 10 h of real time at 29.97 is 1078921.07 frames: the label runs 86 ms/day from the wall, not hours
    assert Timecode.of_time_of_day(36000.0, NTSC).text == "10:00:00;01"


def test_frame_info_steps_slot_time_and_timecode_together():
    info = FrameInfo.at(1798, NTSC, Timecode.parse("00:00:00;00", NTSC))
    assert (info.slot, info.time, info.timecode, info.tc_frames, info.repeated) == \
        (1798, Fraction(1798 * 1001, 30000), "00:00:59;28", 1798, False)
    nxt = info.step(2)
    assert (nxt.slot, nxt.timecode, nxt.repeated) == (1800, "00:01:00;02", True)
