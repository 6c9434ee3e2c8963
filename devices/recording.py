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

The writer runs on its own thread behind a queue: devices (and the show's
render loop) never wait on disk. Every `flush_interval` seconds (default 1) the
chunk in progress is closed, and the file flushed and fsynced, so a killed
recorder loses at most that much; the reader (`devices.take`) recovers
unfinished files. A write error (a full disk) never leaves a torn chunk: the
file is ended at its last good chunk (`devices.takefile`), the recorder says so
at once (`recording`, `failures`), and with ``continue_after_failure`` it goes
on in ``take.1.mcap`` once the disk has room again.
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
from .takefile import TakeFile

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
MAX_PARTS = 20
"""The most files one recording writes: the take and its continuations after write errors."""
CONTINUE_MIN_FREE = 64 * 1024
"""Free bytes a continuation waits for (or four of the largest commits so far, if more)."""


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
    continue_after_failure : after a write error, start a continuation file (``take.1.mcap``, ...)
                once the disk has room again (checked every `retry_interval` seconds); without it
                the recorder stays stopped.

    `offset_ns` is the take's monotonic -> wall-clock offset; `log_time(host_ns)`
    applies it. `write` and `write_message` may be called from any thread and never block.

    A write error ends the file at its last good chunk (`devices.takefile`): `recording` turns
    False at once, `failures` names what happened (``recording to take.mcap failed at 12.3 s: No
    space left on device; the take holds 0.0–12.3 s``), what arrives while no file is open is
    counted in `dropped`, and `close` raises DeviceError with the failures. `parts` lists every
    file written, with the span (seconds since the recording started) each holds.
    """

    def __init__(self, path: str, flush_interval: float = 1.0, compression: str = "zstd",
                 chunk_size: int = 1 << 20, offset_ns: int | None = None, *,
                 continue_after_failure: bool = False, retry_interval: float = 1.0) -> None:
        self._mod = require("mcap.writer", "mcap", "record", "recording")
        if compression == "zstd":
            require("zstandard", "zstandard", "record", "zstd-compressed recording")
        kinds = {"zstd": self._mod.CompressionType.ZSTD, "none": self._mod.CompressionType.NONE}
        if compression not in kinds:
            raise ValueError(f"compression={compression!r}: expected zstd or none")
        self._compression = kinds[compression]
        self._chunk_size = chunk_size
        self.path = path  # the file being written: a continuation's, once one started
        self.first_path = path
        self.flush_interval = flush_interval
        self.continue_after_failure = continue_after_failure
        self.retry_interval = retry_interval
        self.counts: dict[str, int] = {}
        self.topic_counts: dict[str, int] = {}
        self.errors = 0
        self.nonfinite = 0
        self.dropped = 0  # samples and messages no file got (while a failed take had no continuation yet)
        self.last_error: str | None = None
        self._bad = 0  # messages lost to a bad value (not JSON), not to the disk
        self._bad_last: str | None = None
        self.failures: list[str] = []
        self.failed_ns: int | None = None  # monotonic ns of the latest write failure
        self.parts: list[dict] = []
        self.on_new_file = None  # () -> None, on the writer thread when a continuation file opens
        self._live = offset_ns is None
        if offset_ns is None:
            self.offset_ns, self._uncertainty = clock_offset()
        else:
            self.offset_ns, self._uncertainty = int(offset_ns), 0
        self._t0_ns = time.monotonic_ns() if self._live else None  # "12.3 s" in reports count from here
        self._declared: list[tuple] = []
        self._topics: set[str] = set()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = False
        self._reported = False
        self._file = self._writer = None
        self._retry_at = 0.0
        self._largest = 0  # the largest commit so far (bytes)
        self.parts.append(self._open(path))
        self._ok = True  # the open file takes what is written (False from a write error to a continuation)
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    @property
    def recording(self) -> bool:
        """True while a file is open and taking what is written (False after a write error until a
        continuation opens, and after close)."""
        return self._ok and not self._closed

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

    def close(self, wait: bool = True) -> None:
        """Write what is queued, finish the file (summary, footer), fsync and close. Idempotent.

        wait=False: only ask the writer thread to finish (the caller never waits on the disk); a
        later ``close()`` waits for it. Raises DeviceError naming every write failure.
        """
        if not self._closed:
            self._closed = True
            self._queue.put(None)
        if not wait or self._reported:
            return
        self._thread.join()
        self._reported = True
        if self.failures or self._bad:
            raise DeviceError(self.failure_text())

    def failure_text(self) -> str:
        """Every write failure in one line ('' when there was none)."""
        parts = list(self.failures)
        if self._bad:
            parts.append(f"take {self.first_path}: {self._bad} messages not written, last: {self._bad_last}")
        if self.dropped:
            parts.append(f"{self.dropped} samples and messages arrived while no take file was open")
        return "; ".join(parts)

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- files ------------------------------------------------------------------
    def _rel(self, ns: int) -> float:
        """Seconds since the recording started (an imported take: since its first message)."""
        if self._t0_ns is None:
            self._t0_ns = ns
        return (ns - self._t0_ns) / 1e9

    def _open(self, path: str, continues: str | None = None) -> dict:
        """Open `path` and begin a take in it (header, metadata, every channel declared so far); returns
        its entry for `parts`."""
        try:
            f = TakeFile(path)
        except OSError as exc:
            raise DeviceError(f"cannot write take {path}: {exc}") from exc
        w = self._mod.Writer(f.sink, chunk_size=self._chunk_size, compression=self._compression)
        w.start(profile="", library="mimesys")
        started = datetime.datetime.now(datetime.timezone.utc) if self._live else None
        how = ("log_time = CLOCK_MONOTONIC ns of the recording host + monotonic_offset_ns (CLOCK_REALTIME)"
               if self._live else
               "log_time = the samples' own times + monotonic_offset_ns (given, not read from clocks)")
        meta = {"clock": how, "monotonic_offset_ns": str(self.offset_ns),
                "offset_uncertainty_ns": str(self._uncertainty),
                "started_utc": started.isoformat() if started else "", "host": socket.gethostname()}
        if continues:
            meta["continues"] = continues  # the take this file continues after a write error
        w.add_metadata(METADATA_NAME, meta)
        self._file, self._writer = f, w
        self._schema = w.register_schema(SCHEMA_NAME, "jsonschema", json.dumps(SCHEMA).encode())
        self._channels: dict[str, int] = {}
        for item in self._declared:
            self._declare(item)
        self._added_ns = self._sunk_ns = None  # newest message handed to the writer / now in the sink
        now = self._rel(time.monotonic_ns()) if self._live else 0.0
        return {"path": path, "from_s": round(now, 3), "to_s": None, "complete": False, "error": None,
                "kept": True}

    def _commit(self, final: bool = False) -> None:
        """The sink's bytes to disk (OSError: the caller ends the file at its last good chunk)."""
        n = self._file.commit(final)
        self._largest = max(self._largest, n)
        if n and self._sunk_ns is not None:
            part = self.parts[-1]
            part["to_s"] = max(part["from_s"], round(self._rel(self._sunk_ns), 3))

    def _fail(self, exc: OSError) -> None:
        """A write error: end the file at its last good chunk and stop taking data until a continuation."""
        f, part = self._file, self.parts[-1]
        self._file = self._writer = None  # what is written from here on is dropped (writes check the writer)
        now = self._rel(time.monotonic_ns()) if self._live else part["to_s"] or 0.0
        reason = exc.strerror or str(exc)
        kept = part["to_s"] is not None and f.good > 0
        held = f"the take holds {part['from_s']:.1f}–{part['to_s']:.1f} s" if kept else "the take holds nothing"
        ended = kept and f.end_at_last_good({"error": reason, "failed_at_s": f"{now:.3f}", "holds": held})
        f.close()
        if not kept:
            try:
                os.unlink(f.path)  # no message in it: a file that holds nothing would only mislead
            except OSError:
                pass
        elif not ended:
            held += " (unfinished: its end could not be written)"
        text = f"recording to {f.path} failed at {now:.1f} s: {reason}; {held}"
        part.update(error=reason, complete=False, kept=kept)
        self.errors += 1
        self.last_error = f"{type(exc).__name__}: {exc}"
        self.failed_ns = time.monotonic_ns()
        self.failures.append(text)
        self._retry_at = time.monotonic() + self.retry_interval
        self._ok = False  # last: whoever sees `recording` go False finds the failure in `failures` (CI of 1bdbed2)

    def _continuation_path(self) -> str:
        root, ext = os.path.splitext(self.first_path)
        k = len(self.parts)
        while os.path.exists(f"{root}.{k}{ext or '.mcap'}"):
            k += 1
        return f"{root}.{k}{ext or '.mcap'}"

    def _try_continue(self) -> None:
        """After a failure: open the next file once the disk has room for a few chunks."""
        self._retry_at = time.monotonic() + self.retry_interval
        if len(self.parts) >= MAX_PARTS:
            self.continue_after_failure = False
            self.failures[-1] += f"; no continuation ({MAX_PARTS} files already)"
            return
        path = self._continuation_path()
        need = max(CONTINUE_MIN_FREE, 4 * self._largest)
        try:
            st = os.statvfs(os.path.dirname(os.path.abspath(path)))
            if st.f_bavail * st.f_frsize < need:
                return
        except (OSError, AttributeError):
            pass
        try:
            part = self._open(path, continues=os.path.basename(self.parts[-1]["path"]))
            self._commit()  # the header: no one is told of the file before it holds one
            self._file.sync()
        except (DeviceError, OSError):
            if self._file is not None:
                self._file.close()
                try:
                    os.unlink(path)
                except OSError:
                    pass
            self._file = self._writer = None
            return
        self.parts.append(part)
        self.path = path
        self._ok = True
        self.failures[-1] += f"; continued in {path} from {part['from_s']:.1f} s"
        if self.on_new_file is not None:
            try:
                self.on_new_file()
            except Exception as exc:  # the continuation records without it
                self._bad += 1
                self._bad_last = f"on_new_file: {type(exc).__name__}: {exc}"

    def _finish(self) -> None:
        if self._writer is None:
            return
        try:
            self._writer.flush()
            self._sunk_ns = self._added_ns
            self._commit()
            self._writer.finish()
            self._commit(final=True)
            self._file.sync()
            self.parts[-1]["complete"] = True
            self._file.close()
        except OSError as exc:
            self._fail(exc)
        self._file = self._writer = None

    # -- writer thread --------------------------------------------------------
    def _declare(self, item) -> None:
        if item[0] == "device":
            self._channel(item[1], item[2])
        else:
            _, topic, name, data = item
            sid = self._writer.register_schema(name, "jsonschema", data)
            self._channels[topic] = self._writer.register_channel(topic, "json", sid)

    def _channel(self, alias: str, url: str = "") -> int:
        cid = self._channels.get(alias)
        if cid is None:
            cid = self._writer.register_channel(alias, "json", self._schema, metadata={"url": url})
            self._channels[alias] = cid
            if ("device", alias, url) not in self._declared:
                self._declared.append(("device", alias, url))
        return cid

    def _add(self, cid: int, host_ns: int, data: bytes) -> None:
        t = host_ns + self.offset_ns
        self._added_ns = host_ns if self._added_ns is None else max(self._added_ns, host_ns)
        before = len(self._file.sink)
        self._writer.add_message(cid, log_time=t, publish_time=t, data=data)
        if len(self._file.sink) != before:  # the chunk was full: it and every message before are in the sink
            self._sunk_ns = self._added_ns

    def _handle(self, item) -> None:
        kind = item[0]
        if kind == "device":
            self._channel(item[1], item[2])
        elif kind == "topic":
            self._declared.append(item)
            self._declare(item)
        elif kind == "message":
            _, topic, host_ns, data = item
            self._add(self._channels[topic], host_ns, data)
        else:
            _, alias, samples = item
            cid = self._channel(alias)
            self.nonfinite += sum(not finite(s.value) for s in samples)
            for host_ns, data in encode_batch(samples):
                self._add(cid, host_ns, data)

    def _drop(self, item) -> None:
        """No file open (after a write error): keep declarations for a continuation, count the rest."""
        kind = item[0]
        if kind == "device":
            if not any(d[0] == "device" and d[1] == item[1] for d in self._declared):
                self._declared.append(item)
        elif kind == "topic":
            self._declared.append(item)
        else:
            self.dropped += 1 if kind == "message" else len(item[2])

    def _run(self) -> None:
        next_flush = time.monotonic() + self.flush_interval
        while True:
            wake = next_flush
            if self._writer is None and self.continue_after_failure:
                wake = min(wake, self._retry_at)
            try:
                item = self._queue.get(timeout=max(0.0, wake - time.monotonic()))
            except queue.Empty:
                item = _TICK
            if item is None:
                self._finish()
                return
            if item is not _TICK:
                if self._writer is None:
                    self._drop(item)
                else:
                    try:
                        self._handle(item)
                    except (ValueError, TypeError) as exc:  # a bad value: that message is lost, counted
                        self.errors += 1
                        self._bad += 1
                        self.last_error = self._bad_last = f"{type(exc).__name__}: {exc}"
            now = time.monotonic()
            if self._writer is not None:
                try:
                    if now >= next_flush:
                        self._writer.flush()
                        self._sunk_ns = self._added_ns
                        self._commit()
                        self._file.sync()
                    elif len(self._file.sink):
                        self._commit()
                except OSError as exc:  # disk full, I/O error: the take ends at its last good chunk
                    self._fail(exc)
            elif self.continue_after_failure and now >= self._retry_at:
                self._try_continue()
            if now >= next_flush:
                next_flush = now + self.flush_interval
