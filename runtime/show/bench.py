"""``mimesys bench latency``: how long a sample takes from the wire to a frame handed to the outputs.

A sender thread sends OSC messages ``/probe i ID`` over real UDP to a running
show on the Frog, at random phases against the frame clock (gaps drawn from
1.2–2.5 frame periods, so a frame never holds two probes), and notes the
monotonic time just before each ``sendto``. The show maps ``probe.probe`` onto
a motion; each frame callback sees which probe its snapshot holds. Reported:

* ``input_to_weights_ms``: send → weights of the frame that first held it;
* ``input_to_output_ms``: send → that frame handed to the outputs (rendered,
  read back and queued to ``null://``); its ``ndi``: send → that frame received
  from the show's ``ndi://`` output (compressed by the NDI SDK, sent over
  loopback, decoded to RGBA) by the bench's own NDI receiver
  (:mod:`runtime.show.ndi_probe`); ``ndi`` (top level) says how many frames and
  probes that measured, or why not (``--no-ndi``, no NDI library);
* ``late_samples``: probes that entered the store before some frame's start
  but first appear in a later frame (0 unless the loop samples its inputs
  somewhere other than the frame start, or queues frames);
* ``unseen_samples``: probes no frame ever held (lost on the wire);
* ``show_input_to_frame_ms``, ``show_input_to_output_ms``: what the show itself
  reports (`--stats`, the monitor), from each datagram's receive stamp to the
  frame's start and to its hand-off to the outputs: close to the first two
  (less the moments from ``sendto`` to the socket and from the frame's start
  to its weights);
* ``mapping_us``: the mapping's cost per frame for 80 and 500 motions;
* ``floor``: after the show's frames, on its context, the show's renderer (its size and
  anti-aliasing) beside the floor of the same work (`runtime.render.floor.frame_vs_floor`:
  the same triangles drawn bare at the same size, read back), alternately: ``render_ms``,
  ``floor_ms``, ``ratio_to_floor``, and the page faults a frame of each; top level,
  ``floor_ms`` and ``ratio_to_floor`` (the show's own ``frame_ms`` p50 over that floor; its
  frame_ms leaves out the read-back, which the pump finishes before the next wait).
"""

from __future__ import annotations

import random
import socket
import threading
import time


from devices import oscwire

from .stats import percentiles
from .voice_bench import voice_report


NDI_URL = "ndi://mimesys-bench-latency"


def _ndi_binding() -> tuple[str | None, object | None]:
    """(None, the NDI binding), or (why not, None)."""
    from ..outputs.ndi import NdiUnavailable, load_binding
    from .ndi_probe import use_loopback_config

    use_loopback_config()
    try:
        return None, load_binding()
    except NdiUnavailable as exc:
        return f"not measured: {exc}", None


def latency(seconds: float = 10.0, fps: float = 60.0, size=(1280, 720), blend: str | None = None,
            seed: int = 1, rig_name: str = "frog", supersample: float | None = None, ndi: bool = True,
            lod="auto") -> dict:
    from ..rig import load_rig
    from .loop import Show
    from .mapping import bench_mapping, parse_mapping

    rig = load_rig(rig_name)
    names = rig.library.names
    # port 0: the show's probe device binds a port the OS picks; the sender asks it which (a port picked
    # here and closed again could be taken by another program before the show binds it)
    text = ('[devices]\nprobe = "osc://127.0.0.1:0"\n\n'
            f'[[motion]]\nname = "{names[0]}"\ninput = "probe.probe / 1e6"\n')
    mapping = parse_mapping(text, names, source="<bench latency>", clamps=[m.clamp for m in rig.library])
    ndi_note, ndi_sdk = _ndi_binding() if ndi else ("off (--no-ndi)", None)
    outputs = ["null://"] + ([NDI_URL] if ndi_sdk else [])
    show = Show(rig.mesh, rig.library, mapping, inputs=mapping.devices, outputs=outputs, fps=fps, size=size,
                blend=blend, live_line=False, supersample=supersample, lod=lod)
    ndi_rx = None
    sent: dict[int, int] = {}
    seen: dict[int, tuple] = {}  # id -> (frame number, slot, start, weights, output, arrival stamp)
    starts: list[int] = []

    def on_frame(f) -> None:
        starts.append(f.start_ns)
        e = f.snapshot.values.get("probe.probe")
        if e is not None:
            pid = int(e.value)
            if pid not in seen:
                seen[pid] = (len(starts) - 1, f.index, f.start_ns, f.weights_ns, f.output_ns, e.host_ns)

    show.on_frame.append(on_frame)
    stop = threading.Event()
    period = 1.0 / fps

    def sender() -> None:
        rng = random.Random(seed)
        port = show.devices[0].address[1]  # bound once the show has started (it waits for the bind)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        pid = 0
        stop.wait(0.5)  # let the show settle
        deadline = time.monotonic() + 15
        while ndi_rx is not None and not stop.is_set() and time.monotonic() < deadline:
            if ndi_rx.connected.wait(0.05):  # and the NDI receiver connect (discovery: up to a few seconds)
                break
        while not stop.is_set():
            pid += 1
            data = oscwire.message("/probe", pid)
            sent[pid] = time.monotonic_ns()
            sock.sendto(data, ("127.0.0.1", port))
            stop.wait(rng.uniform(1.2, 2.5) * period)
        sock.close()

    thread = threading.Thread(target=sender, name="latency-sender", daemon=True)
    show.start()
    try:
        if ndi_sdk:
            from .ndi_probe import NdiArrivals

            sender_out = next(o for o in show.frame_outputs if o.url == NDI_URL)
            ndi_rx = NdiArrivals(ndi_sdk, sender_out.source_name)
        thread.start()
        show.run(seconds)
        stop.set()
        floor = _floor(show)
    finally:
        stop.set()
        thread.join(2)
        stats = show.close()
        if ndi_rx is not None:
            ndi_rx.close()
    to_weights, to_output, to_ndi, late = [], [], [], 0
    arrivals = ndi_rx.arrivals if ndi_rx is not None else {}
    for pid, (j, slot, start, w_ns, out_ns, arrival) in seen.items():
        to_weights.append((w_ns - sent[pid]) / 1e6)
        to_output.append((out_ns - sent[pid]) / 1e6)
        if slot in arrivals:  # the NDI output tags each frame with its slot (<mimesys frame="K"/>)
            to_ndi.append((arrivals[slot] - sent[pid]) / 1e6)
        if j > 0 and starts[j - 1] >= arrival:
            late += 1
    if ndi_rx is not None:
        ndi_note = {"url": NDI_URL, "frames_received": len(arrivals), "frames": len(starts),
                    "samples": len(to_ndi)}
    js = stats.to_json()
    return {
        "rig": rig_name,
        "vertices": rig.mesh.n_vertices,
        "motions": len(names),
        "size": f"{size[0]}x{size[1]}",
        "lod": {"level": show.lod_level, "why": show.lod_reason, "triangles": show.drawn_mesh.n_faces},
        "blend": show.backend_description,
        "fps_target": fps,
        "fps": js["fps"],
        "frames": js["frames"],
        "dropped": js["dropped"],
        "frame_ms": js["frame_ms"],
        "samples": len(sent),
        "input_to_weights_ms": percentiles(to_weights),
        "input_to_output_ms": {**percentiles(to_output), "ndi": percentiles(to_ndi)},
        "ndi": ndi_note,
        "show_input_to_frame_ms": js["input_to_frame_ms"],
        "show_input_to_output_ms": js["input_to_output_ms"],
        "late_samples": late,
        "unseen_samples": len(sent) - len(seen),
        "period_ms": round(1000 / fps, 3),
        "target_input_to_output_p99_ms": round(1000 / fps + (js["frame_ms"]["p99"] or 0), 3),
        "mapping_us": {"motions_80": round(bench_mapping(80), 2), "motions_500": round(bench_mapping(500), 2)},
        "aa": floor["aa"],
        "floor": floor,
        "floor_ms": floor["floor_ms"],
        "ratio_to_floor": round(js["frame_ms"]["p50"] / floor["floor_ms"], 3) if js["frame_ms"]["p50"] else None,
        **voice_report(rig, fps, blend),  # audio_to_weights_ms, audio_analysis (runtime/show/voice_bench.py)
    }


def _floor(show) -> dict:
    """The show's renderer beside its floor, on the show's context (still open), after its frames."""
    from ..render.floor import frame_vs_floor

    return frame_vs_floor(show.renderer, show.blender.vertex_buffer, reps=20)  # the triangles it draws
