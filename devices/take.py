"""Reading takes: every complete record, also from a file whose recorder was killed.

The non-seeking reader walks the records from the start, so an unfinished file
(no summary, no footer, a last chunk cut off) yields everything before the cut;
`Take.complete` says whether the file was finished and `Take.error` what
stopped the walk early.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

from .base import Sample
from .errors import DeviceError, require

MAGIC = b"\x89MCAP0\r\n"


@dataclass
class Batch:
    """One recorded batch: host time (ns), device alias, samples (host_ns = log time)."""

    log_ns: int
    alias: str
    samples: list


@dataclass
class Take:
    path: str
    devices: dict = field(default_factory=dict)   # alias -> url
    batches: list = field(default_factory=list)   # Batch, in log-time order
    complete: bool = False
    error: str | None = None

    @property
    def duration_s(self) -> float:
        if not self.batches:
            return 0.0
        return (self.batches[-1].log_ns - self.batches[0].log_ns) / 1e9

    def samples(self, alias: str | None = None) -> list:
        """All samples (of one device, or all) in replay order as ``(alias, Sample)``."""
        return [(b.alias, s) for b in self.batches if alias in (None, b.alias) for s in b.samples]


def _samples(data: bytes, log_ns: int) -> list:
    msg = json.loads(data)
    out = []
    for item in msg["samples"]:
        v = item["value"]
        out.append(Sample(item["channel"], tuple(v) if isinstance(v, list) else v, log_ns,
                          item.get("device_time")))
    return out


def read_take(path: str) -> Take:
    """Read a take (finished or not). Raises DeviceError when the file is not an MCAP take."""
    reader_mod = require("mcap.reader", "mcap", "record", "reading takes")
    take = Take(path)
    try:
        f = open(path, "rb")
    except OSError as exc:
        raise DeviceError(f"cannot read take {path}: {exc}") from exc
    with f:
        if f.read(len(MAGIC)) != MAGIC:
            raise DeviceError(f"{path} is not an MCAP take (bad magic)")
        f.seek(0)
        reader = reader_mod.NonSeekingReader(f, validate_crcs=True)
        batches = []
        try:
            for _schema, channel, message in reader.iter_messages(log_time_order=False):
                take.devices.setdefault(channel.topic, channel.metadata.get("url", ""))
                batches.append(Batch(message.log_time, channel.topic, _samples(message.data, message.log_time)))
            take.complete = True
        except Exception as exc:  # a truncated tail: keep what was read, say what stopped us
            take.error = f"{type(exc).__name__}: {exc}"
    # stable sort: equal times keep file order (device threads wrote them in that order)
    batches.sort(key=lambda b: b.log_ns)
    take.batches = batches
    if not take.complete and not batches and not take.devices:
        raise DeviceError(f"take {path} holds no readable records ({take.error})")
    return take


def take_info(path: str) -> dict:
    """``{"duration_s", "complete", "error", "devices": {ALIAS: {"url", "samples", "rate_hz",
    "channels": {CHANNEL: n}}}}``; rate_hz is batches per second."""
    take = read_take(path)
    devs: dict = {}
    first: dict = {}
    last: dict = {}
    batches: dict = {}
    for alias, url in take.devices.items():
        devs[alias] = {"url": url, "samples": 0, "rate_hz": 0.0, "channels": {}}
    for b in take.batches:
        d = devs[b.alias]
        d["samples"] += len(b.samples)
        for s in b.samples:
            d["channels"][s.channel] = d["channels"].get(s.channel, 0) + 1
        first.setdefault(b.alias, b.log_ns)
        last[b.alias] = b.log_ns
        batches[b.alias] = batches.get(b.alias, 0) + 1
    for alias, d in devs.items():
        span = (last.get(alias, 0) - first.get(alias, 0)) / 1e9
        if span > 0:
            d["rate_hz"] = round((batches[alias] - 1) / span, 3)
    return {"path": path, "duration_s": round(take.duration_s, 6), "complete": take.complete,
            "error": take.error, "devices": devs}
