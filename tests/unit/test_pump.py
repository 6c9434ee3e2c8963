"""The frame pump without GL: an injected clock, pictures in memory, outputs that record what they get."""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from runtime.outputs import Output, parse_output_url
from runtime.pump import FramePump, LiveClock, OfflineClock
from runtime.timecode import Timecode

RATE = Fraction(30)
PERIOD = 10**9 // 30 + 1  # ns, a little over 1/30 s


class Clock:
    """Virtual monotonic time: sleeping advances it, and so does the loop's work (`work`)."""

    def __init__(self):
        self.ns = 10**12

    def __call__(self) -> int:
        return self.ns

    def sleep(self, seconds: float) -> None:
        self.ns += int(seconds * 1e9) + 1

    def work(self, periods: float) -> None:
        self.ns += int(periods * 1e9 / 30)


class Recorder(Output):
    """Records every slot it is given: (slot, repeated, timecode, picture value)."""

    threaded = False

    def __init__(self, fail_at: int | None = None):
        super().__init__(parse_output_url("null://"), width=4, height=2, fps=RATE)
        self.got: list[tuple] = []
        self.fail_at = fail_at

    def _write(self, frame, info, source):
        if info.slot == self.fail_at:
            raise OSError(28, "No space left on device")
        self.got.append((info.slot, info.repeated, info.timecode, int(frame[0, 0, 0])))


def picture(value: int) -> np.ndarray:
    return np.full((2, 4, 4), value, np.uint8)


def live_show(outputs, stalls: dict[int, float], end: int, **kw):
    """A live show of `end` slots whose frame at slot k takes stalls.get(k, 0.2) periods."""
    clock = Clock()
    pump = FramePump(LiveClock(RATE, end=end, clock=clock, sleep=clock.sleep, wall=lambda: 0), outputs, **kw)
    drawn = []
    for slot in pump.slots():
        drawn.append(slot.index)
        clock.work(stalls.get(slot.index, 0.2))
        pump.deliver_picture(slot, picture(slot.index % 256))
    pump.finish()
    return pump, drawn


def test_late_slots_are_dropped_and_every_output_gets_every_slot_with_its_timecode():
    """Catches: slots the clock dropped missing from the outputs (files run short), repeats that show a
    later picture than the one before them, outputs seeing different slots, timecodes that skip."""
    a, b = Recorder(), Recorder()
    pump, drawn = live_show([a, b], {3: 2.5, 10: 4.2}, end=20, timecode=Timecode.parse("10:00:00:00", RATE))
    # slot 3 ends at 5.5 periods: 4 passed, 5 is still running; slot 10 ends at 14.2: 11..13 passed
    assert drawn == [0, 1, 2, 3, 5, 6, 7, 8, 9, 10, 14, 15, 16, 17, 18, 19]
    assert pump.dropped == 4 and pump.end == 20
    assert a.got == b.got
    assert [g[0] for g in a.got] == list(range(20))
    repeated = [g[0] for g in a.got if g[1]]
    assert repeated == [4, 11, 12, 13]
    for slot, rep, tc, value in a.got:  # a repeat shows the last picture drawn before it
        assert value == max(k for k in drawn if k <= slot)
        assert tc == f"10:00:00:{slot:02d}"
    assert (a.frames, a.repeated) == (16, 4)


def test_slots_dropped_at_the_end_are_repeats_up_to_the_last_slot():
    """Catches: a show whose last slots pass during a slow frame ending its files early."""
    out = Recorder()
    pump, drawn = live_show([out], {8: 5.0}, end=10)
    assert drawn[-1] == 8 and pump.end == 10
    assert [g[0] for g in out.got] == list(range(10)) and out.got[-1][1] and out.got[-1][3] == 8


def test_a_failing_output_stops_alone_and_is_reported_once():
    """Catches: one output's error stopping the hand-off to the others (or the show), or reported per frame."""
    bad, good = Recorder(fail_at=5), Recorder()
    failures = []
    pump, drawn = live_show([bad, good], {}, end=12, on_failure=lambda out, line: failures.append((out, line)))
    assert [g[0] for g in good.got] == list(range(12))
    assert [g[0] for g in bad.got] == [0, 1, 2, 3, 4]
    assert len(failures) == 1 and failures[0][0] is bad and "writing frame 5 failed" in failures[0][1]
    assert pump.outputs == [good] and pump.failed == [bad] and drawn == list(range(12))


def test_offline_clock_gives_every_slot_at_its_time_and_never_waits():
    clock = OfflineClock(Fraction(30000, 1001), end=4)
    pump = FramePump(clock)
    slots = list(pump.slots())
    assert [s.index for s in slots] == [0, 1, 2, 3] and not any(s.missed for s in slots)
    assert [s.start_ns for s in slots] == [0, 33366666, 66733333, 100100000]  # k * 1001/30000 s, exact
    assert pump.tc0.text == "00:00:00;00"


def test_live_deadlines_are_exact_fractions():
    """Catches: deadlines from a rounded period (29.97: 33366667 ns), which drift a frame in 8 hours."""
    clock = LiveClock(Fraction(30000, 1001), clock=lambda: 0)
    clock.start()
    k = 30 * 3600 * 8
    assert clock.due(k) == k * 1001 * 10**9 // 30000


def test_the_wall_clock_gives_slot_zero_its_timecode():
    import datetime

    wall = int(datetime.datetime(2026, 3, 1, 14, 30, 15, 500_000).timestamp() * 1e9)  # local time
    clock = Clock()
    pump = FramePump(LiveClock(Fraction(25), end=1, clock=clock, sleep=clock.sleep, wall=lambda: wall))
    list(pump.slots())
    assert pump.tc0.text == "14:30:15:12"  # half a second at 25 frames/s is frame 12


def test_a_failed_output_leads_the_status_line():
    """Catches: an output failure that the performer's one-line status does not show first."""
    from runtime.show.stats import LiveLine, ShowStats

    line = LiveLine(enabled=True).render(ShowStats(), [], [], np.zeros(0), 1.0, record="rec show.mcap",
                                         alert="OUTPUT FAILED keyfill://k.mov (No space left on device)")
    assert line.startswith("OUTPUT FAILED keyfill://k.mov (No space left on device) | ")


def test_a_show_stopped_at_a_slot_ends_before_it_with_the_slots_it_dropped():
    """Catches: a stopped show (Ctrl-C, stop(), the window closed) counting the slot it never drew, so
    its files and the take's end run a frame past the show."""
    out = Recorder()
    clock = Clock()
    pump = FramePump(LiveClock(RATE, clock=clock, sleep=clock.sleep, wall=lambda: 0), [out])
    for slot in pump.slots():
        if slot.index == 5:  # stopped as slot 5 came: 4 was dropped while slot 3 ran long
            break
        clock.work(2.5 if slot.index == 3 else 0.2)
        pump.deliver_picture(slot, picture(slot.index))
    pump.finish()
    assert pump.end == 5 and [(g[0], g[1]) for g in out.got] == [(0, False), (1, False), (2, False), (3, False),
                                                                  (4, True)]
