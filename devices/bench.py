"""``mimesys bench ingest``: OSC/VMC ingest into the ChannelStore vs python-osc's bare server.

Measures (numbers, never asserted by tests):

- capacity: the receiver is held at its consumer end (our ChannelStore update,
  python-osc's handler) while a sender process fills its socket buffer with
  pre-encoded datagrams; then it is released and timed while it drains them.
  That isolates receiving + parsing + storing from the sender's speed and from
  other load. Best of `repeats` alternating runs. Ours (`osc_msgs_per_s`,
  `vmc_msgs_per_s`) goes end to end into a ChannelStore; the baseline
  (`baseline_msgs_per_s`) is python-osc's `BlockingOSCUDPServer` with a
  `Dispatcher(strict_timing=False)` whose default handler only counts. Both get
  the same 16 MiB receive buffer.
- loss: a burst of `messages` sent with python-osc's own `SimpleUDPClient`
  while the receiver runs freely (`osc_loss`, `baseline_loss`).
- decoders: frames/s, MB/s and µs per sample of each serial protocol.
- `store_us_per_sample`: one ChannelStore.update per 10-sample batch.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import socket
import threading
import time
from typing import Callable

from . import oscwire
from .base import ChannelStore, Sample
from .soak import soak  # noqa: F401  (``mimesys bench soak``; lives in its own module)

RCVBUF = 16 << 20  # the same buffer as our osc:// default, for both receivers


def _send_flat(port: int, datagrams: list[bytes], repeat: int) -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = ("127.0.0.1", port)
    for _ in range(repeat):
        for d in datagrams:
            s.sendto(d, addr)


def _send_pyosc(port: int, n: int) -> None:
    from pythonosc.udp_client import SimpleUDPClient

    c = SimpleUDPClient("127.0.0.1", port)
    for i in range(n):
        c.send_message("/glove/index", float(i % 1000) / 1000.0)


def _run_sender(target, *args) -> None:
    ctx = mp.get_context("spawn")
    p = ctx.Process(target=target, args=args, daemon=True)
    p.start()
    p.join(120)


def _settle(count: Callable[[], int], quiet: float = 0.3, limit: float = 10.0) -> None:
    """Wait until `count()` stops growing for `quiet` seconds."""
    last, t_last, t0 = count(), time.monotonic(), time.monotonic()
    while time.monotonic() - t_last < quiet and time.monotonic() - t0 < limit:
        time.sleep(0.02)
        now = count()
        if now != last:
            last, t_last = now, time.monotonic()


class _Baseline:
    """python-osc's BlockingOSCUDPServer + dispatcher with a counting default handler."""

    def __init__(self, gate: threading.Event | None = None) -> None:
        from pythonosc.dispatcher import Dispatcher
        from pythonosc.osc_server import BlockingOSCUDPServer

        self.n, self.first, self.last = 0, 0, 0
        self.gate = gate
        disp = Dispatcher(strict_timing=False)
        disp.set_default_handler(self._handler)
        self.server = BlockingOSCUDPServer(("127.0.0.1", 0), disp)
        try:
            self.server.socket.setsockopt(socket.SOL_SOCKET, getattr(socket, "SO_RCVBUFFORCE", 33), RCVBUF)
        except OSError:
            self.server.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
        self.port = self.server.server_address[1]
        self.thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.05},
                                       daemon=True)
        self.thread.start()

    def _handler(self, address, *args) -> None:
        if self.gate is not None:
            self.gate.wait()
        t = time.monotonic_ns()
        if not self.n:
            self.first = t
        self.n += 1
        self.last = t

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


def _rate(n: int, first: int, last: int) -> float:
    return (n - 1) / ((last - first) / 1e9) if n > 1 and last > first else 0.0


class _GatedStore(ChannelStore):
    """A ChannelStore whose updates wait for `gate`: holds the receiver while its buffer fills."""

    def __init__(self, gate: threading.Event) -> None:
        super().__init__()
        self.gate = gate
        self.last_ns: int | None = None  # when the latest batch was stored (the samples carry their arrival)

    def update(self, alias, samples):
        self.gate.wait()
        stored = super().update(alias, samples)
        self.last_ns = time.monotonic_ns()
        return stored


def _capacity_ours(url: str, datagrams: list[bytes], repeat: int, per_datagram: int) -> float:
    from . import registry

    gate = threading.Event()
    store = _GatedStore(gate)
    dev = registry.open(url, alias="b", store=store)
    try:
        _run_sender(_send_flat, dev.address[1], datagrams, repeat)
        t0 = time.monotonic_ns()
        gate.set()
        _settle(lambda: dev.counters.samples)
        # the end is when the last batch was stored: a sample's own stamp is its datagram's arrival
        # at the socket, before the gate opened
        return _rate(dev.decoder.frames + 1, t0, store.last_ns or t0) * per_datagram
    finally:
        gate.set()
        dev.close()


def _capacity_baseline(datagrams: list[bytes], repeat: int) -> float:
    gate = threading.Event()
    b = _Baseline(gate)
    try:
        _run_sender(_send_flat, b.port, datagrams, repeat)
        t0 = time.monotonic_ns()
        gate.set()
        _settle(lambda: b.n)
        return _rate(b.n + 1, t0, b.last or t0)
    finally:
        gate.set()
        b.close()


def _ours(url: str, sender, args_fn, per_datagram: int = 1) -> tuple[int, float]:
    from . import registry

    dev = registry.open(url, alias="b")
    try:
        port = dev.address[1]
        _run_sender(sender, port, *args_fn())
        _settle(lambda: dev.counters.samples)
        frames = dev.decoder.frames
        return frames * per_datagram, _rate(frames, dev.first_sample_ns or 0, dev.last_sample_ns or 0) * per_datagram
    finally:
        dev.close()


def _baseline(sender, args_fn) -> tuple[int, float]:
    b = _Baseline()
    try:
        _run_sender(sender, b.port, *args_fn())
        _settle(lambda: b.n)
        return b.n, _rate(b.n, b.first, b.last)
    finally:
        b.close()


def decoder_throughput(frames: int = 5000) -> dict:
    from .decoders import SERIAL
    from .schemes.serial import OPTIONS, decoder_for
    from .sim.performer import Performer
    from .sim.serial import frame

    opts = {k: o.default for k, o in OPTIONS.items()} | {"sensors": 0, "max": 1023}
    out = {}
    for proto in SERIAL:
        perf = Performer("tracker" if proto in ("fastrak", "flock") else "glove", 1)
        data = b"".join(frame(proto, perf.values(k / 100), k) for k in range(frames))
        dec = decoder_for(proto, opts)
        t0 = time.perf_counter()
        n = 0
        for i in range(0, len(data), 4096):
            n += len(dec.feed(data[i:i + 4096], 1))
        dt = time.perf_counter() - t0
        out[proto] = {"frames_per_s": round(dec.frames / dt), "mb_per_s": round(len(data) / dt / 1e6, 2),
                      "us_per_sample": round(dt / max(n, 1) * 1e6, 3)}
    return out


def store_cost(batches: int = 20000) -> float:
    store = ChannelStore()
    batch = [Sample(f"c{k}", 0.5, 1) for k in range(10)]
    t0 = time.perf_counter()
    for _ in range(batches):
        store.update("a", batch)
    return (time.perf_counter() - t0) / (batches * 10) * 1e6


def run(messages: int = 20000, repeats: int = 3) -> dict:
    """All measurements as one dict (see the module docstring for the keys)."""
    osc_dgrams = [oscwire.message("/glove/index", k / 1000.0) for k in range(1000)]
    vmc_dgram = oscwire.bundle([oscwire.message("/VMC/Ext/Blend/Val", f"shape{k}", 0.5) for k in range(10)]
                               + [oscwire.message("/VMC/Ext/Blend/Apply")])
    fill = max(1, min(messages, 30000) // 1000)  # datagrams that fit a 16 MiB buffer
    res: dict = {"messages": messages, "cpus": os.cpu_count()}
    ours, base, vmc = [], [], []
    for _ in range(repeats):  # alternate, keep the best: capacity under whatever else runs here
        ours.append(_capacity_ours("osc://127.0.0.1:0", osc_dgrams, fill, 1))
        base.append(_capacity_baseline(osc_dgrams, fill))
        vmc.append(_capacity_ours("vmc://127.0.0.1:0", [vmc_dgram], fill * 1000 // 11, 11))
    rate, b_rate = max(ours), max(base)
    res["osc_msgs_per_s"] = round(rate)
    res["baseline_msgs_per_s"] = round(b_rate)
    res["ratio"] = round(rate / b_rate, 3) if b_rate else None
    res["osc_runs"] = [round(r) for r in ours]
    res["baseline_runs"] = [round(r) for r in base]
    res["osc_us_per_msg"] = round(1e6 / rate, 2) if rate else None
    n, _ = _ours("osc://127.0.0.1:0", _send_pyosc, lambda: (messages,))
    res["osc_loss"] = round(1 - n / messages, 5)
    b_n, _ = _baseline(_send_pyosc, lambda: (messages,))
    res["baseline_loss"] = round(1 - b_n / messages, 5)
    res["vmc_msgs_per_s"] = round(max(vmc))
    res["store_us_per_sample"] = round(store_cost(), 3)
    res["decoders"] = decoder_throughput()
    return res
