"""Show statistics: frame times, input latency, device counters, and the live terminal line."""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


def percentiles(values, qs=(50, 99)) -> dict:
    """{"p50": .., "p99": ..} of `values` (ms), None for an empty list."""
    if len(values) == 0:
        return {f"p{q}": None for q in qs}
    a = np.asarray(values, np.float64)
    return {f"p{q}": round(float(np.percentile(a, q)), 3) for q in qs}


class Histogram:
    """Percentiles of a stream of durations (ms) in fixed memory: 2,400 log-spaced bins from 1 µs to
    100 s (0.8 % wide), so an hours-long show's statistics cost what a minute's do."""

    EDGES = np.geomspace(1e-3, 1e5, 2401)

    def __init__(self):
        self.counts = np.zeros(len(self.EDGES) + 1, np.int64)  # + under- and overflow
        self.n = 0
        self.max = 0.0

    def add(self, ms: float) -> None:
        self.counts[np.searchsorted(self.EDGES, ms)] += 1
        self.n += 1
        if ms > self.max:
            self.max = ms

    def extend(self, values) -> None:
        a = np.asarray(values, np.float64)
        if a.size:
            np.add.at(self.counts, np.searchsorted(self.EDGES, a), 1)
            self.n += a.size
            self.max = max(self.max, float(a.max()))

    def __len__(self) -> int:
        return self.n

    def percentile(self, q: float) -> float | None:
        if not self.n:
            return None
        k = int(np.searchsorted(np.cumsum(self.counts), q / 100 * self.n, side="left"))
        if k == 0:
            return float(self.EDGES[0])
        if k >= len(self.EDGES):
            return self.max
        return float(np.sqrt(self.EDGES[k - 1] * self.EDGES[k]))  # the bin's geometric middle

    def summary(self, qs=(50, 99)) -> dict:
        return {f"p{q}": None if self.percentile(q) is None else round(self.percentile(q), 3) for q in qs}


class Recent:
    """The last `n` durations (ms) in a ring: percentiles of what just happened (the monitor's live figures)."""

    def __init__(self, n: int = 1024):
        self.values = np.full(n, np.nan)
        self.k = 0

    def extend(self, values: np.ndarray) -> None:
        a = np.asarray(values, np.float64)[-len(self.values):]
        idx = (self.k + np.arange(len(a))) % len(self.values)
        self.values[idx] = a
        self.k = (self.k + len(a)) % len(self.values)

    def summary(self, qs=(50, 99)) -> dict:
        v = self.values[np.isfinite(self.values)]
        return percentiles(v, qs)


@dataclass
class ShowStats:
    """What a show counts. Times in ms; `frame_ms` is snapshot → frame handed to the outputs.

    Latency (`add_arrivals`): for every datagram or read whose samples a frame used, from its receive
    stamp (the socket's arrival time, the serial read; `devices.base.Snapshot.arrivals`) to that frame's
    start (`input_to_frame_ms`: it is in the frame) and to the frame handed to the outputs
    (`input_to_output_ms`); `recent_*` hold the last ~1000 of each for the monitor.
    """

    fps_target: float = 0.0
    frames: int = 0
    dropped: int = 0
    slots: int = 0          # slots of the show: every one a frame or a drop (the files' frame count)
    seconds: float = 0.0
    frame_ms: Histogram = field(default_factory=Histogram)
    input_to_frame_ms: Histogram = field(default_factory=Histogram)
    input_to_output_ms: Histogram = field(default_factory=Histogram)
    recent_to_frame_ms: Recent = field(default_factory=Recent)
    recent_to_output_ms: Recent = field(default_factory=Recent)
    max_gap_ms: float = 0.0
    nonfinite_inputs: int = 0
    output_dropped: int = 0
    devices: dict = field(default_factory=dict)
    outputs: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    recording: dict = field(default_factory=dict)  # takes written (path, from_s, to_s, complete, error), failures
    control: dict = field(default_factory=dict)    # the control port's counters (received, refused, ...)

    def add_arrivals(self, arrivals, start_ns: int, output_ns: int) -> None:
        """A frame that started at `start_ns` and reached the outputs at `output_ns` used the reads
        stamped `arrivals` (monotonic ns)."""
        a = np.asarray(arrivals, np.int64)
        to_frame = np.maximum(start_ns - a, 0) / 1e6  # a kernel stamp moved between clocks may lead by ns
        to_output = np.maximum(output_ns - a, 0) / 1e6
        self.input_to_frame_ms.extend(to_frame)
        self.input_to_output_ms.extend(to_output)
        self.recent_to_frame_ms.extend(to_frame)
        self.recent_to_output_ms.extend(to_output)

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    def to_json(self) -> dict:
        return {
            "frames": self.frames,
            "dropped": self.dropped,
            "slots": self.slots,
            "fps": round(self.fps, 3),
            "fps_target": self.fps_target,
            "seconds": round(self.seconds, 3),
            "frame_ms": self.frame_ms.summary(),
            "input_to_frame_ms": self.input_to_frame_ms.summary(),
            "input_to_output_ms": self.input_to_output_ms.summary(),
            "latency_samples": len(self.input_to_frame_ms),
            "max_frame_gap_ms": round(self.max_gap_ms, 3),
            "nonfinite_inputs": self.nonfinite_inputs,
            "output_dropped_frames": self.output_dropped,
            "devices": self.devices,
            "outputs": self.outputs,
            "warnings": self.warnings,
            "recording": self.recording,
            "control": self.control,
        }

    def write(self, path) -> Path:
        """Write the stats JSON atomically."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_name(p.name + ".partial")
        tmp.write_text(json.dumps(self.to_json(), indent=2) + "\n")
        os.replace(tmp, p)
        return p


def device_stats(dev) -> dict:
    c = dev.counters
    out = {"state": dev.state.value, "samples": c.samples, "parse_errors": c.parse_errors,
           "reconnects": c.reconnects, "errors": c.errors, "nonfinite": c.nonfinite, "url": dev.url,
           "channels": dev.store.count(dev.alias), "channels_refused": c.channels_refused}
    if dev.last_error:
        out["last_error"] = dev.last_error
    return out


class LiveLine:
    """One refreshing terminal line: fps, dropped frames, each device's state and rate, busiest motions.

    Written to a tty only (a pipe or CI log gets nothing), at most `every` seconds apart.
    """

    def __init__(self, stream=None, every: float = 0.25, enabled: bool | None = None):
        self.stream = stream or sys.stderr
        self.every = every
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self._last = 0.0
        self._counts: dict[str, tuple[float, int]] = {}
        self._frames = (time.monotonic(), 0)
        self._width = 0

    def update(self, stats: ShowStats, devices, names: list[str], weights: np.ndarray,
               record: str | None = None, muted=frozenset(), alert: str | None = None) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < self.every:
            return
        self._last = now
        self.stream.write("\r" + self.render(stats, devices, names, weights, now, record, muted, alert) + "\x1b[K")
        self.stream.flush()

    def render(self, stats: ShowStats, devices, names, weights, now: float, record: str | None = None,
               muted=frozenset(), alert: str | None = None) -> str:
        """record: the take's state (`Show.record_status`); a failed take leads the line. muted: the
        devices the director muted (they read "muted", whatever their own state). alert: failed
        outputs (`Show.output_status`), first of all."""
        t0, f0 = self._frames
        fps = (stats.frames - f0) / (now - t0) if now > t0 else 0.0
        self._frames = (now, stats.frames)
        parts = [f"{fps:5.1f} fps", f"dropped {stats.dropped}"]
        if record is not None:
            parts.insert(0 if record.startswith("NOT") else len(parts), record)
        if alert:
            parts.insert(0, alert)
        for d in devices:
            tp, n0 = self._counts.get(d.alias, (now, d.counters.samples))
            rate = (d.counters.samples - n0) / (now - tp) if now > tp else 0.0
            self._counts[d.alias] = (now, d.counters.samples)
            parts.append(f"{d.alias} {'muted' if d.alias in muted else d.state.value} {rate:.0f}/s")
        if len(weights):
            top = np.argsort(-np.abs(weights), kind="stable")[:4]
            parts.append(" ".join(f"{names[k]} {weights[k]:.2f}" for k in top if abs(weights[k]) > 0.005) or "at rest")
        width = shutil.get_terminal_size((120, 20)).columns - 1
        return " | ".join(parts)[:width]

    def close(self) -> None:
        if self.enabled and self._last:
            self.stream.write("\n")
            self.stream.flush()
