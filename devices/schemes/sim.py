"""``sim://glove|tracker|face?seed=1&rate=120&noise=0&duration=0&realtime=1``: synthetic performers.

Sample k carries the values at t = k / rate. With ``realtime=1`` it is emitted
at that time on the host clock; with ``realtime=0`` as fast as possible, stamped
with a virtual clock (start + k / rate), so a 60 s take can be made in a second.
``duration`` (s) ends the stream (0: endless).
"""

from __future__ import annotations

import time

from ..base import ChannelStore, Device, Sample
from ..errors import EndOfStream
from ..registry import URL, Option, flag
from ..sim.performer import KINDS, Performer

FORM = "sim://" + "|".join(KINDS) + "[?seed=N&rate=HZ&noise=SIGMA&duration=S&realtime=0|1]"
OPTIONS = {
    "seed": Option(int, 0, "random seed"),
    "rate": Option(float, 120.0, "samples per second"),
    "noise": Option(float, 0.0, "Gaussian noise sigma added to each channel"),
    "duration": Option(float, 0.0, "seconds until the stream ends (0: endless)"),
    "realtime": Option(flag, True, "pace samples on the host clock (0: as fast as possible)"),
}


class SimDevice(Device):
    scheme = "sim"

    def __init__(self, url: str, performer: Performer, rate: float, duration: float, realtime: bool,
                 alias: str | None = None, store: ChannelStore | None = None,
                 start_ns: int | None = None) -> None:
        super().__init__(url, alias or performer.kind, store)
        if rate <= 0:
            raise ValueError(f"rate={rate} in {url!r}: expected samples per second > 0")
        self.performer, self.rate, self.duration, self.realtime = performer, rate, duration, realtime
        self.k = 0
        self.start_ns = start_ns

    def channels(self) -> list[str]:
        return list(self.performer.channels)

    def _connect(self) -> None:
        if self.start_ns is None:
            self.start_ns = time.monotonic_ns()

    def _read(self) -> list:
        k = self.k
        t = k / self.rate
        if self.duration and t >= self.duration:
            raise EndOfStream(self.url)
        t_ns = self.start_ns + round(t * 1e9)
        if self.realtime:
            wait = (t_ns - time.monotonic_ns()) / 1e9
            if wait > 0 and self._stop.wait(min(wait, 0.1)):
                return []
            if wait > 0.1:
                return []
        self.k = k + 1
        return [Sample(ch, v, t_ns) for ch, v in self.performer.values(t).items()]


def make(url: URL, opts: dict, alias, store) -> SimDevice:
    performer = Performer(url.target, opts["seed"], opts["noise"])
    return SimDevice(url.text, performer, opts["rate"], opts["duration"], opts["realtime"], alias, store)


def channels(url: URL, opts: dict) -> list[str]:
    return Performer(url.target).channels
