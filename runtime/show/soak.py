"""``mimesys bench soak``: a whole show under load for minutes — memory flat, no frame gap over two periods.

Four wire-level simulated devices run in a child process, each at `rate`
frames per second of 7 channels: a 5DT glove and a FASTRAK on ptys, a VMC
head tracker and an OSC glove over UDP. A real `Show` on the Frog receives
them through the real adapters, maps (a mapping over all four), blends,
renders to ``null://`` and records everything into a take, for `minutes`.
Reported: ``samples``, ``lost_samples`` (sent − received), ``rss_mb_start``
(after a warm-up), ``rss_mb_end``, ``rss_mb_max``, an RSS trace,
``max_frame_gap_ms`` (between frame starts; the budget is two periods),
``fps``, ``dropped`` and the take's size.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import tempfile
import threading
import time

from devices.soak import CHANNELS_PER_FRAME, _settle, rss_mb

KINDS = ("5dt", "fastrak", "vmc", "osc")


def _senders(links: dict, rate: float, conn) -> None:
    """Child process: ptys first (the show opens them), UDP senders once the show listens (to the ports
    it bound, sent with "go"); stop on cue."""
    from devices.sim.network import UdpPerformer
    from devices.sim.serial import PtyDevice

    sims = {k: PtyDevice(k, links[k], rate=rate, seed=i).start() for i, k in enumerate(("5dt", "fastrak"))}
    conn.send("ready")
    _, ports = conn.recv()  # go: the show is listening on these ports
    for i, k in enumerate(("vmc", "osc")):
        sims[k] = UdpPerformer("tracker" if k == "vmc" else "glove", f"{k}://127.0.0.1:{ports[k]}", rate=rate,
                               seed=2 + i).start()
    conn.recv()  # stop sending
    for k, s in sims.items():
        if isinstance(s, PtyDevice):
            with s._lock:
                s.streaming = False
        else:
            s.stop()
    conn.send({k: s.sent for k, s in sims.items()})
    conn.recv()  # the show has closed its ports
    for s in sims.values():
        if isinstance(s, PtyDevice):
            s.stop()


MAPPING = """
[devices]
glove  = "serial://{glove}?protocol=5dt"
body   = "serial://{body}?protocol=fastrak&stations=1"
head   = "vmc://127.0.0.1:{vmc}"
glove2 = "osc://127.0.0.1:{osc}"

[[motion]]
name = "{m0}"
input = "max(glove.thumb, glove2.glove.thumb)"
filter = "one_euro:min_cutoff=1.0,beta=0.05"

[[motion]]
name = "{m1}"
input = "glove.index"

[[motion]]
name = "{m2}"
input = "body.s1.yaw"
range = [0, 40]

[[motion]]
name = "{m3}"
input = "head.Head.yaw"
range = [0, 40]
"""


def soak(minutes: float, rate: float = 1000, fps: float = 60, size=(640, 360), supersample: float | None = None,
         take: str | None = None, warmup_s: float | None = None, trace_s: float = 60.0) -> dict:
    from ..rig import load_rig
    from .loop import Show
    from .mapping import parse_mapping

    seconds = minutes * 60.0
    if seconds <= 0 or rate <= 0 or fps <= 0:
        raise ValueError("minutes, rate and fps must be > 0")
    warmup_s = min(15.0, max(2.0, 0.05 * seconds)) if warmup_s is None else warmup_s
    rig = load_rig("frog")
    names = rig.library.names
    tmp = tempfile.mkdtemp(prefix="mimesys-soak-")
    links = {"5dt": os.path.join(tmp, "tty-glove"), "fastrak": os.path.join(tmp, "tty-body")}
    take_path = take or os.path.join(tmp, "soak.mcap")
    # port 0: the show's UDP devices bind ports the OS picks, and the senders are told which (a port
    # chosen here and closed again could be taken by another program before the show binds it)
    text = MAPPING.format(glove=links["5dt"], body=links["fastrak"], vmc=0, osc=0,
                          m0=names[0], m1=names[1], m2=names[2], m3=names[3])
    mapping = parse_mapping(text, names, source="<soak>", clamps=[m.clamp for m in rig.library])
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_senders, args=(links, rate, child), daemon=True)
    proc.start()
    show = None
    trace: list[tuple[float, float]] = []
    try:
        if not parent.poll(60):
            raise RuntimeError("the simulated devices did not start")
        parent.recv()
        show = Show(rig.mesh, rig.library, mapping, inputs=mapping.devices, outputs=["null://"], fps=fps, size=size,
                    supersample=supersample, record=take_path, live_line=False)
        show.start()
        bound = {d.alias: d.address for d in show.devices if d.alias in ("head", "glove2")}
        if None in bound.values():
            raise RuntimeError(f"the show's UDP inputs did not bind: {bound}")
        parent.send(("go", {"vmc": bound["head"][1], "osc": bound["glove2"][1]}))
        marks = {"rss_start": None}
        t_start = time.monotonic()

        def tracer() -> None:  # memory over time, off the render thread
            next_t = t_start + warmup_s
            while not stop.wait(max(0.0, next_t - time.monotonic())):
                now = round(rss_mb(), 1)  # one reading: the start is the first point of the trace
                if marks["rss_start"] is None:
                    marks["rss_start"] = now
                trace.append((round(time.monotonic() - t_start, 1), now))
                next_t += trace_s

        stop = threading.Event()
        th = threading.Thread(target=tracer, daemon=True)
        th.start()
        stats = show.run(seconds)
        stop.set()
        th.join()
        rss_end = round(rss_mb(), 1)
        parent.send("stop")
        sent = parent.recv() if parent.poll(30) else {}
        _settle({d.alias: d for d in show.devices})  # what is still on the line reaches the show's devices
        counters = {d.alias: d.counters for d in show.devices}
    finally:
        if show is not None:
            stats = show.close()
        try:
            parent.send("exit")
        except OSError:
            pass
        proc.join(10)
        if proc.is_alive():
            proc.terminate()
    alias = {"5dt": "glove", "fastrak": "body", "vmc": "head", "osc": "glove2"}
    per = {}
    for k, a in alias.items():
        c = counters[a]
        per[a] = {"sent_frames": sent.get(k, 0), "samples": c.samples,
                  "lost_samples": sent.get(k, 0) * CHANNELS_PER_FRAME - c.samples,
                  "parse_errors": c.parse_errors, "errors": c.errors}
    js = stats.to_json()
    return {
        "benchmark": "soak (a show on the Frog)", "minutes": minutes, "rate": rate, "size": f"{size[0]}x{size[1]}",
        "samples": sum(p["samples"] for p in per.values()),
        "lost_samples": sum(p["lost_samples"] for p in per.values()),
        "rss_mb_start": marks["rss_start"] if marks["rss_start"] is not None else round(rss_end, 1),
        "rss_mb_end": round(rss_end, 1),
        "rss_mb_max": round(max([r for _, r in trace] + [rss_end]), 1),
        "rss_mb_trace": trace,
        "max_frame_gap_ms": js["max_frame_gap_ms"], "frame_budget_ms": round(2e3 / fps, 2),
        "fps": js["fps"], "fps_target": fps, "frames": js["frames"], "dropped": js["dropped"],
        "frame_ms": js["frame_ms"], "nonfinite_inputs": js["nonfinite_inputs"],
        "take_mb": round(os.path.getsize(take_path) / 2**20, 1) if os.path.exists(take_path) else 0.0,
        "devices": per,
    }
