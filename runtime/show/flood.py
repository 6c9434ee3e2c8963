"""``mimesys bench flood``: a show's frame rate and memory before, during and after a flood of channel names.

Any sender on the network can invent channel names: OSC addresses, VMC blend-shape
names. This runs a real `Show` on the Frog (its default mapping, the face over
``vmc://``, an extra ``osc://`` input; a performer sends 52 ARKit shapes over VMC
and a glove over OSC at 60 Hz throughout) and, from a separate process over real
UDP, sends `names` distinct OSC addresses and then `names` distinct VMC
blend-shape names, once each (bundles of 100, a VMC ``Apply`` per bundle), then
silence. For each side it reports the frames per second and the median work per
frame (snapshot to hand-off, wall clock) and the show thread's CPU time per frame (``cpu_ms_p50``:
what a frame costs, whatever else the machine runs) in three windows: ``before`` the flood, ``during``
it, and ``after`` it (from half a second after the last flood sample arrived),
and the show process's RSS before and after (MiB), each side in a fresh process; per window also
each thread's CPU seconds (``cpu_s_by_thread``) and the machine's load (``machine_load``), which
tell a frame that costs more from a machine that is busier.

The show runs at `fps` (default 1000: frames back to back, so its frame rate is
what a frame costs). Sides, side by side in one run:

* ``store``: the show as it is (a device keeps at most 4096 distinct names,
  ``?max_channels=``);
* ``unbounded``: the same with ``?max_channels=1000000`` on both inputs, so all
  400k names are held: what the snapshot costs with every name held;
* ``copy``: the alternative, the store before it kept a view (every snapshot a
  dict copy of every channel it ever saw, and the frame's two scans of every
  name for director mutes), with no limit.

``snapshot_us``: one snapshot's cost in µs (median) with N channels held and 50
written per frame, for the store and for a dict copy of every channel (the
alternative). Numbers only; tests never assert times.
"""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import socket
import statistics
import threading
import time

from devices import oscwire
from devices.base import ChannelStore, Entry
from devices.soak import rss_mb

BUNDLE = 100
SIDES = ("store", "unbounded", "copy")


class CopyingStore(ChannelStore):
    """The alternative: a store whose every snapshot is a dict copy of every channel it ever saw."""

    def __init__(self, *args, **kw) -> None:
        super().__init__(*args, **kw)
        self._every: dict[str, Entry] = {}

    def update(self, alias, samples):
        stored = super().update(alias, samples)
        with self._lock:
            every, seq = self._every, self._seq - len(stored)
            for s in stored:
                seq += 1
                every[f"{alias}.{s.channel}"] = Entry(s.value, s.host_ns, seq)
        return stored

    def snapshot(self):
        import dataclasses

        snap = super().snapshot()
        with self._lock:
            return dataclasses.replace(snap, values=dict(self._every))


def scan_mutes(snap, w, t) -> None:
    """The frame's old scans of every name for ``control.mute.`` (the pipeline's and the show's)."""
    for _ in range(2):
        for name, e in snap.values.items():
            if name.startswith("control.mute.") and isinstance(e.value, (int, float)) and e.value > 0:
                pass


# -- the sender (a process of its own) -----------------------------------------------------------

def _flood_datagrams(kind: str, names: int) -> list[bytes]:
    out = []
    for start in range(0, names, BUNDLE):
        ids = range(start, min(names, start + BUNDLE))
        if kind == "osc":
            msgs = [oscwire.message(f"/flood/n{i:06d}", 0.5) for i in ids]
        else:
            msgs = [oscwire.message("/VMC/Ext/Blend/Val", f"Flood{i:06d}", 0.5) for i in ids]
            msgs.append(oscwire.message("/VMC/Ext/Blend/Apply"))
        out.append(oscwire.bundle(msgs))
    return out


def _sender(conn, names: int) -> None:
    """Child process: the 60 Hz performer while the show runs, the floods on cue."""
    from devices.sim.network import UdpPerformer

    floods = {k: _flood_datagrams(k, names) for k in ("osc", "vmc")}
    conn.send("ready")
    while True:
        msg = conn.recv()
        if msg == "exit":
            return
        ports = msg
        sims = [UdpPerformer("face", f"vmc://127.0.0.1:{ports['vmc']}", rate=60.0, seed=2).start(),
                UdpPerformer("glove", f"osc://127.0.0.1:{ports['osc']}", rate=60.0, seed=1, alias="glove").start()]
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        while True:
            cue = conn.recv()
            if cue == "done":
                break
            for d in floods[cue]:
                s.sendto(d, ("127.0.0.1", ports[cue]))
                time.sleep(0)  # let the performer's thread in
            conn.send(("sent", cue))
        for sim in sims:
            sim.stop()
        s.close()
        conn.send("stopped")


# -- the show (a process per side) ---------------------------------------------------------------

def _threads_cpu() -> dict:
    """{thread name: CPU seconds so far} of this process's threads (Linux /proc; elsewhere {})."""
    names = {t.native_id: t.name for t in threading.enumerate()}
    out = {}
    try:
        tick = os.sysconf("SC_CLK_TCK")
        for tid in os.listdir("/proc/self/task"):
            with open(f"/proc/self/task/{tid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            out[names.get(int(tid), "other")] = out.get(names.get(int(tid), "other"), 0.0) + \
                (int(fields[11]) + int(fields[12])) / tick
    except OSError:
        return {}
    return out


def _mark(marks: dict, key: str) -> None:
    """The time, each thread's CPU seconds and the machine's load at the start of a window."""
    marks[key], marks[f"{key}_cpu"], marks[f"{key}_load"] = \
        time.monotonic_ns(), _threads_cpu(), round(os.getloadavg()[0], 2)


def _cpu_by_thread(a: dict, b: dict) -> dict:
    return {k: round(v - a.get(k, 0.0), 2) for k, v in sorted(b.items()) if v - a.get(k, 0.0) >= 0.05}


def _rx_queued(ports) -> int | None:
    """Bytes waiting in the receive queues of this host's UDP sockets on `ports` (Linux /proc/net/udp;
    None elsewhere): what a device has not read yet."""
    total, seen = 0, False
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            with open(table) as f:
                rows = f.read().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            cols = row.split()
            if int(cols[1].rsplit(":", 1)[1], 16) in ports:
                total += int(cols[4].split(":")[1], 16)
                seen = True
    return total if seen else None


def _settle(devices, quiet: float = 0.4, limit: float = 120.0) -> None:
    """Wait until the flood is read: nothing (but a few performer datagrams) left in the devices' socket
    queues and their sample counts growing no faster than the performer's 60 Hz, for `quiet` s. (Counts
    alone are not enough: a device thread starved of the interpreter reads a backlog slowly.)"""
    ports = {d.address[1] for d in devices}

    def count():
        return sum(d.counters.samples for d in devices)

    t0 = time.monotonic()
    last, t_last = count(), time.monotonic()
    while time.monotonic() - t0 < limit:
        time.sleep(0.1)
        now, queued = count(), _rx_queued(ports)
        if now - last > 2000 or (queued or 0) > 16_384:  # the flood is still coming in, or not read yet
            last, t_last = now, time.monotonic()
        elif time.monotonic() - t_last >= quiet:
            return
        else:
            last = now


def _window(frames: list, t0: int, t1: int) -> dict:
    inside = [(s, o) for s, o, _ in frames if t0 <= s < t1]
    work = [(o - s) / 1e6 for s, o in inside]
    cpu = [(b[2] - a[2]) / 1e6 for a, b in zip(frames, frames[1:]) if t0 <= a[0] and b[0] < t1]
    secs = (t1 - t0) / 1e9
    return {"fps": round(len(inside) / secs, 1) if secs > 0 else None, "frames": len(inside),
            "seconds": round(secs, 2), "frame_ms_p50": round(statistics.median(work), 3) if work else None,
            "cpu_ms_p50": round(statistics.median(cpu), 3) if cpu else None}


def _show_side(conn, side: str, fps: float, before_s: float, after_s: float, output: str | None,
               size: tuple) -> None:
    """Child process: one show, measured around the flood the parent sends."""
    from ..rig import load_rig
    from .loop import Show
    from .mapping import load_mapping

    rig = load_rig("frog")
    names = rig.library.names
    mapping = load_mapping(rig.file("mapping"), names, clamps=[m.clamp for m in rig.library])
    opt = "?max_channels=1000000" if side in ("unbounded", "copy") else ""
    inputs = {**mapping.devices, "face": f"vmc://127.0.0.1:0{opt}", "cue": f"osc://127.0.0.1:0{opt}"}
    show = Show(rig.mesh, rig.library, mapping, inputs=inputs, outputs=[output] if output else [], fps=fps,
                size=size, live_line=False)
    if side == "copy":
        show.store = CopyingStore(stamp=True)
        show.layers.append(scan_mutes)
    frames: list = []
    # the show thread's CPU time at each frame's end: what a frame costs whatever else the machine runs
    show.on_frame.append(lambda f: frames.append((f.start_ns, f.output_ns, time.thread_time_ns())))
    show.start()
    marks: dict = {}
    udp = [d for d in show.devices if d.alias in ("face", "cue")]

    def control() -> None:
        try:
            conn.send({"vmc": show.devices[[d.alias for d in show.devices].index("face")].address[1],
                       "osc": show.devices[[d.alias for d in show.devices].index("cue")].address[1]})
            time.sleep(1.5)  # warm-up: the performer's names arrive, the kernels run
            gc.collect()
            marks["rss_before"] = rss_mb()
            _mark(marks, "before")
            time.sleep(before_s)
            _mark(marks, "flood")
            for kind in ("osc", "vmc"):
                conn.send(kind)
                conn.recv()
                _settle(udp)
            _mark(marks, "flooded")
            time.sleep(0.5)
            gc.collect()
            _mark(marks, "after")
            time.sleep(after_s)
            _mark(marks, "end")
            gc.collect()
            marks["rss_after"] = rss_mb()
        finally:
            show.stop()

    th = threading.Thread(target=control, daemon=True, name="bench-control")
    th.start()
    try:
        show.run()
    finally:
        th.join(5)
        st = show.close()
    res = {"before": _window(frames, marks["before"], marks["flood"]),
           "during": _window(frames, marks["flood"], marks["flooded"]),
           "after": _window(frames, marks["after"], marks["end"]),
           "cpu_s_by_thread": {w: _cpu_by_thread(marks[f"{a}_cpu"], marks[f"{b}_cpu"]) for w, a, b in (
               ("before", "before", "flood"), ("during", "flood", "flooded"), ("after", "after", "end"))},
           "machine_load": {k: marks[f"{k}_load"] for k in ("before", "flood", "after", "end")},
           "rss_mb_before": round(marks["rss_before"], 1), "rss_mb_after": round(marks["rss_after"], 1),
           "rss_mb_growth": round(marks["rss_after"] - marks["rss_before"], 1),
           "channels_held": len(show.store.channels()),
           "devices": {a: {k: v for k, v in st.devices[a].items() if k in ("samples", "channels", "channels_refused")}
                       for a in ("face", "cue")}}
    b, a = res["before"]["fps"], res["after"]["fps"]
    res["after_vs_before"] = round(a / b, 3) if a and b else None
    b, a = res["before"]["cpu_ms_p50"], res["after"]["cpu_ms_p50"]
    res["cpu_after_vs_before"] = round(a / b, 3) if a and b else None
    conn.send(res)


def snapshot_cost(sizes=(100, 1000, 10_000, 100_000, 200_000), changed: int = 50, frames: int = 200) -> dict:
    """{N: {"store_us", "copy_us"}}: one snapshot's median cost with N channels held, `changed` written per frame."""
    from devices.base import Sample

    out = {}
    for n in sizes:
        row = {}
        for kind, cls in (("store", ChannelStore), ("copy", CopyingStore)):
            store = cls(stamp=True)
            for k in range(0, n, 1000):
                store.update("d", [Sample(f"c{i}", 0.5) for i in range(k, min(n, k + 1000))])
            store.snapshot()
            times = []
            for f in range(frames):
                store.update("d", [Sample(f"c{(f * changed + i) % n}", 0.25) for i in range(changed)])
                t0 = time.perf_counter_ns()
                store.snapshot()
                times.append((time.perf_counter_ns() - t0) / 1e3)
            row[f"{kind}_us"] = round(statistics.median(times), 1)
        row["ratio"] = round(row["copy_us"] / row["store_us"], 2) if row["store_us"] else None
        out[str(n)] = row
    return out


def flood(names: int = 200_000, fps: float = 1000.0, before_s: float = 4.0, after_s: float = 4.0,
          sides=SIDES, repeats: int = 1, output: str | None = None, size=(320, 180)) -> dict:
    """The whole benchmark as one dict (see the module docstring)."""
    from ..rig import load_rig

    load_rig("frog")  # a first use builds it here, not inside a show's start-up time limit
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    sender = ctx.Process(target=_sender, args=(child, names), daemon=True)
    sender.start()
    if not parent.poll(120):
        raise RuntimeError("the flood sender did not start")
    parent.recv()
    runs: dict = {s: [] for s in sides}
    try:
        for _ in range(repeats):
            for side in sides:
                p_show, c_show = ctx.Pipe()
                proc = ctx.Process(target=_show_side, args=(c_show, side, fps, before_s, after_s, output, size),
                                   daemon=True)
                proc.start()
                if not p_show.poll(120):
                    raise RuntimeError(f"the {side} show did not start")
                parent.send(p_show.recv())  # its ports: the performer starts
                while True:
                    if not p_show.poll(300):
                        raise RuntimeError(f"the {side} show stopped answering")
                    msg = p_show.recv()
                    if isinstance(msg, dict):
                        runs[side].append(msg)
                        break
                    parent.send(msg)  # a flood cue
                    p_show.send(parent.recv())
                parent.send("done")
                parent.recv()
                proc.join(30)
    finally:
        try:
            parent.send("exit")
        except OSError:
            pass
        sender.join(10)
        if sender.is_alive():
            sender.terminate()
    res = {"benchmark": "flood of distinct channel names (a show on the Frog)", "names_each": names,
           "fps_target": fps, "output": output or "none (weights only)", "repeats": repeats,
           "load_1min": round(os.getloadavg()[0], 2), "sides": {}}
    for side, rs in runs.items():
        pick = sorted(rs, key=lambda r: r["after_vs_before"] or 0)[len(rs) // 2]  # the median run
        res["sides"][side] = pick if len(rs) == 1 else {**pick, "runs_after_vs_before": [r["after_vs_before"]
                                                                                         for r in rs]}
    res["snapshot_us"] = snapshot_cost()
    return res
