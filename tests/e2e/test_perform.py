"""`mimesys perform` end to end on the bundled Frog, as a user runs it."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from runtime.cli import main
from tests.helpers import started_shows, udp_port

pytestmark = pytest.mark.slow
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@contextlib.contextmanager
def udp_sender_to_show(shows, alias, make_sender, timeout=60.0):
    """Start ``make_sender("127.0.0.1:PORT")`` (a simulated device) as soon as the show that `shows`
    (tests.helpers.started_shows) records has bound its ``ALIAS=vmc://127.0.0.1:0`` input, on a thread;
    stop it when the block ends. The show binds the port itself: none is picked before it listens."""
    box, stop = {}, threading.Event()

    def start():
        deadline = time.monotonic() + timeout
        while not stop.is_set() and time.monotonic() < deadline:
            dev = next((d for s in shows for d in s.devices if d.alias == alias), None)
            if dev is not None and dev.address is not None:
                box["sender"] = make_sender(f"127.0.0.1:{dev.address[1]}").start()
                return
            time.sleep(0.01)

    th = threading.Thread(target=start, daemon=True)
    th.start()
    try:
        yield box
    finally:
        stop.set()
        th.join(timeout)
        if "sender" in box:
            box["sender"].stop()


@pytest.mark.devices
def test_frog_performed_by_glove_face_and_body_tracker_at_once(tmp_path, capsys, monkeypatch):
    """Catches: the shipped Frog mapping not running with the paper's two-performer set-up (a 5DT glove
    and a FASTRAK body tracker on serial ports, its head and both wrists, a face tracker over VMC) at
    once, a mapped motion that never moves, frames lost to a device, or the video and null outputs not
    both fed."""
    pytest.importorskip("serial")
    pytest.importorskip("av")
    from devices.sim.network import UdpPerformer
    from devices.sim.serial import PtyDevice
    from runtime.rig import load_rig
    from runtime.show.cli import load_show_mapping
    from runtime.show.takes import read_show_take, recorded_weights

    glove_link, body_link = str(tmp_path / "glove"), str(tmp_path / "fastrak")
    inputs = {"glove": f"serial://{glove_link}?protocol=5dt", "face": "vmc://127.0.0.1:0",
              "body": f"serial://{body_link}?protocol=fastrak"}
    shows = started_shows(monkeypatch)
    take, stats_path, video = tmp_path / "show.mcap", tmp_path / "stats.json", tmp_path / "show.mp4"
    argv = ["perform", "frog", "--duration", "10", "--fps", "30", "--size", "320x240", "--quiet",
            "--output", "null://", "--output", f"video://{video}", "--record", str(take), "--stats", str(stats_path)]
    for alias, url in inputs.items():
        argv += ["--input", f"{alias}={url}"]
    def face(address):
        return UdpPerformer("face", f"vmc://{address}", rate=60, seed=3)

    with PtyDevice("5dt", glove_link, rate=100, seed=1).start(), \
            PtyDevice("fastrak", body_link, rate=120, seed=2, stations=3).start(), \
            udp_sender_to_show(shows, "face", face) as sent:
        assert main(argv) == 0
    assert len(shows) == 1 and sent["sender"].sent > 100
    out = capsys.readouterr()
    print(out.out, out.err)
    stats = json.loads(stats_path.read_text())
    assert set(stats) >= {"frames", "dropped", "fps", "frame_ms", "input_to_frame_ms", "nonfinite_inputs", "devices"}
    assert stats["frames"] + stats["dropped"] == 300
    for alias in inputs:
        d = stats["devices"][alias]
        assert d["state"] == "live" and d["samples"] > 100 and d["parse_errors"] == 0, (alias, d)
    assert video.stat().st_size > 10_000

    rig = load_rig("frog")
    mapping = load_show_mapping(rig, None, inputs)
    st = read_show_take(str(take))
    w = recorded_weights(st, rig.library.names)
    assert len(w) == stats["frames"]
    driven = np.flatnonzero(mapping.state().driven)
    still = [rig.library.names[k] for k in driven if np.ptp(w[:, k]) < 0.02]
    assert len(driven) >= 15 and not still, f"mapped motions that never moved: {still}"
    aliases_used = {c.split(".", 1)[0] for c in mapping.state().channels}
    assert {"glove", "face", "body"} <= aliases_used


def test_perform_record_then_render_take_is_deterministic_and_matches_recorded_weights(tmp_path):
    """Catches: `render TAKE.mcap` re-mapping differently from the show (the take's mapping not used,
    samples fed at the wrong times), nondeterministic replays, or --recorded-weights not honoured."""
    take, stats = tmp_path / "t.mcap", tmp_path / "s.json"
    with udp_port() as (_, rx):  # the weights' receiver, bound (by this test) while the show sends to it
        assert main(["perform", "frog", "--duration", "2", "--quiet", "--output", f"vmc://127.0.0.1:{rx}",
                     "--record", str(take), "--stats", str(stats)]) == 0
    shown = json.loads(stats.read_text())
    assert shown["frames"] + shown["dropped"] == 60  # 2 s at 30 fps: each slot a frame or a counted drop
    outs = []
    for name, extra in (("a", []), ("b", []), ("rec", ["--recorded-weights"])):
        npz = tmp_path / f"{name}.npz"
        assert main(["render", "frog", str(take), "--output", "null://", "--positions", str(npz), *extra]) == 0
        outs.append(npz)
    a, b, rec = (np.load(p)["positions"] for p in outs)
    assert hashlib.sha256(a.tobytes()).digest() == hashlib.sha256(b.tobytes()).digest()
    assert len(a) == len(rec) == shown["slots"] == 60  # one per slot of the show, made or dropped
    from runtime.show.takes import read_show_take

    made = [f["frame"] for f in read_show_take(str(take)).frames]  # the slots the show drew
    assert len(made) == shown["frames"] >= 10
    scale = float(np.ptp(a.reshape(-1, 3), axis=0).max())
    assert np.abs(a - a[0]).max() > 1e-3 * scale  # the Frog moved
    np.testing.assert_allclose(a[made], rec[made], atol=1e-5 * scale, rtol=0)


def test_perform_stops_cleanly_on_ctrl_c(tmp_path):
    """Catches: Ctrl-C leaving an unfinished take (no summary) or no stats file: the performer's usual
    way of ending a show must lose nothing."""
    take, stats = tmp_path / "t.mcap", tmp_path / "s.json"
    env = dict(os.environ, PYTHONPATH=ROOT)
    with udp_port() as (_, rx):  # the weights' receiver, held by this test while the show sends to it
        # SIGINT as a terminal delivers it: a test run started in the background (`pytest ... &` in a
        # script) has SIGINT ignored, and the child would inherit that and never see the Ctrl-C
        proc = subprocess.Popen([sys.executable, "-m", "runtime.cli", "perform", "frog", "--quiet",
                                 "--output", f"vmc://127.0.0.1:{rx}", "--record", str(take), "--stats", str(stats)],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not (take.exists() and take.stat().st_size > 2000):
                time.sleep(0.2)
            time.sleep(1.0)
            proc.send_signal(signal.SIGINT)
            out, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:  # never leave a show running after the test
                proc.kill()
                proc.wait()
    assert proc.returncode == 0, err
    from devices.take import read_take

    t = read_take(str(take))
    assert t.complete and len(t.batches) > 10, t.error
    s = json.loads(stats.read_text())
    assert s["frames"] > 10 and "stopped by Ctrl-C" in " ".join(s["warnings"])
