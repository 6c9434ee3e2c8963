"""What the performer is told is true: latency from the socket, mutes in the state and the take, the monitor's
keys, the active expressions."""

from __future__ import annotations

import json
import os
import random
import select
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.helpers import udp_port
from tests.procs import Lines, StateClient, mimesys, poll, recorded_frames, show_ports, stop, udp_rx_queue
from tests.show.rig_dirs import make_rig

pytestmark = [pytest.mark.slow, pytest.mark.devices]

FPS = 60


@pytest.fixture
def held_port():
    """A UDP port held bound here for the whole test: a weight output the test does not read goes there."""
    with udp_port() as (_, port):
        yield port


def f32(x: float) -> float:
    return struct.unpack("f", struct.pack("f", x))[0]


def _gl_available() -> bool:
    try:
        import moderngl

        moderngl.create_standalone_context(backend="egl").release()
        return True
    except Exception:
        return False


@pytest.mark.parametrize("load", ["network output", "render load"])
def test_reported_latency_agrees_with_send_time_to_weight_in_the_take(tmp_path, load, held_port):
    """Catches: latency taken from the store's stamp of the newest sample per channel (under render load the
    device thread waits for the interpreter, so samples are stored late and that wait went unreported:
    'input_to_frame 3.6 ms' while real send -> frame was tens of ms), counted per channel instead of per
    datagram, or counting datagrams no frame used. The external figure: python-osc's plain client notes the
    monotonic time before each send of a unique value; the value's first frame in the take (its snapshot
    time) minus that is the latency the show must report (p50 within 2 ms)."""
    pytest.importorskip("pythonosc")
    pytest.importorskip("mcap")
    if load == "render load" and not _gl_available():
        pytest.skip("no headless GL context for a render load")
    from pythonosc.udp_client import SimpleUDPClient

    from runtime.show.takes import read_show_take

    # release 0: the weight is the input from the first sample on (no easing in as the device goes live)
    rig = make_rig(tmp_path / "ball", mapping='[[motion]]\nname = "m0"\ninput = "src.a"\nrelease = 0\n')
    take, stats = tmp_path / "take.mcap", tmp_path / "stats.json"
    output = (["--output", "null://", "--size", "1920x1080", "--supersample", "2"] if load == "render load"
              else ["--output", f"osc://127.0.0.1:{held_port}"])
    proc = mimesys("perform", str(rig), "--input", "src=osc://127.0.0.1:0", *output, "--record", str(take),
                   "--stats", str(stats), "--fps", str(FPS), "--quiet", "--no-reload")
    sent: dict[float, int] = {}
    try:
        port = show_ports(Lines(proc.stderr), "src", timeout=120)["src"]   # as the show bound it
        client = SimpleUDPClient("127.0.0.1", port)
        rng = random.Random(7)
        for k in range(1, 161):  # a phone-like sender, at random phases against the frames
            value = k / 1000
            sent[f32(value)] = time.monotonic_ns()
            client.send_message("/a", value)
            poll(lambda: False, rng.uniform(1.3, 2.6) / FPS, every=0.002)  # the sender's own pace
        assert poll(lambda: udp_rx_queue(port) == 0, 10)
        last = f32(160 / 1000)
        assert poll(lambda: last in {f["weights"]["m0"] for f in recorded_frames(take)}, 20)
    finally:
        assert stop(proc) == 0
    st = read_show_take(str(take))
    off = st.take.monotonic_offset_ns
    first: dict[float, int] = {}
    for t, f in zip(st.frame_ns, st.frames):
        first.setdefault(f["weights"]["m0"], t - off)   # the first frame that shows the value
    external = np.array([(first[v] - ns) / 1e6 for v, ns in sent.items() if v in first])
    report = json.loads(stats.read_text())
    shown = report["input_to_frame_ms"]
    # the show's percentiles are ranks (the smallest value with at least q % at or below it): the same here
    p50, p99 = (float(np.percentile(external, q, method="inverted_cdf")) for q in (50, 99))
    print(f"{load}: external send -> frame p50 {p50:.2f} ms p99 "
          f"{p99:.2f} ms ({len(external)} of {len(sent)} values in the take); "
          f"reported input_to_frame {shown}, input_to_output {report['input_to_output_ms']}, "
          f"{report['latency_samples']} reads; frames {report['frame_ms']}")
    # two values in one frame: only the later is seen (under the render load frames are ~70 ms apart)
    assert len(external) >= (0.9 * len(sent) if load == "network output" else 20)
    assert report["latency_samples"] == len(external)          # one per datagram a frame used
    assert abs(shown["p50"] - p50) <= 2.0
    assert report["input_to_output_ms"]["p50"] >= shown["p50"]


def test_a_mute_reads_muted_in_the_state_and_lost_in_the_take(tmp_path, held_port):
    """Catches: /mimesys/mute/ALIAS 1 still reading 'live' in /mimesys/state and missing from the take's
    `lost`, and a mute that does not come off in both."""
    pytest.importorskip("pythonosc")
    from pythonosc.udp_client import SimpleUDPClient

    from runtime.show.takes import read_show_take

    rig = make_rig(tmp_path / "ball", mapping='[[motion]]\nname = "m0"\ninput = "src.thumb"\n')
    take = tmp_path / "take.mcap"
    proc = mimesys("perform", str(rig), "--input", "src=sim://glove?seed=1", "--output",
                   f"osc://127.0.0.1:{held_port}", "--record", str(take), "--control",
                   "osc://127.0.0.1:0", "--fps", "30", "--quiet", "--no-reload")
    try:
        ctl = show_ports(Lines(proc.stderr), "control", timeout=120)["control"]   # as the show bound it
        state = StateClient(ctl)
        assert poll(lambda: state.get().get("devices", {}).get("src") == "live", 10)
        SimpleUDPClient("127.0.0.1", ctl).send_message("/mimesys/mute/src", 1)
        assert poll(lambda: state.get().get("devices", {}).get("src") == "muted", 10)
        assert state.get()["muted"] == ["src"]
        n = state.get()["frames"]
        assert poll(lambda: state.get().get("frames", 0) > n + 15, 10)   # muted long enough to ease to rest
        SimpleUDPClient("127.0.0.1", ctl).send_message("/mimesys/mute/src", 0)
        assert poll(lambda: state.get().get("devices", {}).get("src") == "live", 10)
        n = state.get()["frames"]
        assert poll(lambda: state.get().get("frames", 0) > n + 15, 10)
        state.close()
    finally:
        assert stop(proc) == 0
    st = read_show_take(str(take))
    lost = [tuple(f.get("lost", ())) for f in st.frames]
    assert ("src",) in lost
    k = lost.index(("src",))
    assert () in lost[k:]                                      # and back once the mute came off
    # the take still replays exactly: re-mapped from its samples, the weights are the recorded ones
    from runtime.rig import load_rig
    from runtime.show.takes import recorded_weights, take_timeline

    ball = load_rig(rig)
    w = recorded_weights(st, ball.library.names)
    assert np.ptp(w[:, 0]) > 0.1                               # the mute moved the motion
    drawn = [f["frame"] - st.frames[0]["frame"] for f in st.frames]  # a render has every slot: the drawn ones
    np.testing.assert_array_equal(take_timeline(ball, str(take)).weights[drawn], w)


def test_the_terminal_monitor_reads_tab_and_f1_and_shows_latency(tmp_path, held_port):
    """Catches a terminal monitor that says 'Tab: next device' and reads no keys (Tab must show the next
    device's channels, F1 hide and show the panel), a latency row missing, and the terminal left in cbreak
    mode after the show. perform runs on a real pty; the keys are the bytes a terminal sends."""
    import pty
    import termios

    rig = make_rig(tmp_path / "ball", mapping='[[motion]]\nname = "m0"\ninput = "a.thumb"\n')
    master, slave = pty.openpty()
    before = termios.tcgetattr(slave)
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "COLUMNS": "120", "LINES": "60"}
    proc = subprocess.Popen([sys.executable, "-m", "runtime.cli", "perform", str(rig), "--input",
                             "a=sim://glove?seed=1", "--input", "b=sim://face?seed=2", "--output",
                             f"osc://127.0.0.1:{held_port}", "--monitor", "--fps", "30", "--no-reload"],
                            stdin=slave, stdout=slave, stderr=slave, env=env, close_fds=True)
    os.close(slave)
    screen = Screen(master)
    try:
        assert screen.wait(lambda t: "-- a " in t and "latency" in t and "in→frame p50" in t, 120)
        assert "(Tab: next device)" in screen.text
        os.write(master, b"\t")                               # Tab: the next device's channels
        assert screen.wait(lambda t: "-- b " in t.rsplit("frames ", 1)[-1], 10)
        assert "browInnerUp" in screen.text.rsplit("frames ", 1)[-1]
        os.write(master, b"\x1bOP")                           # F1 (xterm): hide
        assert screen.wait(lambda t: "monitor hidden (F1 shows it)" in t, 10)
        os.write(master, b"\x1b[11~")                         # F1 (vt220): show again
        assert screen.wait(lambda t: "frames " in t.rsplit("monitor hidden", 1)[-1], 10)
    finally:
        proc.send_signal(2)                                    # Ctrl-C ends the show cleanly
        try:
            proc.wait(60)
        finally:
            if proc.poll() is None:
                proc.kill()
            after = termios.tcgetattr(master)
            os.close(master)
    assert proc.returncode == 0
    assert after[3] & termios.ICANON and after[3] & termios.ECHO    # the terminal back as it was
    assert before[3] & termios.ICANON


class Screen:
    """What a process writes to a pty (escape sequences left in: the tests look for text)."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.text = ""

    def wait(self, test, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if select.select([self.fd], [], [], 0.05)[0]:
                try:
                    self.text += os.read(self.fd, 65536).decode("utf-8", "replace")
                except OSError:
                    break
                if test(self.text):
                    return True
        return test(self.text)
