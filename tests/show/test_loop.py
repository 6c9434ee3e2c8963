"""The show loop: frames sample the store at their start, late frames are dropped, bad inputs and lost
devices never stop it. Devices are real (in-process loop:// and a 5DT glove on a pty)."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from tests.helpers import random_library, sphere

from runtime.show.loop import Show
from runtime.show.mapping import parse_mapping


def _rig(n=3):
    mesh = sphere(2, colors=False)
    return mesh, random_library(mesh, n_motions=n, seed=1, normals=False)


def _show(text, n=3, **kw):
    mesh, lib = _rig(n)
    mapping = parse_mapping(text, lib.names)
    kw.setdefault("outputs", [])
    return Show(mesh, lib, mapping, inputs=mapping.devices, live_line=False, **kw)


def test_late_frame_is_dropped_and_counted_never_queued():
    """Catches: a loop that renders missed slots back to back after a stall (queued frames: latency
    grows and the show runs behind the performer), or one that drops frames without counting them."""
    show = _show('[[motion]]\nname = "m0"\ninput = "0.5"\n', fps=20)
    slow_at = 4

    def stall(snap, w, t):
        if stall.n == slow_at:
            time.sleep(4.5 / 20)  # four and a half periods
        stall.n += 1

    stall.n = 0
    show.layers.append(stall)
    indices = []
    show.on_frame.append(lambda f: indices.append(f.index))
    stats = show.start().run(1.5)
    show.close()
    jumps = np.diff(indices)
    assert jumps.max() >= 4, indices          # the slots that passed during the stall were skipped
    assert (jumps >= 1).all()
    assert stats.dropped == int((jumps - 1).sum()) >= 3
    assert stats.frames + stats.dropped == 30  # 1.5 s at 20 fps: every slot is a frame or a counted drop


def test_a_sample_stored_before_a_frame_starts_is_in_that_frame():
    """Catches: a loop that maps a snapshot taken earlier than the frame's start (e.g. before it slept
    until the deadline), so samples that arrived in between wait a whole frame."""
    from devices.schemes.loop import _loops

    show = _show('[devices]\nsrc = "loop://latency-probe?protocol=samples"\n'
                 '[[motion]]\nname = "m0"\ninput = "src.x / 1e6"\nrelease = 0\n', fps=30)
    stored = []  # (stamp, value) as the store stamped them
    frames = []
    show.on_frame.append(lambda f: frames.append((f.start_ns, float(f.weights[0]))))
    show.start()
    dev = _loops["latency-probe"]
    dev.subscribe(lambda alias, samples: stored.extend((s.host_ns, s.value) for s in samples))
    stop = threading.Event()

    def pusher():
        k = 0
        while not stop.is_set():
            k += 1
            dev.push("x", float(k))
            time.sleep(0.0007)

    th = threading.Thread(target=pusher, daemon=True)
    th.start()
    try:
        show.run(1.0)
    finally:
        stop.set()
        th.join()
        show.close()
    stamps = np.array([s for s, _ in stored])
    values = np.array([v for _, v in stored])
    checked = 0
    for start, w in frames:
        i = np.searchsorted(stamps, start, side="right") - 1  # the last sample stored at or before the start
        if i < 0:
            continue
        assert w == pytest.approx(values[i] / 1e6, abs=1e-12), (start, w, values[i])
        checked += 1
    assert checked > 20


def test_nonfinite_inputs_are_counted_and_never_reach_a_weight():
    """Catches: NaN or inf from a device (the loop:// samples path has no decoder to drop them) reaching
    the blender or the network output, where one NaN blows the mesh up."""
    from devices.schemes.loop import _loops

    show = _show('[devices]\nsrc = "loop://nonfinite?protocol=samples"\n'
                 '[[motion]]\nname = "m0"\ninput = "src.x"\n'
                 '[[motion]]\nname = "m1"\ninput = "src.y * 2"\n', fps=30)
    seen = []
    script = {2: 0.25, 6: math.nan, 10: math.inf, 14: -math.inf}  # frame -> value pushed after it

    def on_frame(f):
        seen.append(f.weights.copy())
        if len(seen) in script:
            dev.push("x", script[len(seen)])
            dev.push("y", script[len(seen)])

    show.on_frame.append(on_frame)
    show.start()
    dev = _loops["nonfinite"]
    stats = show.run(0.7)
    show.close()
    w = np.array(seen)
    assert np.isfinite(w).all()
    assert stats.nonfinite_inputs >= 3
    assert w[-1][0] == pytest.approx(0.25) and w[-1][1] == pytest.approx(0.5)  # the last good value holds


@pytest.mark.devices
def test_glove_unplugged_mid_show_releases_its_motion_and_picks_up_on_replug(tmp_path):
    """Catches: a show that blocks on a lost serial device (frames stop), motions frozen at their last
    value while the glove is gone, or a glove that never drives the character again after replugging."""
    from devices.sim.serial import PtyDevice

    link = str(tmp_path / "glove")
    sim = PtyDevice("5dt", link, rate=100, seed=4).start()
    show = _show(f'[devices]\nglove = "serial://{link}?protocol=5dt&stale=0.3&retry_max=0.2"\n'
                 '[[motion]]\nname = "m0"\ninput = "0.2 + 0.6 * glove.thumb"\nrelease = 0.3\n', fps=30)
    log = []  # (t, weight, glove state)
    show.on_frame.append(lambda f: log.append((f.start_ns / 1e9, float(f.weights[0]), show.devices[0].state.value)))
    phases = {}

    def script():
        time.sleep(1.5)
        phases["unplug"] = time.monotonic()
        sim.unplug()
        time.sleep(1.5)
        phases["plug"] = time.monotonic()
        sim.plug()

    th = threading.Thread(target=script, daemon=True)
    try:
        show.start()
        th.start()
        show.run(5.0)
    finally:
        th.join()
        show.close()
        sim.stop()
    t = np.array([r[0] for r in log])
    w = np.array([r[1] for r in log])
    before = w[(t > phases["unplug"] - 0.8) & (t < phases["unplug"])]
    gone = w[(t > phases["unplug"] + 0.3 + 0.3 + 0.2) & (t < phases["plug"])]  # stale + release + margin
    back = w[t > phases["plug"] + 1.2]
    assert (before >= 0.19).all() and before.max() > 0.2
    assert len(gone) > 5 and np.abs(gone).max() < 1e-9          # eased to rest while the glove was away
    assert len(back) > 5 and back.min() >= 0.19                   # and follows the glove again
    assert np.diff(t).max() < 1.0                                 # frames never stopped while it was gone
    assert show.stats.devices["glove"]["reconnects"] >= 1


def test_an_input_that_can_never_open_is_reported_and_the_show_goes_on(tmp_path):
    """Catches: one bad --input (a typo in a serial path) stopping the show, or failing silently while the
    performer waits for a glove that will never come."""
    from devices.schemes.loop import _loops

    show = _show(f'[devices]\nglove = "serial://{tmp_path}/ttyNOPE?protocol=5dt"\n'
                 'src = "loop://goes-on?protocol=samples"\n'
                 '[[motion]]\nname = "m0"\ninput = "glove.thumb"\n'
                 '[[motion]]\nname = "m1"\ninput = "src.x"\nrelease = 0\n', fps=30)
    seen = []
    show.on_frame.append(lambda f: seen.append(f.weights.copy()))
    show.start()
    _loops["goes-on"].push("x", 0.7)
    stats = show.run(1.0)
    show.close()
    assert stats.frames + stats.dropped == 30
    assert seen[-1][1] == pytest.approx(0.7) and seen[-1][0] == 0
    assert stats.devices["glove"]["state"] == "failed"
    assert any("glove" in w and "ttyNOPE" in w and "goes on" in w for w in stats.warnings), stats.warnings


def test_show_statistics_hold_their_percentiles_in_fixed_memory():
    """Catches: per-frame statistics kept in growing lists (an hours-long show's memory grows with
    them), or percentiles from the fixed bins more than a bin's width off the exact ones."""
    from runtime.show.stats import Histogram

    rng = np.random.default_rng(3)
    values = rng.lognormal(mean=2.5, sigma=0.6, size=20000)  # frame times around 12 ms
    h = Histogram()
    size = h.counts.nbytes
    h.extend(values[:10000])
    for v in values[10000:]:
        h.add(float(v))
    assert h.counts.nbytes == size and len(h) == 20000
    for q in (50, 99):
        exact = np.percentile(values, q)
        assert abs(h.percentile(q) / exact - 1) < 0.01, (q, h.percentile(q), exact)
    assert h.max == values.max()


def test_ctrl_c_mid_frame_ends_the_show_after_that_frame_whole(tmp_path):
    """Catches Ctrl-C cutting a frame in half: the interrupt raised wherever the frame was, so a frame could
    be in the take but not in the show's count (the summary's "N frames" one short of the take's) or lost
    after its weights were mapped. The performer's Ctrl-C (a real SIGINT, mid-frame) ends the show at the
    next frame boundary: the frame it came in is finished, written and counted."""
    import os
    import signal

    from devices.take import read_take

    take = tmp_path / "show.mcap"
    show = _show('[[motion]]\nname = "m0"\ninput = "0.5"\n', fps=30, record=str(take))
    at = 5

    def interrupt(snap, w, t):  # in the frame, before its weights are blended, written and counted
        if interrupt.n == at:
            os.kill(os.getpid(), signal.SIGINT)
        interrupt.n += 1

    interrupt.n = 0
    show.layers.append(interrupt)
    done = []
    show.on_frame.append(lambda f: done.append(f.index))
    before = signal.getsignal(signal.SIGINT)
    stats = show.start().run(30.0)
    show.close()
    assert signal.getsignal(signal.SIGINT) is before  # the show's handler is gone with it
    assert "stopped by Ctrl-C" in stats.warnings
    assert done == list(range(at + 1))  # the frame the interrupt came in ran to its end, and no frame after it
    frames = [m for m in read_take(str(take)).topics["/mimesys/weights"]]
    assert stats.frames == len(frames) == at + 1
