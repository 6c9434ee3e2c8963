"""Reading takes: every complete record, also from a file whose recorder was killed.

The records are walked from the start (mcap's stream reader), so an unfinished
file (no summary, no footer, a last chunk cut off) yields everything before the
cut; `Take.complete` says whether the file was finished and `Take.error` what
stopped the walk early.

Device channels (schema ``mimesys.Samples``) become `Take.devices` and
`Take.batches`; every other topic (the show's ``/mimesys/weights``) goes to
`Take.topics` as ``(log_ns, data)``. All times are the take's log time
(wall-clock ns since the Unix epoch; a take made before that change: this
host's monotonic ns), batches and samples alike, so a replay on one clock can
interleave samples and frames. `Take.monotonic_offset_ns` turns a log time back
into the recording host's monotonic time.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

from .base import Sample
from .errors import DeviceError, require

MAGIC = b"\x89MCAP0\r\n"
SAMPLES_SCHEMA = "mimesys.Samples"
TAKE_METADATA = "mimesys.take"


@dataclass
class Batch:
    """One recorded batch: log time (ns), device alias, samples (host_ns = log time)."""

    log_ns: int
    alias: str
    samples: list


@dataclass
class Take:
    path: str
    devices: dict = field(default_factory=dict)   # alias -> url
    batches: list = field(default_factory=list)   # Batch, in log-time order
    topics: dict = field(default_factory=dict)    # topic -> [(log_ns, data bytes)], in log-time order
    topic_schemas: dict = field(default_factory=dict)  # topic -> schema name
    metadata: dict = field(default_factory=dict)  # metadata record name -> {key: value}
    complete: bool = False
    error: str | None = None

    @property
    def monotonic_offset_ns(self) -> int | None:
        """Log time minus the recording host's CLOCK_MONOTONIC (None: a take logged in monotonic time)."""
        raw = self.metadata.get(TAKE_METADATA, {}).get("monotonic_offset_ns")
        return int(raw) if raw is not None else None

    @property
    def duration_s(self) -> float:
        times = [b.log_ns for b in self.batches[:1] + self.batches[-1:]]
        times += [m[0] for msgs in self.topics.values() for m in (msgs[:1] + msgs[-1:])]
        return (max(times) - min(times)) / 1e9 if times else 0.0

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
    require("mcap.reader", "mcap", "record", "reading takes")
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    take = Take(path)
    try:
        f = open(path, "rb")
    except OSError as exc:
        raise DeviceError(f"cannot read take {path}: {exc}") from exc
    with f:
        if f.read(len(MAGIC)) != MAGIC:
            raise DeviceError(f"{path} is not an MCAP take (bad magic)")
        f.seek(0)
        batches: list = []
        schemas: dict = {}
        channels: dict = {}  # channel id -> (topic, is a device)
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                if isinstance(rec, Message):
                    topic, device = channels[rec.channel_id]
                    if device:
                        batches.append(Batch(rec.log_time, topic, _samples(rec.data, rec.log_time)))
                    else:
                        take.topics[topic].append((rec.log_time, bytes(rec.data)))
                elif isinstance(rec, Channel):
                    name = schemas.get(rec.schema_id, "")
                    device = name == SAMPLES_SCHEMA
                    channels[rec.id] = (rec.topic, device)
                    if device:
                        take.devices.setdefault(rec.topic, rec.metadata.get("url", ""))
                    else:
                        take.topics.setdefault(rec.topic, [])
                        take.topic_schemas[rec.topic] = name
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Metadata):
                    take.metadata[rec.name] = dict(rec.metadata)
            take.complete = True
        except Exception as exc:  # a truncated tail: keep what was read, say what stopped us
            take.error = f"{type(exc).__name__}: {exc}"
    # stable sorts: equal times keep file order (device threads wrote them in that order)
    batches.sort(key=lambda b: b.log_ns)
    take.batches = batches
    for msgs in take.topics.values():
        msgs.sort(key=lambda m: m[0])
    if not take.complete and not batches and not take.devices and not take.topics:
        raise DeviceError(f"take {path} holds no readable records ({take.error})")
    return take


def take_info(path: str) -> dict:
    """``{"duration_s", "complete", "error", "started_utc", "monotonic_offset_ns",
    "devices": {ALIAS: {"url", "samples", "rate_hz", "channels": {CHANNEL: n}}},
    "topics": {TOPIC: {"schema", "messages", "rate_hz"}}}``; rate_hz is batches (messages) per second."""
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
    topics = {}
    for topic, msgs in take.topics.items():
        span = (msgs[-1][0] - msgs[0][0]) / 1e9 if msgs else 0.0
        topics[topic] = {"schema": take.topic_schemas.get(topic, ""), "messages": len(msgs),
                         "rate_hz": round((len(msgs) - 1) / span, 3) if span > 0 else 0.0}
    meta = take.metadata.get(TAKE_METADATA, {})
    return {"path": path, "duration_s": round(take.duration_s, 6), "complete": take.complete,
            "error": take.error, "started_utc": meta.get("started_utc") or None,
            "monotonic_offset_ns": take.monotonic_offset_ns, "devices": devs, "topics": topics}
