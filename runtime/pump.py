"""The frame pump: one path from the slot clock through read-back to every frame output.

Every frame Mimesys makes — a live show (`runtime.show.loop`), an offline render
and the demo window (`runtime.playback`) — comes from a `FramePump`:

    pump = FramePump(LiveClock(rate, end=300), outputs, reader=renderer.reader())
    for slot in pump.slots():          # waits for each slot's deadline; late slots are dropped
        blender.update(weights_at(slot))
        pump.deliver(slot, renderer.render())
    pump.finish()                      # the last pictures, and repeats up to the end slot

The **clock** is injected (pyglet's, Panda3D's and moderngl-window's lesson):
`LiveClock` puts slot k's deadline at t0 + k/rate on the monotonic clock
(exact: the rate is a Fraction), waits for it, and skips the slots that passed
while the loop was busy — dropped and counted, never queued, so a slow moment
costs pictures, not latency. `OfflineClock` gives every slot at once, at its
virtual time k/rate (renders: nothing is dropped). `WallClock` runs free at the
display's pace (a window with vsync) and stamps each frame with the wall time.

**Read-back** is pipelined through two pixel buffers (`runtime.render.FrameReader`):
``deliver`` starts reading the frame just drawn and the pump maps it later —
live, before it waits for the next deadline (the transfer overlaps the rest of
the frame's work, and the picture still reaches the outputs in its own slot);
offline, when the next frame has been drawn (the GPU draws frame k+1 while frame
k is copied out). On a software GL the reader copies the frame out when it is
submitted (there is nothing to overlap: the same CPU draws and copies), into a
picture it reuses once no output holds it, and a show without a window draws its
frames top row first so that copy is the only one.

**Hand-off** (libobs's video thread): every output gets every slot, in order,
with its `FrameInfo` (slot, presentation time, SMPTE timecode, repeated). A slot
the clock dropped is handed as a repeat of the previous picture, so constant
frame-rate files hold one frame per slot of the show and every output sees the
same slots and timecodes. An output that fails is taken out of the hand-off at
once (`on_failure`); the others and the window go on.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from fractions import Fraction
from typing import Callable, Iterator

import numpy as np

from .outputs.base import Output, OutputError, frame_rate
from .outputs.frameinfo import FrameInfo
from .timecode import Timecode

log = logging.getLogger("mimesys.pump")

NS = 10**9


@dataclass(frozen=True)
class Slot:
    """A slot the clock gives to draw: ``index`` k (presented at k / rate), when it started
    (`start_ns`, the clock's own time: monotonic ns live, virtual offline) and how many slots
    were dropped just before it (`missed`)."""

    index: int
    start_ns: int
    missed: int = 0


class LiveClock:
    """Slot k's deadline is t0 + k/rate on the monotonic clock; `next` waits for it, and gives
    the latest slot whose deadline has passed when the loop comes late (the ones between are
    dropped). `end`: the slot count of the show (None: until stopped)."""

    live = True

    def __init__(self, rate, *, end: int | None = None, clock: Callable[[], int] = time.monotonic_ns,
                 sleep: Callable[[float], None] = time.sleep, wall: Callable[[], int] = time.time_ns):
        self.rate = frame_rate(rate)
        self.end = end
        self._clock, self._sleep, self._wall = clock, sleep, wall
        self.t0_ns = 0
        self.wall_ns = 0  # the wall clock (ns since the epoch) at slot 0: the show's timecode

    def start(self) -> None:
        self.t0_ns = self._clock()
        self.wall_ns = self._wall()

    def due(self, k: int) -> int:
        """Slot k's deadline (monotonic ns), exact: t0 + floor(k · 1e9 / rate)."""
        return self.t0_ns + k * NS * self.rate.denominator // self.rate.numerator

    def now(self) -> int:
        return self._clock()

    def next(self, k: int) -> Slot | None:
        if self.end is not None and k >= self.end:
            return None
        due = self.due(k)
        now = self._clock()
        if now < due:
            self._sleep((due - now) / 1e9)
            now = self._clock()
        latest = (now - self.t0_ns) * self.rate.numerator // (NS * self.rate.denominator)  # the slot running now
        missed = max(0, latest - k)
        if self.end is not None and k + missed >= self.end:
            return Slot(self.end, now, self.end - k)  # the end passed while we were busy
        return Slot(k + missed, now, missed)


class OfflineClock:
    """Every slot 0 .. end-1 in turn at its virtual time k/rate: nothing waits, nothing is dropped."""

    live = False

    def __init__(self, rate, *, end: int):
        self.rate = frame_rate(rate)
        self.end = int(end)
        self.t0_ns = 0
        self.wall_ns = 0

    def start(self) -> None:
        pass

    def due(self, k: int) -> int:
        return k * NS * self.rate.denominator // self.rate.numerator

    def now(self) -> int:
        return 0

    def next(self, k: int) -> Slot | None:
        return Slot(k, self.due(k)) if k < self.end else None


class WallClock:
    """Free-running frames, one after the other at the display's pace (vsync): frame k is drawn
    at once and stamped with the wall time since the start (`start_ns`). `duration`: seconds."""

    live = True

    def __init__(self, rate=60, *, duration: float | None = None, clock: Callable[[], int] = time.monotonic_ns):
        self.rate = frame_rate(rate)
        self.end = None
        self.duration_ns = None if duration is None else int(duration * NS)
        self._clock = clock
        self.t0_ns = 0
        self.wall_ns = 0

    def start(self) -> None:
        self.t0_ns = self._clock()
        self.wall_ns = time.time_ns()

    def now(self) -> int:
        return self._clock()

    def next(self, k: int) -> Slot | None:
        now = self._clock()
        if self.duration_ns is not None and now - self.t0_ns >= self.duration_ns:
            return None
        return Slot(k, now)


class FramePump:
    """Slots from `clock`, pictures read back through `reader`, every slot to every output.

    outputs  : frame outputs (`runtime.outputs.Output`); the caller opened them and closes them
    reader   : a `FrameReader` (double-buffered read-back); None: no read-back (no outputs)
    timecode : slot 0's timecode; None: the wall clock's time of day at slot 0 (live), else 00:00:00:00
    on_failure(output, line) : an output failed and left the hand-off (called once per output)
    on_picture(info, picture) : every new picture, after the outputs (e.g. a contact sheet)
    """

    def __init__(self, clock, outputs: list[Output] = (), *, reader=None, timecode: Timecode | None = None,
                 on_failure: Callable[[Output, str], None] | None = None,
                 on_picture: Callable[[FrameInfo, np.ndarray], None] | None = None):
        self.clock = clock
        self.rate: Fraction = clock.rate
        self.outputs = list(outputs)   # still fed
        self.failed: list[Output] = []
        self.reader = reader if self.outputs or on_picture else None
        self._given_tc = timecode
        self.tc0: Timecode = timecode or Timecode(0, self.rate)
        self.on_failure, self.on_picture = on_failure, on_picture
        self.dropped = 0     # slots the clock dropped
        self.drawn = 0       # slots delivered
        self.end = 0         # one past the last slot of the show (so far)
        self.last: FrameInfo | None = None  # the latest slot handed to the outputs
        self._next = 0       # the next slot to hand to the outputs
        self._picture: np.ndarray | None = None
        self._pending = 0    # frames submitted to the reader, not yet handed

    # -- the loop ---------------------------------------------------------------
    def start(self) -> None:
        self.clock.start()
        if self._given_tc is None and self.clock.live:
            self.tc0 = Timecode.of_wall_clock(self.clock.wall_ns, self.rate)

    def slots(self) -> Iterator[Slot]:
        """The slots to draw, in order; starts the clock. A caller may stop early (break)."""
        self.start()
        k = 0
        while True:
            if self.clock.live:
                self.collect()  # the picture drawn last goes out before the wait
            slot = self.clock.next(k)
            if slot is None:
                break
            if slot.missed:
                self.dropped += slot.missed
                if not self._pending:
                    self._repeat_until(slot.index)
            if self.clock.end is not None and slot.index >= self.clock.end:
                k = slot.index
                break
            # the show has run to this slot; it counts once drawn (a caller that stops here has not)
            self.end = max(self.end, slot.index)
            yield slot
            k = self.end = slot.index + 1
        self.end = max(self.end, k, self._next)

    def info(self, k: int, repeated: bool = False) -> FrameInfo:
        """Slot k's `FrameInfo` (its timecode: slot 0's plus k frames)."""
        return FrameInfo.at(k, self.rate, self.tc0, repeated)

    def timecode(self, k: int) -> str:
        return (self.tc0 + k).text

    def deliver(self, slot: Slot, fbo) -> None:
        """Slot `slot` is drawn in `fbo`: start its read-back (its picture reaches the outputs later)."""
        self.drawn += 1
        if self.reader is None:
            return
        got = self.reader.submit(fbo, slot.index)
        self._pending += 1
        if got is not None:
            self._pending -= 1
            self._hand(*got)

    def deliver_picture(self, slot: Slot, picture: np.ndarray) -> None:
        """Slot `slot`'s picture, already in memory ((H, W, 4) uint8): straight to the outputs."""
        self.drawn += 1
        self._hand(slot.index, picture)

    def collect(self) -> None:
        """Hand every picture still being read back to the outputs."""
        if self.reader is None or not self._pending:
            return
        for got in self.reader.flush():
            self._pending -= 1
            self._hand(*got)

    def finish(self) -> None:
        """The last pictures, then repeats of the last one up to the show's end slot."""
        self.collect()
        if self._picture is not None:
            self._repeat_until(self.end)

    # -- hand-off -----------------------------------------------------------------
    def _hand(self, k: int, picture: np.ndarray) -> None:
        self._repeat_until(k)
        picture.flags.writeable = False  # shared by every output: none copies it, none may change it
        info = self.info(k)
        for out in list(self.outputs):
            self._give(out, picture, info)
        self._picture, self._next, self.last = picture, k + 1, info
        if self.on_picture is not None:
            self.on_picture(info, picture)

    def _repeat_until(self, k: int) -> None:
        """Slots from the next one up to k-1 repeat the last picture (nothing before the first)."""
        if self._picture is None:
            self._next = max(self._next, k)
            return
        for j in range(self._next, k):
            info = self.info(j, repeated=True)
            for out in list(self.outputs):
                self._give(out, self._picture, info)
            self.last = info
        self._next = max(self._next, k)

    def _give(self, out: Output, picture: np.ndarray, info: FrameInfo) -> None:
        if out.failure is None:
            try:
                out.write(picture, info)
            except OutputError:
                pass
            if out.failure is None:
                return
        self.outputs.remove(out)
        self.failed.append(out)
        line = out.failure or f"{out.url} failed"
        log.error("output %s stopped: %s; the show goes on without it", out.url, line)
        if self.on_failure is not None:
            self.on_failure(out, line)

    def check(self) -> None:
        """Take out outputs that failed since the last hand-off (call it once per frame)."""
        for out in list(self.outputs):
            if out.failure is not None:
                self._give(out, None, None)
