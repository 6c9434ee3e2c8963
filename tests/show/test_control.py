"""Director control over OSC (python-osc's plain client as the director) and mapping hot reload."""

from __future__ import annotations

import json
import os
import socket
import threading
import time

import numpy as np
import pytest

from tests.helpers import random_library, sphere

pytest.importorskip("pythonosc")
from pythonosc.osc_message_builder import OscMessageBuilder  # noqa: E402
from pythonosc.udp_client import SimpleUDPClient  # noqa: E402

from runtime.show.loop import Show  # noqa: E402
from runtime.show.mapping import parse_mapping  # noqa: E402

MAPPING = """
[devices]
src = "loop://{name}?protocol=samples"

[[motion]]
name = "m0"
input = "src.a"
release = 0.1

[[motion]]
name = "m1"
input = "src.b"
release = 0.1
takeover = "soft"

[[expression]]
name = "smile"
weights = {{ m2 = 0.6 }}
attack = 0
release = 0
"""


class Running:
    """A show on a thread with a control port; frames' weights collected; stops on exit."""

    def __init__(self, tmp_path, name, mapping_text=None, **kw):
        from devices.schemes.loop import _loops

        mesh = sphere(2, colors=False)
        self.lib = random_library(mesh, n_motions=4, seed=1, normals=False)
        names = self.lib.names
        self.path = tmp_path / "mapping.toml"
        self.path.write_text(mapping_text or MAPPING.format(name=name))
        text = self.path.read_text()
        self.mapping = parse_mapping(text, names, source=str(self.path), clamps=[(0.0, 1.0)] * 4)

        def loader(t):
            return parse_mapping(t, names, source=str(self.path), clamps=[(0.0, 1.0)] * 4)

        self.show = Show(mesh, self.lib, self.mapping, inputs=self.mapping.devices, outputs=[], fps=30,
                         live_line=False, control="osc://127.0.0.1:0", mapping_path=str(self.path),
                         mapping_loader=loader, **kw)
        self.frames: list[np.ndarray] = []
        self.show.on_frame.append(lambda f: self.frames.append(f.weights.copy()))
        self.show.start()
        self.port = self.show.control.address[1]  # the OS's port, bound since start(): no race with others
        self.dev = _loops[name]
        self.client = SimpleUDPClient("127.0.0.1", self.port)
        self.thread = threading.Thread(target=self.show.run, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.show.stop()
        self.thread.join(10)
        self.stats = self.show.close()

    def settle(self, seconds=0.25):
        time.sleep(seconds)
        return self.frames[-1]


def _ask(port, address, *args, timeout=3.0):
    """Send one message from a fresh socket and return the reply (address, args)."""
    from pythonosc.osc_message import OscMessage

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(timeout)
    b = OscMessageBuilder(address)
    for a in args:
        b.add_arg(a)
    s.sendto(b.build().dgram, ("127.0.0.1", port))
    data, _ = s.recvfrom(65536)
    s.close()
    m = OscMessage(data)
    return m.address, m.params


def test_every_control_message_has_its_effect(tmp_path):
    """Catches: a control address that is accepted but does nothing (expression not fired, override not
    held, hand-back jumping instead of soft takeover, mute not releasing, state not answered).

    Every step waits on the show's frames, never a fixed time: an effect must show within 10 s, and a
    value that must hold is read from frames whose snapshot already held the input that could move it."""
    # src never goes stale here (stale=60): only the control messages may release its motions, however
    # long a loaded machine takes between two steps
    text = MAPPING.format(name="ctl-all").replace('protocol=samples"', 'protocol=samples&stale=60"')
    with Running(tmp_path, "ctl-all", mapping_text=text) as r:
        seen: list = []  # (snapshot seq, weights) of every frame from now on
        r.show.on_frame.append(lambda f: seen.append((f.snapshot.seq, f.weights.copy())))

        def until(what, pred, timeout=10.0):
            """The latest frame's weights once `pred` holds for them."""
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                if seen and pred(seen[-1][1]):
                    return seen[-1][1]
                time.sleep(0.005)
            pytest.fail(f"{what}: not within {timeout:g} s; last weights {seen[-1][1] if seen else None}")

        def stored(name, value, after):
            """Wait for a store update of channel `name` to `value` later than update `after`; its number."""
            def landed(_):
                e = r.show.store.get(name)
                return e is not None and e.seq > after and e.value == value
            until(f"{name} = {value} in the store", landed)
            return r.show.store.get(name).seq

        def pushed(channel, value):
            """Push from the device; wait until it is in the store (the store update's number)."""
            before = r.show.store.seq
            r.dev.push(channel, value)
            return stored(f"src.{channel}", value, before)

        def frames_that_saw(seq, n=4):
            """The weights of the first `n` frames whose snapshot includes store update `seq`."""
            until(f"{n} frames after update {seq}", lambda _: sum(s >= seq for s, _ in seen) >= n)
            return [w for s, w in seen if s >= seq][:n]

        near = pytest.approx
        r.dev.push("a", 0.5)
        r.dev.push("b", 0.4)
        until("the inputs mapped", lambda w: w[0] == near(0.5) and w[1] == near(0.4) and w[2] == 0)
        r.client.send_message("/mimesys/expression/smile", 1.0)
        until("expression fired", lambda w: w[2] == near(0.6))
        r.client.send_message("/mimesys/expression/smile", 0.0)
        until("expression let go", lambda w: w[2] == 0)
        r.client.send_message("/mimesys/motion/m1", 0.9)
        until("override held", lambda w: w[1] == near(0.9))
        before = r.show.store.seq
        r.client.send_message("/mimesys/motion/m1", -1.0)      # hand back: held until the input reaches it
        handed_back = stored("control.motion.m1", -1.0, before)
        assert all(w[1] == near(0.9) for w in frames_that_saw(handed_back))  # no jump to the input's 0.4
        assert all(w[1] == near(0.9) for w in frames_that_saw(pushed("b", 0.6)))  # below it: still held
        r.dev.push("b", 0.95)                                    # the fader passes the held value: it takes over
        until("soft takeover", lambda w: w[1] == near(0.95))
        r.dev.push("b", 0.2)
        until("the input drives it again", lambda w: w[1] == near(0.2))
        r.client.send_message("/mimesys/mute/src", 1)
        until("muted device released", lambda w: w[0] == 0 and w[1] == 0)  # like an unplugged device
        muted = frames_that_saw(pushed("a", 0.5))               # the muted device keeps sending
        assert all(w[0] == 0 and w[1] == 0 for w in muted)
        r.client.send_message("/mimesys/mute/src", 0)
        until("unmuted device back", lambda w: w[0] == near(0.5) and w[1] == near(0.2))
        frames = r.show.stats.frames
        address, args = _ask(r.port, "/mimesys/state")
        state = json.loads(args[0])
        assert address == "/mimesys/state" and state["devices"] == {"src": "live"}
        assert 10 < state["frames"] and frames <= state["frames"] + 1  # the show's count, as of a frame ago at most


def test_bad_control_messages_are_answered_and_counted_never_fatal(tmp_path):
    """Catches: an unknown address, a wrong type or a malformed datagram crashing the control thread
    (the director loses control for the rest of the show) or passing silently."""
    with Running(tmp_path, "ctl-bad") as r:
        for address, args in (("/mimesys/expression/nope", [1.0]), ("/mimesys/motion/m0", ["x"]),
                              ("/mimesys/record", ["now"]), ("/elsewhere", [])):
            got, params = _ask(r.port, address, *args)
            assert got == "/mimesys/error" and params[0], (address, params)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(b"#bundle\x00" + bytes(8) + b"\xff\xff\xff\xfc", ("127.0.0.1", r.port))  # negative size
        r.client.send_message("/mimesys/motion/m0", 0.3)               # still in control afterwards
        assert r.settle()[0] == pytest.approx(0.3)
        assert r.show.control.errors >= 4 and r.show.control.malformed >= 1


def test_fuzzed_control_messages_never_stop_the_show(tmp_path):
    """Catches: any control message (random addresses, types, values) stopping frames or the server."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    with Running(tmp_path, "ctl-fuzz") as r:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        verbs = st.sampled_from(["expression", "motion", "mute", "calibrate", "record", "mapping", "state", "x"])
        names = st.sampled_from(["smile", "m0", "m3", "src", "reload", "", "../..", "m0/extra"])
        arg = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32), st.integers(-2**31, 2**31 - 1),
                        st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), max_size=8), st.booleans(), st.none(), st.binary(min_size=1, max_size=8))

        @settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
        @given(verbs, names, st.lists(arg, max_size=3))
        def fire(verb, name, args):
            b = OscMessageBuilder(f"/mimesys/{verb}/{name}".rstrip("/"))
            for a in args:
                b.add_arg(a)
            sock.sendto(b.build().dgram, ("127.0.0.1", r.port))

        fire()
        sock.close()
        n, deadline = len(r.frames), time.monotonic() + 10.0
        while len(r.frames) <= n + 5 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert len(r.frames) > n + 5                 # frames keep coming
        assert r.show.control._thread.is_alive()
        r.client.send_message("/mimesys/motion/m3", 0.25)
        assert r.settle()[3] == pytest.approx(0.25)


def test_mapping_hot_reload_applies_valid_edits_and_keeps_the_running_one_on_broken_ones(tmp_path):
    """Catches: an edited mapping not applied (or applied mid-frame), an editor's save-by-rename missed,
    and a broken edit taking the show down or changing weights instead of being reported."""
    with Running(tmp_path, "ctl-reload") as r:
        stop = threading.Event()

        def glove():  # a live device: its motion never releases during the test
            while not stop.wait(0.05):
                r.dev.push("a", 0.5)

        threading.Thread(target=glove, daemon=True).start()

        def until(what, pred, timeout=10.0):  # a loaded machine may take seconds: wait on the frames
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                if r.frames and pred():
                    return
                time.sleep(0.02)
            pytest.fail(f"{what}: not within {timeout:g} s; last weights {r.frames[-1] if r.frames else None}")

        def refusals():
            return sum("mapping not reloaded" in w for w in r.show.stats.warnings)

        until("the glove's 0.5", lambda: r.frames[-1][0] == pytest.approx(0.5))
        text = r.path.read_text()
        r.path.write_text(text.replace('input = "src.a"', 'input = "src.a * 0.5"'))   # in place
        until("the edit in place applied", lambda: r.frames[-1][0] == pytest.approx(0.25))
        tmp = tmp_path / ".mapping.toml.swp"
        tmp.write_text(text.replace('input = "src.a"', 'input = "src.a * 0.2"'))
        os.replace(tmp, r.path)                                                          # saved by rename
        until("the edit saved by rename applied", lambda: r.frames[-1][0] == pytest.approx(0.1))
        r.path.write_text(text.replace('input = "src.a"', 'input = "src.a +* 2"'))   # broken
        until("the broken edit reported", lambda: refusals() >= 1)
        n = len(r.frames)
        until("frames after the report", lambda: len(r.frames) > n + 3)
        assert r.frames[-1][0] == pytest.approx(0.1)                                    # unchanged
        r.client.send_message("/mimesys/mapping/reload", [])                           # forced: refused again
        until("the forced reload reported", lambda: refusals() >= 2)
        stop.set()
    warnings = " ".join(r.stats.warnings)
    assert "mapping not reloaded" in warnings and "mapping.toml:" in warnings


def test_record_punch_in_out_and_live_calibration_by_control_messages(tmp_path):
    """Catches: /mimesys/record not starting or finishing a take while the show runs (or stopping the
    show), and /mimesys/calibrate capturing nothing or not writing (and reloading) the ranges."""
    from devices.take import read_take

    with Running(tmp_path, "ctl-punch", record=str(tmp_path / "show.mcap")) as r:
        stop = threading.Event()

        def glove():  # the performer opens and closes the hand between 0.2 and 0.7
            k = 0
            while not stop.wait(0.02):
                k += 1
                r.dev.push("a", 0.45 + 0.25 * np.sin(k / 3.0))
                r.dev.push("b", 0.3)

        threading.Thread(target=glove, daemon=True).start()
        time.sleep(0.3)
        r.client.send_message("/mimesys/record", "stop")       # refused: the --record take runs the whole show
        time.sleep(0.3)
        r.client.send_message("/mimesys/record", "start")      # punch in: a new take
        r.client.send_message("/mimesys/calibrate/src", "start")
        time.sleep(1.5)
        r.client.send_message("/mimesys/calibrate/src", "stop")
        time.sleep(0.6)
        r.client.send_message("/mimesys/record", "stop")        # punch out
        time.sleep(0.3)
        frames_after, deadline = len(r.frames), time.monotonic() + 10.0
        while len(r.frames) <= frames_after + 3 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert len(r.frames) > frames_after + 3                  # the show never stopped
        stop.set()
    first, punched = read_take(str(tmp_path / "show.mcap")), read_take(str(tmp_path / "show-002.mcap"))
    for t in (first, punched):
        assert t.complete and len(t.topics["/mimesys/weights"]) > 5
    import tomllib

    doc = tomllib.loads(r.path.read_text())
    ranges = {m["name"]: m.get("range") for m in doc["motion"]}
    lo, hi = ranges["m0"]
    assert 0.19 < lo < 0.22 and 0.68 < hi < 0.71               # the span the glove moved through
    assert ranges["m1"] is None                                  # "b" never moved: left alone
    assert (tmp_path / "mapping.toml.bak").exists()
