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

Reading is bounded by the file (`read_take`): a chunk may declare at most `MAX_CHUNK`
inflated bytes and inflates no further than it declares, and all chunks together at most
`MAX_INFLATE_RATIO` times the file (at least `MIN_INFLATE`): a 33 KB file of zstd
run-length blocks cannot make the reader inflate and parse a gigabyte. A record whose
framing is sound (its CRC matches) but whose content is not a take's (a batch that is
not JSON, JSON nested without end, values that are not numbers) is a `TakeError` naming
the file, the topic and the log time; only a cut or damaged tail ends the walk early.
"""

from __future__ import annotations

import io
import json
import os
import threading
from collections import OrderedDict
from dataclasses import dataclass, field, replace

from .base import Sample
from .errors import DeviceError, require

MAGIC = b"\x89MCAP0\r\n"
SAMPLES_SCHEMA = "mimesys.Samples"
TAKE_METADATA = "mimesys.take"
MAX_CHUNK = 64 * 2**20
"""Inflated bytes one chunk may declare (our recorder writes 1 MiB chunks)."""
MIN_INFLATE = 64 * 2**20
MAX_INFLATE_RATIO = 100
"""All chunks of a take inflate to at most max(MIN_INFLATE, MAX_INFLATE_RATIO x the file's
size); takes of samples compress about 10 times, the most repetitive well under 100."""


class TakeError(DeviceError):
    """A take whose records are intact but whose content is not a take's, or would inflate
    beyond the bounds above."""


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


def _number(v: object) -> bool:
    """A JSON number (json.loads makes exactly int or float; bool is neither here)."""
    t = type(v)
    return t is float or t is int


def _samples(data: bytes, log_ns: int, where: str) -> list:
    """The Samples of one batch message; TakeError naming `where` for anything else."""
    try:
        msg = json.loads(data)
    except RecursionError:
        raise TakeError(f"{where} is nested too deeply to parse") from None
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError
        raise TakeError(f"{where} is not valid JSON ({exc})") from None
    items = msg.get("samples") if type(msg) is dict else None
    if type(items) is not list:
        raise TakeError(f"{where} is not a batch of samples (expected {{\"samples\": [...]}})")
    out = []
    for item in items:
        if type(item) is not dict:
            raise TakeError(f"{where}: a sample is {type(item).__name__}, expected an object")
        channel, v, device_time = item.get("channel"), item.get("value"), item.get("device_time")
        if not _number(v):
            if type(v) is not list or not all(_number(x) for x in v):
                raise TakeError(f"{where}: sample {repr(channel)[:40]} has value {repr(v)[:40]}, expected a number "
                                "or a list of numbers")
            v = tuple(v)
        if type(channel) is not str or (device_time is not None and not _number(device_time)):
            raise TakeError(f"{where}: a sample has channel {repr(channel)[:40]} and device_time "
                            f"{repr(device_time)[:40]}, expected a name and seconds")
        out.append(Sample(channel, v, log_ns, device_time))
    return out


def _records(f, path: str):
    """The records of an open MCAP file, chunks inflated within the bounds of the module docstring."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader, breakup_chunk

    size = os.fstat(f.fileno()).st_size
    budget = max(MIN_INFLATE, MAX_INFLATE_RATIO * size)
    inflated = 0
    for rec in StreamReader(f, emit_chunks=True, validate_crcs=True, record_size_limit=size).records:
        if not isinstance(rec, Chunk):
            yield rec
            continue
        where = f"{path}: the chunk of messages logged from {rec.message_start_time} ns"
        if rec.uncompressed_size > MAX_CHUNK:
            raise TakeError(f"{where} says it inflates to {rec.uncompressed_size} bytes, more than the "
                            f"{MAX_CHUNK >> 20} MiB a take's chunk may hold ({len(rec.data)} bytes in the file)")
        inflated += rec.uncompressed_size
        if inflated > budget:
            raise TakeError(f"{where}: the chunks so far inflate to {inflated} bytes, more than "
                            f"{MAX_INFLATE_RATIO} times the file's {size} bytes")
        data = _inflate(rec, where)
        yield from breakup_chunk(replace(rec, compression="", data=data), validate_crc=True)


def _inflate(chunk, where: str) -> bytes:
    """A chunk's records, inflated to no more than the size it declares."""
    limit = chunk.uncompressed_size
    if chunk.compression == "":
        data = chunk.data
    elif chunk.compression == "zstd":
        zstandard = require("zstandard", "zstandard", "record", "reading zstd-compressed takes")
        try:
            with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data)) as r:
                data = r.read(limit + 1)
        except zstandard.ZstdError as exc:
            raise TakeError(f"{where} does not inflate: {exc}") from None
    elif chunk.compression == "lz4":
        lz4 = require("lz4.frame", "lz4", "record", "reading lz4-compressed takes")
        try:
            data = lz4.LZ4FrameDecompressor().decompress(chunk.data, max_length=limit + 1)
        except RuntimeError as exc:
            raise TakeError(f"{where} does not inflate: {exc}") from None
    else:
        raise TakeError(f"{where} is compressed with {chunk.compression!r} (expected zstd, lz4 or none)")
    if len(data) != limit:
        raise TakeError(f"{where} inflates to {'more than ' if len(data) > limit else ''}{len(data)} bytes, "
                        f"it says {limit}")
    return data


def read_take(path: str) -> Take:
    """Read a take (finished or not). Raises DeviceError when the file is not an MCAP take, and
    TakeError when its records hold what no take holds (see the module docstring)."""
    require("mcap.reader", "mcap", "record", "reading takes")
    from mcap.records import Channel, Message, Metadata, Schema

    take = Take(path)
    try:
        f = open(path, "rb")
    except OSError as exc:
        raise DeviceError(f"cannot read take {path}: {exc}") from exc
    with f:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            raise DeviceError(f"{path} is not an MCAP take ({'an empty file' if not head else 'bad magic'})")
        f.seek(0)
        batches: list = []
        schemas: dict = {}
        channels: dict = {}  # channel id -> (topic, is a device)
        try:
            for rec in _records(f, path):
                if isinstance(rec, Message):
                    topic, device = channels[rec.channel_id]
                    if device:
                        where = f"{path}: the {topic} batch logged at {rec.log_time} ns"
                        batches.append(Batch(rec.log_time, topic, _samples(rec.data, rec.log_time, where)))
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
        except TakeError:
            raise
        except Exception as exc:  # a truncated tail: keep what was read, say what stopped us
            take.error = f"{type(exc).__name__}: {exc}"
    # stable sorts: equal times keep file order (device threads wrote them in that order)
    batches.sort(key=lambda b: b.log_ns)
    take.batches = batches
    for msgs in take.topics.values():
        msgs.sort(key=lambda m: m[0])
    if not take.complete and not batches and not take.devices and not take.topics:
        raise DeviceError(f"take {path} holds no readable records ({take.error})")
    offset = take.metadata.get(TAKE_METADATA, {}).get("monotonic_offset_ns")
    try:
        int(offset if offset is not None else 0)
    except ValueError:
        raise TakeError(f"{path}: the {TAKE_METADATA} metadata's monotonic_offset_ns is {offset[:40]!r}, "
                        "expected a whole number of ns") from None
    return take


_TAKES: OrderedDict = OrderedDict()  # (real path, mtime ns, size) -> Take, newest last
_TAKES_LOCK = threading.Lock()
_TAKES_KEPT = 2


def shared_take(path: str) -> Take:
    """`read_take`, read once for every reader in this process while the file is unchanged (a take still
    being written changes size and mtime, so it is read again): the replay devices of one take, the
    start-up line's channel list, a demo's or a render's timeline and sound. Callers only read it."""
    try:
        st = os.stat(path)
    except OSError:
        return read_take(path)  # gone: read_take says so in its own words
    key = (os.path.realpath(path), st.st_mtime_ns, st.st_size)
    with _TAKES_LOCK:  # a second reader of the same take waits for the first reading, then shares it
        take = _TAKES.get(key)
        if take is None:
            take = read_take(path)
            _TAKES[key] = take
            while len(_TAKES) > _TAKES_KEPT:
                _TAKES.popitem(last=False)
        else:
            _TAKES.move_to_end(key)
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
