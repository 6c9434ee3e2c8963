"""Recording takes as MCAP: one channel per device, JSON messages with a JSON Schema.

Each message is one batch of samples of one device that arrived together
(same host time): ``{"samples": [{"channel": "index", "value": 0.5,
"device_time": 12.3?}, ...]}``. Foxglove plots e.g.
``/glove.samples[:]{channel=="index"}.value``. The MCAP channel's metadata
holds the device URL. Other topics (the show's ``/mimesys/weights``, one JSON
message per frame) are declared with `add_topic` and written with
`write_message`; readers keep them apart from the devices (`Take.topics`).

Time: log and publish time are wall-clock ns (CLOCK_REALTIME), so takes of
several stations line up and a viewer shows the real date. Samples carry
``time.monotonic_ns()`` of this host; the recorder reads both clocks once at
the start and writes every message at ``host_ns + monotonic_offset_ns`` - one
fixed offset, so spacing within a take is the monotonic spacing exactly (no
NTP step lands inside a take). The offset is kept in the take's ``mimesys.take``
metadata record (also in a take that was never finished).

The writer runs on its own thread behind a queue: devices never wait on disk.
Every `flush_interval` seconds (default 1) the chunk in progress is closed, and
the file flushed and fsynced, so a killed recorder loses at most that much; the
reader (`devices.take`) recovers unfinished files.
"""

from __future__ import annotations

import datetime
import json
import os
import queue
import socket
import threading
import time

from .base import Device, finite
from .errors import DeviceError, require

SCHEMA_NAME = "mimesys.Samples"
SCHEMA = {
    "title": SCHEMA_NAME,
    "description": "A batch of samples of one device that arrived together",
    "type": "object",
    "properties": {
        "samples": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "channel": {"type": "string"},
                    "value": {"oneOf": [{"type": "number"},
                                        {"type": "array", "items": {"type": "number"}}]},
                    "device_time": {"type": "number", "description": "device clock, seconds"},
                },
                "required": ["channel", "value"],
            },
        }
    },
    "required": ["samples"],
}
_TICK = object()
METADATA_NAME = "mimesys.take"


def clock_offset(reads: int = 7) -> tuple[int, int]:
    """(CLOCK_REALTIME - CLOCK_MONOTONIC in ns, its uncertainty in ns), from the tightest of `reads`
    wall-clock reads bracketed by two monotonic ones."""
    best = None
    for _ in range(reads):
        m0 = time.monotonic_ns()
        w = time.time_ns()
        m1 = time.monotonic_ns()
        if best is None or m1 - m0 < best[1]:
            best = (w - (m0 + m1) // 2, m1 - m0)
    return best


def _json(obj) -> bytes:
    # allow_nan=False: strict readers (Foxglove's) reject NaN/Infinity, so a take never holds them
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def encode_batch(samples: list) -> list[tuple[int, bytes]]:
    """Group consecutive samples with the same host time: ``[(host_ns, json bytes), ...]``.

    Samples whose value is NaN or infinite are left out (count them with `finite`).
    """
    out, group, t = [], [], None
    for s in samples:
        if not finite(s.value):
            continue
        if s.host_ns != t and group:
            out.append((t, _json({"samples": group})))
            group = []
        t = s.host_ns
        v = list(s.value) if isinstance(s.value, tuple) else s.value
        item = {"channel": s.channel, "value": v}
        if s.device_time is not None:
            item["device_time"] = s.device_time
        group.append(item)
    if group:
        out.append((t, _json({"samples": group})))
    return out


class Recorder:
    """Writes every sample of the attached devices (and any declared topic) to an MCAP take.

    path : the take file (written in place: a crash leaves a readable prefix).
    flush_interval : seconds between flush + fsync (the most a crash can lose).
    compression : "zstd" or "none".
    offset_ns : None (live: CLOCK_REALTIME - CLOCK_MONOTONIC, read now), or the offset to add to
                the samples' times when they are not this host's monotonic ns (an imported
                take whose times are already its log times: 0).

    `offset_ns` is the take's monotonic -> wall-clock offset; `log_time(host_ns)`
    applies it. `write` and `write_message` may be called from any thread and never block.
    """

    def __init__(self, path: str, flush_interval: float = 1.0, compression: str = "zstd",
                 chunk_size: int = 1 << 20, offset_ns: int | None = None) -> None:
        writer_mod = require("mcap.writer", "mcap", "record", "recording")
        if compression == "zstd":
            require("zstandard", "zstandard", "record", "zstd-compressed recording")
        kinds = {"zstd": writer_mod.CompressionType.ZSTD, "none": writer_mod.CompressionType.NONE}
        if compression not in kinds:
            raise ValueError(f"compression={compression!r}: expected zstd or none")
        self.path = path
        self.flush_interval = flush_interval
        self.counts: dict[str, int] = {}
        self.topic_counts: dict[str, int] = {}
        self.errors = 0
        self.nonfinite = 0
        self.last_error: str | None = None
        if offset_ns is None:
            self.offset_ns, uncertainty = clock_offset()
            how = "log_time = CLOCK_MONOTONIC ns of the recording host + monotonic_offset_ns (CLOCK_REALTIME)"
        else:
            self.offset_ns, uncertainty = int(offset_ns), 0
            how = "log_time = the samples' own times + monotonic_offset_ns (given, not read from clocks)"
        try:
            self._file = open(path, "wb")
        except OSError as exc:
            raise DeviceError(f"cannot write take {path}: {exc}") from exc
        self._writer = writer_mod.Writer(self._file, chunk_size=chunk_size, compression=kinds[compression])
        self._writer.start(profile="", library="mimesys")
        started = datetime.datetime.now(datetime.timezone.utc) if offset_ns is None else None
        self._writer.add_metadata(METADATA_NAME, {
            "clock": how, "monotonic_offset_ns": str(self.offset_ns), "offset_uncertainty_ns": str(uncertainty),
            "started_utc": started.isoformat() if started else "", "host": socket.gethostname()})
        self._schema = self._writer.register_schema(SCHEMA_NAME, "jsonschema", json.dumps(SCHEMA).encode())
        self._channels: dict[str, int] = {}
        self._topics: set[str] = set()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    def log_time(self, host_ns: int) -> int:
        """The take's log time (wall-clock ns) of this host's monotonic time `host_ns`."""
        return host_ns + self.offset_ns

    def add_device(self, alias: str, url: str) -> None:
        """Declare a device (its MCAP channel carries the URL) before its first samples."""
        if alias in self._topics:
            raise ValueError(f"{alias!r} is already a topic of take {self.path}")
        self.counts.setdefault(alias, 0)
        self._queue.put(("device", alias, url))

    def add_topic(self, topic: str, schema_name: str, schema: dict) -> None:
        """Declare a non-device topic of JSON messages with a JSON Schema (e.g. ``/mimesys/weights``)."""
        if topic in self.counts:
            raise ValueError(f"{topic!r} is already a device of take {self.path}")
        if schema_name == SCHEMA_NAME:
            raise ValueError(f"schema name {SCHEMA_NAME!r} is reserved for device samples")
        self._topics.add(topic)
        self.topic_counts.setdefault(topic, 0)
        self._queue.put(("topic", topic, schema_name, json.dumps(schema).encode()))

    def attach(self, device: Device) -> None:
        """Record every batch `device` produces from now on."""
        self.add_device(device.alias, device.url)
        device.subscribe(self.write)

    def write(self, alias: str, samples: list) -> None:
        """Queue a batch of samples (host_ns: this host's monotonic ns). Any thread, never blocks."""
        if self._closed:
            return
        self.counts[alias] = self.counts.get(alias, 0) + len(samples)
        self._queue.put(("samples", alias, samples))

    def write_message(self, topic: str, host_ns: int, data: bytes) -> None:
        """Queue one message of a declared topic, stamped like samples (host_ns: this host's
        monotonic ns, logged as `log_time(host_ns)`). Any thread, never blocks."""
        if topic not in self._topics:
            raise ValueError(f"topic {topic!r} was not declared with add_topic")
        if self._closed:
            return
        self.topic_counts[topic] += 1
        self._queue.put(("message", topic, host_ns, bytes(data)))

    def close(self) -> None:
        """Write what is queued, finish the file (summary, footer), fsync and close. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        try:
            self._writer.finish()
            self._sync()
        except OSError as exc:
            self._fail(exc)
        finally:
            self._file.close()
        if self.last_error:
            raise DeviceError(f"take {self.path}: {self.errors} write errors, last: {self.last_error}")

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- writer thread --------------------------------------------------------
    def _channel(self, alias: str, url: str = "") -> int:
        cid = self._channels.get(alias)
        if cid is None:
            cid = self._writer.register_channel(alias, "json", self._schema, metadata={"url": url})
            self._channels[alias] = cid
        return cid

    def _handle(self, item) -> None:
        kind = item[0]
        if kind == "device":
            self._channel(item[1], item[2])
        elif kind == "topic":
            _, topic, name, data = item
            sid = self._writer.register_schema(name, "jsonschema", data)
            self._channels[topic] = self._writer.register_channel(topic, "json", sid)
        elif kind == "message":
            _, topic, host_ns, data = item
            t = host_ns + self.offset_ns
            self._writer.add_message(self._channels[topic], log_time=t, publish_time=t, data=data)
        else:
            _, alias, samples = item
            cid = self._channel(alias)
            self.nonfinite += sum(not finite(s.value) for s in samples)
            for host_ns, data in encode_batch(samples):
                t = host_ns + self.offset_ns
                self._writer.add_message(cid, log_time=t, publish_time=t, data=data)

    def _sync(self) -> None:
        self._writer.flush()
        os.fsync(self._file.fileno())

    def _fail(self, exc: Exception) -> None:
        self.errors += 1
        self.last_error = f"{type(exc).__name__}: {exc}"

    def _run(self) -> None:
        next_flush = time.monotonic() + self.flush_interval
        while True:
            try:
                item = self._queue.get(timeout=max(0.0, next_flush - time.monotonic()))
            except queue.Empty:
                item = _TICK
            if item is None:
                return
            try:
                if item is not _TICK:
                    self._handle(item)
                if time.monotonic() >= next_flush:
                    self._sync()
                    next_flush = time.monotonic() + self.flush_interval
            except (OSError, ValueError, TypeError) as exc:  # disk full, bad value: counted, reported on close
                self._fail(exc)
