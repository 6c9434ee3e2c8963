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


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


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
        self.port = _port()

        def loader(t):
            return parse_mapping(t, names, source=str(self.path), clamps=[(0.0, 1.0)] * 4)

        self.show = Show(mesh, self.lib, self.mapping, inputs=self.mapping.devices, outputs=[], fps=30,
                         live_line=False, control=f"osc://127.0.0.1:{self.port}", mapping_path=str(self.path),
                         mapping_loader=loader, **kw)
        self.frames: list[np.ndarray] = []
        self.show.on_frame.append(lambda f: self.frames.append(f.weights.copy()))
        self.show.start()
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
    held, hand-back jumping instead of soft takeover, mute not releasing, state not answered)."""
    with Running(tmp_path, "ctl-all") as r:
        r.dev.push("a", 0.5)
        r.dev.push("b", 0.4)
        w = r.settle()
        assert w[0] == pytest.approx(0.5) and w[1] == pytest.approx(0.4) and w[2] == 0
        r.client.send_message("/mimesys/expression/smile", 1.0)
        assert r.settle()[2] == pytest.approx(0.6)
        r.client.send_message("/mimesys/expression/smile", 0.0)
        assert r.settle()[2] == 0
        r.client.send_message("/mimesys/motion/m1", 0.9)
        assert r.settle()[1] == pytest.approx(0.9)
        r.client.send_message("/mimesys/motion/m1", -1.0)      # hand back: held until the input reaches it
        r.dev.push("b", 0.6)
        assert r.settle()[1] == pytest.approx(0.9)
        r.dev.push("b", 0.95)                                    # the fader passes the held value: it takes over
        assert r.settle()[1] == pytest.approx(0.95)
        r.dev.push("b", 0.2)
        assert r.settle()[1] == pytest.approx(0.2)
        r.client.send_message("/mimesys/mute/src", 1)
        w = r.settle(0.4)
        assert w[0] == 0 and w[1] == 0                           # released like an unplugged device
        r.client.send_message("/mimesys/mute/src", 0)
        assert r.settle(0.4)[0] == pytest.approx(0.5)
        r.dev.push("a", 0.5)
        r.settle(0.1)
        address, args = _ask(r.port, "/mimesys/state")
        state = json.loads(args[0])
        assert address == "/mimesys/state" and state["devices"] == {"src": "live"} and state["frames"] > 10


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
        n = len(r.frames)
        time.sleep(0.5)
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
        assert r.settle(0.4)[0] == pytest.approx(0.5)
        text = r.path.read_text()
        r.path.write_text(text.replace('input = "src.a"', 'input = "src.a * 0.5"'))   # in place
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline and abs(r.frames[-1][0] - 0.25) > 1e-9:
            time.sleep(0.02)
        assert r.frames[-1][0] == pytest.approx(0.25)                                      # within a second
        tmp = tmp_path / ".mapping.toml.swp"
        tmp.write_text(text.replace('input = "src.a"', 'input = "src.a * 0.2"'))
        os.replace(tmp, r.path)                                                          # saved by rename
        time.sleep(1.0)
        assert r.frames[-1][0] == pytest.approx(0.1)
        r.path.write_text(text.replace('input = "src.a"', 'input = "src.a +* 2"'))   # broken
        time.sleep(1.0)
        assert r.frames[-1][0] == pytest.approx(0.1)                                    # unchanged
        r.client.send_message("/mimesys/mapping/reload", [])
        time.sleep(0.3)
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
        frames_after = len(r.frames)
        time.sleep(0.3)
        assert len(r.frames) > frames_after                      # the show never stopped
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
