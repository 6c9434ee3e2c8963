"""``mimesys bench soak``: wire-level devices at 1 kHz each into a store and a take, for minutes.

Four simulated devices run in a child process (as real ones run outside the
show), each at `rate` frames per second of 7 channels: a 5DT glove on a pty
(``serial://``), a FASTRAK on a pty, a VMC head tracker over UDP (``vmc://``)
and an OSC glove over UDP (``osc://``). This process receives them through the
real adapters into one ChannelStore and records everything with a Recorder,
while a frame loop at `fps` takes a snapshot per frame and hands it to
`consumer` (the show, when it plugs in). Reported (`soak` returns the dict):

- ``samples``: samples received; ``lost_samples``: made - received (each frame
  is 7 samples); per device in ``devices``, with ``unsent_frames`` (a pty line
  full because the host did not read in time: lost before the wire, counted lost);
- ``rss_mb_start`` (after a warm-up), ``rss_mb_end``, ``rss_mb_max`` and a trace
  every ``trace_s`` seconds: memory must stay flat;
- ``max_frame_gap_ms`` (the longest time between two frame starts; the budget is
  two periods), ``frame_gap_p99_ms``, ``fps`` (frames / seconds), the gaps over
  budget (when, how long) and the garbage collector's pauses beside them;
- ``cpu_s``: this process's CPU time over the run; ``take_mb``; errors.
"""

from __future__ import annotations

import gc
import json
import os
import select
import subprocess
import sys
import tempfile
import time
from typing import Callable

KINDS = ("5dt", "fastrak", "vmc", "osc")
CHANNELS_PER_FRAME = 7


def rss_mb() -> float:
    """This process's resident set size in MiB (/proc/self/status VmRSS)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _senders(kinds: list[str], links: dict, ports: dict, rate: float) -> None:
    """Child process: the simulated devices; talks to the parent in JSON lines on stdin/stdout
    ("ready" when streaming; on "stop" it stops sending and answers the sent counts; on "exit"
    it unplugs the ptys)."""
    import json
    import sys

    from .sim.network import UdpPerformer
    from .sim.serial import PtyDevice

    sims = {}
    for k, kind in enumerate(kinds):
        if kind in ("5dt", "fastrak"):
            sims[kind] = PtyDevice(kind, links[kind], rate=rate, seed=k).start()
        else:
            perf = "tracker" if kind == "vmc" else "glove"
            sims[kind] = UdpPerformer(perf, f"{kind}://127.0.0.1:{ports[kind]}", rate=rate, seed=k).start()
    print(json.dumps("ready"), flush=True)
    sys.stdin.readline()  # stop sending, but keep the ports: what is on the line still reaches the host
    for s in sims.values():
        if isinstance(s, PtyDevice):
            with s._lock:
                s.streaming = False
        else:
            s.stop()
    print(json.dumps({kind: [s.sent, getattr(s, "unsent", 0), getattr(s, "partial", 0)]
                      for kind, s in sims.items()}), flush=True)
    sys.stdin.readline()  # the host has closed its ports: unplug
    for s in sims.values():
        if isinstance(s, PtyDevice):
            s.stop()


_CHILD = "import json, sys; from devices.soak import _senders; _senders(*json.loads(sys.argv[1]))"


class _Gaps:
    """Frame gaps in 0.1 ms bins up to 2 s (fixed memory: a list of gaps would itself grow)."""

    BIN = 1e-4

    def __init__(self) -> None:
        self.bins = [0] * 20001
        self.n = 0
        self.max = 0.0

    def add(self, gap: float) -> None:
        self.bins[min(int(gap / self.BIN), len(self.bins) - 1)] += 1
        self.n += 1
        self.max = max(self.max, gap)

    def percentile(self, q: float) -> float:
        want, seen = q * self.n, 0
        for k, c in enumerate(self.bins):
            seen += c
            if seen >= want and c:
                return (k + 1) * self.BIN
        return 0.0


class _GcPauses:
    """The collector's pauses (gc.callbacks): count and longest, per generation."""

    def __init__(self) -> None:
        self.t0 = 0.0
        self.count = [0, 0, 0]
        self.max_ms = [0.0, 0.0, 0.0]

    def __call__(self, phase: str, info: dict) -> None:
        if phase == "start":
            self.t0 = time.perf_counter()
        else:
            g = info["generation"]
            self.count[g] += 1
            self.max_ms[g] = max(self.max_ms[g], (time.perf_counter() - self.t0) * 1e3)


def soak(minutes: float, rate: float = 1000, devices: int = 4, consumer: Callable | None = None,
         fps: float = 60, take: str | None = None, warmup_s: float | None = None,
         trace_s: float = 60.0) -> dict:
    """Run the soak for `minutes`; see the module docstring for the keys of the result.

    devices: how many of KINDS (in that order). consumer: ``consumer(snapshot)`` per frame.
    take: the MCAP file to record (default: a temporary one, removed afterwards).
    warmup_s: seconds before ``rss_mb_start`` is read (default: 5 % of the run, 2..15 s).
    """
    from . import registry
    from .base import ChannelStore, DeviceState
    from .recording import Recorder

    if not 1 <= devices <= len(KINDS):
        raise ValueError(f"devices={devices}: expected 1..{len(KINDS)}")
    seconds = minutes * 60.0
    if seconds <= 0 or rate <= 0 or fps <= 0:
        raise ValueError("minutes, rate and fps must be > 0")
    warmup_s = min(15.0, max(2.0, 0.05 * seconds)) if warmup_s is None else warmup_s
    kinds = list(KINDS[:devices])
    tmp = tempfile.mkdtemp(prefix="mimesys-soak-")
    take_path = take or os.path.join(tmp, "soak.mcap")
    links = {k: os.path.join(tmp, f"tty-{k}") for k in kinds if k in ("5dt", "fastrak")}
    store = ChannelStore()
    urls = {"5dt": f"serial://{links.get('5dt')}?protocol=5dt", "fastrak": f"serial://{links.get('fastrak')}"
            "?protocol=fastrak&stations=1", "vmc": "vmc://127.0.0.1:0", "osc": "osc://127.0.0.1:0"}
    devs = {k: registry.make(urls[k], alias=k, store=store) for k in kinds}
    rec = Recorder(take_path)
    for d in devs.values():
        rec.attach(d)
    ports = {}
    for k in ("vmc", "osc"):
        if k in devs:
            devs[k].open()
            ports[k] = devs[k].address[1]
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")])))
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, json.dumps([kinds, links, ports, rate])],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)

    def ask(line: str | None, timeout: float):
        if line is not None:
            proc.stdin.write(line + "\n")
            proc.stdin.flush()
        ready, _, _ = select.select([proc.stdout], [], [], timeout)
        return json.loads(proc.stdout.readline() or "null") if ready else None

    result: dict = {"benchmark": "soak", "minutes": minutes, "rate": rate, "cpus": os.cpu_count()}
    sent: dict = {}
    try:
        if ask(None, 60) != "ready":
            raise RuntimeError("the simulated devices did not start")
        for k in ("5dt", "fastrak"):
            if k in devs:
                devs[k].open()
        for k, d in devs.items():
            if d.wait_connected(10) is not DeviceState.LIVE:
                raise RuntimeError(f"{k} did not come up: {d.state.value} ({d.last_error})")
        period = 1.0 / fps
        gaps = _Gaps()
        late: list[tuple[float, float]] = []  # (s since start, gap ms) of the first gaps over two periods
        late_count = 0
        pauses = _GcPauses()
        gc.callbacks.append(pauses)
        trace: list[tuple[float, float]] = []
        frames = consumer_errors = 0
        rss_start = None
        start = time.monotonic()
        end = start + seconds
        next_trace = start + warmup_s
        cpu0 = time.process_time()
        prev = None
        next_frame = start
        while True:
            now = time.monotonic()
            if now >= end:
                break
            if prev is not None:
                gaps.add(now - prev)
                if now - prev > 2 * period:
                    late_count += 1
                    if len(late) < 100:
                        late.append((round(now - start, 3), round((now - prev) * 1e3, 1)))
            prev = now
            snap = store.snapshot()
            if consumer is not None:
                try:
                    consumer(snap)
                except Exception:  # the soak measures the loop; a consumer's bug is counted
                    consumer_errors += 1
            frames += 1
            if now >= next_trace:
                rss_now = round(rss_mb(), 1)  # one reading: the start is the trace's first point
                if rss_start is None:
                    rss_start = rss_now
                trace.append((round(now - start, 1), rss_now))
                next_trace += trace_s
            next_frame += period
            if next_frame < now - period:  # fell behind by more than a frame: do not burst to catch up
                next_frame = now
            delay = next_frame - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        elapsed = time.monotonic() - start
        cpu = time.process_time() - cpu0
        gc.callbacks.remove(pauses)
        rss_end = round(rss_mb(), 1)
        sent = ask("stop", 30) or {}
        _settle(devs)
    finally:
        for d in devs.values():
            d.close()
        rec.close()
        try:
            proc.stdin.write("exit\n")
            proc.stdin.close()
        except OSError:
            pass  # the child is gone already
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    per = {}
    for k, d in devs.items():
        n, unsent, partial = sent.get(k, (0, 0, 0))
        expected = (n + unsent) * CHANNELS_PER_FRAME  # unsent: made by the device, never seen by the show
        per[k] = {"url": d.url, "sent_frames": n, "unsent_frames": unsent, "partial_frames": partial,
                  "samples": d.counters.samples,
                  "lost_samples": expected - d.counters.samples, "parse_errors": d.counters.parse_errors,
                  "errors": d.counters.errors, "reconnects": d.counters.reconnects}
    result.update({
        "samples": sum(p["samples"] for p in per.values()),
        "lost_samples": sum(p["lost_samples"] for p in per.values()),
        "rss_mb_start": round(rss_start if rss_start is not None else rss_end, 1),
        "rss_mb_end": round(rss_end, 1),
        "rss_mb_max": round(max([r for _, r in trace] + [rss_end]), 1),
        "rss_mb_trace": trace,
        "max_frame_gap_ms": round(gaps.max * 1e3, 2),
        "frame_gap_p99_ms": round(gaps.percentile(0.99) * 1e3, 2),
        "frame_budget_ms": round(2e3 / fps, 2),
        "over_budget": late, "over_budget_count": late_count,
        "gc_pauses": {"count": pauses.count, "max_ms": [round(m, 2) for m in pauses.max_ms]},
        "frames": frames, "fps": round(frames / elapsed, 2), "target_fps": fps,
        "cpu_s": round(cpu, 1), "elapsed_s": round(elapsed, 1),
        "recorded_samples": sum(rec.counts.values()), "recorder_errors": rec.errors,
        "take_mb": round(os.path.getsize(take_path) / 2**20, 1) if os.path.exists(take_path) else 0.0,
        "consumer_errors": consumer_errors, "devices": per,
    })
    if take is None:
        for name in os.listdir(tmp):
            os.unlink(os.path.join(tmp, name))
        os.rmdir(tmp)
    return result


def _settle(devs: dict, quiet: float = 0.3, limit: float = 10.0) -> None:
    """Wait until no device's sample count grows for `quiet` seconds (the last frames in flight)."""
    def total():
        return sum(d.counters.samples for d in devs.values())

    last, t_last, t0 = total(), time.monotonic(), time.monotonic()
    while time.monotonic() - t_last < quiet and time.monotonic() - t0 < limit:
        time.sleep(0.02)
        now = total()
        if now != last:
            last, t_last = now, time.monotonic()
