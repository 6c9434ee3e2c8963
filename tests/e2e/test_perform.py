"""`mimesys perform` end to end on the bundled Frog, as a user runs it."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from runtime.cli import main

pytestmark = pytest.mark.slow
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.devices
def test_frog_performed_by_glove_face_and_body_tracker_at_once(tmp_path, capsys):
    """Catches: the shipped Frog mapping not running with the paper's two-performer set-up (a 5DT glove
    and a FASTRAK body tracker on serial ports, a face tracker over VMC) at once, a mapped motion that
    never moves, frames lost to a device, or the video and null outputs not both fed."""
    pytest.importorskip("serial")
    pytest.importorskip("av")
    from devices.sim.network import UdpPerformer
    from devices.sim.serial import PtyDevice
    from runtime.rig import load_rig
    from runtime.show.cli import load_show_mapping
    from runtime.show.takes import read_show_take, recorded_weights

    glove_link, body_link = str(tmp_path / "glove"), str(tmp_path / "fastrak")
    port = _free_udp_port()
    inputs = {"glove": f"serial://{glove_link}?protocol=5dt", "face": f"vmc://127.0.0.1:{port}",
              "body": f"serial://{body_link}?protocol=fastrak"}
    take, stats_path, video = tmp_path / "show.mcap", tmp_path / "stats.json", tmp_path / "show.mp4"
    argv = ["perform", "frog", "--duration", "10", "--fps", "30", "--size", "320x240", "--quiet",
            "--output", "null://", "--output", f"video://{video}", "--record", str(take), "--stats", str(stats_path)]
    for alias, url in inputs.items():
        argv += ["--input", f"{alias}={url}"]
    with PtyDevice("5dt", glove_link, rate=100, seed=1).start(), \
            PtyDevice("fastrak", body_link, rate=120, seed=2).start(), \
            UdpPerformer("face", f"vmc://127.0.0.1:{port}", rate=60, seed=3).start():
        assert main(argv) == 0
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
    take = tmp_path / "t.mcap"
    rx = _free_udp_port()
    assert main(["perform", "frog", "--duration", "2", "--quiet", "--output", f"vmc://127.0.0.1:{rx}",
                 "--record", str(take)]) == 0
    outs = []
    for name, extra in (("a", []), ("b", []), ("rec", ["--recorded-weights"])):
        npz = tmp_path / f"{name}.npz"
        assert main(["render", "frog", str(take), "--output", "null://", "--positions", str(npz), *extra]) == 0
        outs.append(npz)
    a, b, rec = (np.load(p)["positions"] for p in outs)
    assert hashlib.sha256(a.tobytes()).digest() == hashlib.sha256(b.tobytes()).digest()
    assert len(a) == len(rec) >= 50
    scale = float(np.ptp(a.reshape(-1, 3), axis=0).max())
    assert np.abs(a - a[0]).max() > 1e-3 * scale  # the Frog moved
    np.testing.assert_allclose(a, rec, atol=1e-5 * scale, rtol=0)


def test_perform_stops_cleanly_on_ctrl_c(tmp_path):
    """Catches: Ctrl-C leaving an unfinished take (no summary) or no stats file: the performer's usual
    way of ending a show must lose nothing."""
    take, stats = tmp_path / "t.mcap", tmp_path / "s.json"
    rx = _free_udp_port()
    env = dict(os.environ, PYTHONPATH=ROOT)
    proc = subprocess.Popen([sys.executable, "-m", "runtime.cli", "perform", "frog", "--quiet",
                             "--output", f"vmc://127.0.0.1:{rx}", "--record", str(take), "--stats", str(stats)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (take.exists() and take.stat().st_size > 2000):
        time.sleep(0.2)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    from devices.take import read_take

    t = read_take(str(take))
    assert t.complete and len(t.batches) > 10, t.error
    s = json.loads(stats.read_text())
    assert s["frames"] > 10 and "stopped by Ctrl-C" in " ".join(s["warnings"])
