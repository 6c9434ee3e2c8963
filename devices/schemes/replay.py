"""``replay://TAKE.mcap?speed=1&loop=0&device=ALIAS&nest=0``: a recorded take as a device.

Batches come out in log-time order with their original spacing divided by
`speed` (``speed=0``: as fast as possible), restamped with the host time of
emission (the device time is kept). Without ``device`` every recorded device
reappears under its recorded alias; with ``device=ALIAS`` only that one, under
this device's alias. ``loop=1`` starts over at the end.

``nest=1`` (live over recorded): every recorded channel appears under this
device's alias with its recorded alias as prefix, so a take of ``glove`` and
``face`` replayed as ``--input take=replay://TAKE.mcap?nest=1`` gives
``take.glove.thumb`` and ``take.face.jawOpen`` next to a live ``glove``, and a
mapping can say ``fresh(glove.thumb, take.glove.thumb)``. With ``device=`` only
that recorded device is nested. Without ``nest`` the names are as recorded
(``nest=0`` is the default, so existing set-ups read the same channels).

Staleness: a recorded device that reappears under its own alias (or, with
``device=``, under this one) reads stale as its recorded URL says (an imported
Live Link take's ``livelink://...?stale=0.084``: the face is lost on the
take's face-lost gaps, as it was on the phone); a ``stale=`` on the replay's
own URL applies to all of them instead. Nested channels are stale only by the
replay's own ``stale=`` (default: never), like the replay device itself.

A take is read once while its file is unchanged (`devices.take.shared_take`): the devices of
one show replaying the same take (the weather show's performers, each its own
``device=``) and the start-up line's channel list share that reading, so the
devices start together instead of one take-read apart each.
"""

from __future__ import annotations

import os
import time

from ..base import ChannelStore, Device, Sample
from ..errors import DeviceError, DeviceFailed, EndOfStream
from ..registry import URL, Option, flag
from ..take import shared_take

FORM = "replay://TAKE.mcap[?speed=1&loop=0&device=ALIAS&nest=0|1]"
OPTIONS = {
    "speed": Option(float, 1.0, "time factor (2: twice as fast; 0: as fast as possible)"),
    "loop": Option(flag, False, "start over at the end"),
    "device": Option(str, "", "replay only this recorded device"),
    "nest": Option(flag, False, "every recorded channel under this alias, recorded alias first (take.glove.thumb)"),
}


def recorded_stale(url: str) -> float | None:
    """The stale time a recorded device's URL gives (None: never, or a URL this machine cannot build)."""
    from .. import registry

    try:
        parsed = URL.parse(url)
        if "stale" in {k for k, _ in parsed.query} or parsed.scheme == "loop":  # loop:// registers itself on make
            mod = registry.scheme_module(parsed.scheme)
            return parsed.options(mod.OPTIONS, mod.FORM)["stale"]
        return registry.make(url).stale_after
    except Exception:  # no pyserial here, a take that is gone: the replay's own stale time
        return None


class ReplayDevice(Device):
    scheme = "replay"

    def __init__(self, url: str, path: str, speed: float, loop: bool, device: str,
                 alias: str | None = None, store: ChannelStore | None = None, nest: bool = False) -> None:
        super().__init__(url, alias or device or "replay", store)
        if speed < 0:
            raise ValueError(f"speed={speed} in {url!r}: expected a factor >= 0")
        self.path, self.speed, self.loop, self.only, self.nest = path, speed, loop, device, nest
        self.batches: list | None = None
        self.index = 0
        self.t0 = 0
        self.stale_after = None

    def _connect(self) -> None:
        if self.batches is None:
            try:
                take = shared_take(self.path)
            except DeviceError as exc:
                raise DeviceFailed(str(exc)) from exc
            if self.only and self.only not in take.devices:
                raise DeviceFailed(f"take {self.path} has no device {self.only!r} "
                                   f"(it has {', '.join(take.devices) or 'none'})")
            self.batches = [b for b in take.batches if not self.only or b.alias == self.only]
            self._set_stale(take.devices)
        self.index = 0
        self.t0 = time.monotonic_ns()

    def _read(self) -> list:
        batches = self.batches
        if self.index >= len(batches):
            if not self.loop or not batches:
                raise EndOfStream(self.path)
            self.index, self.t0 = 0, time.monotonic_ns()
        b = batches[self.index]
        if self.speed > 0:
            due = self.t0 + (b.log_ns - batches[0].log_ns) / self.speed
            wait = (due - time.monotonic_ns()) / 1e9
            if wait > 0:
                if self._stop.wait(min(wait, 0.1)) or wait > 0.1:
                    return []
        self.index += 1
        now = time.monotonic_ns()
        if self.nest:
            out = [Sample(f"{b.alias}.{s.channel}", s.value, now, s.device_time) for s in b.samples]
        else:
            out = [Sample(s.channel, s.value, now, s.device_time) for s in b.samples]
        self._emit(out, alias=self.alias if self.only or self.nest else b.alias)
        return []

    def _set_stale(self, recorded: dict) -> None:
        """Give each alias this replay writes its recorded stale time (see the module docstring)."""
        if self.nest:
            return  # one alias, this device's own stale time (set by open())
        own = self.stale_after  # None unless the replay's URL asked for one
        if self.only:
            targets = {self.alias: recorded.get(self.only, "")}
        else:
            targets = dict(recorded)
        for alias, url in targets.items():
            self.store.set_stale_after(alias, own if own is not None else recorded_stale(url))


def make(url: URL, opts: dict, alias, store) -> ReplayDevice:
    if not url.target:
        raise ValueError(f"{url.text!r} names no take: expected {FORM}")
    if not os.path.isfile(url.target):
        raise DeviceError(f"take {url.target} not found (from {url.text!r})")
    return ReplayDevice(url.text, url.target, opts["speed"], opts["loop"], opts["device"], alias, store,
                        nest=opts["nest"])


def channels(url: URL, opts: dict) -> list[str]:
    take = shared_take(url.target)
    names = {f"{a}.{s.channel}" for a, s in take.samples(opts["device"] or None)}
    return sorted(names)
