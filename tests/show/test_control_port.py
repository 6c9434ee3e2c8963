"""The control port's guards: a warning beyond loopback, the ?allow= list of senders, a cap on punch-ins."""

from __future__ import annotations

import json
import os
import socket
import threading

import pytest

from tests.diskfull import wait_for
from tests.helpers import random_library, sphere

pytest.importorskip("pythonosc")
pytest.importorskip("mcap")
from pythonosc.osc_message import OscMessage  # noqa: E402
from pythonosc.osc_message_builder import OscMessageBuilder  # noqa: E402

from runtime.show.loop import Show  # noqa: E402
from runtime.show.mapping import parse_mapping  # noqa: E402

MAPPING = """
[devices]
src = "loop://{name}?protocol=samples"

[[motion]]
name = "m0"
input = "src.a"
"""


def _show(tmp_path, name: str, control: str, **kw) -> Show:
    mesh = sphere(2, colors=False)
    lib = random_library(mesh, n_motions=2, seed=1, normals=False)
    m = parse_mapping(MAPPING.format(name=name), lib.names, clamps=[(0.0, 1.0)] * 2)
    return Show(mesh, lib, m, inputs=m.devices, outputs=[], fps=30, live_line=False, control=control, **kw)


class Running:
    """A started show running on a thread; stopped and closed on exit."""

    def __init__(self, show: Show):
        self.show = show.start()
        self.weights = []
        show.on_frame.append(lambda f: self.weights.append(float(f.weights[0])))
        self.port = show.control.address[1]
        self.thread = threading.Thread(target=show.run, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.show.stop()
        self.thread.join(10)
        self.stats = self.show.close()


def _message(address: str, *args) -> bytes:
    b = OscMessageBuilder(address)
    for a in args:
        b.add_arg(a)
    return b.build().dgram


def _sender(host: str) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((host, 0))
    s.settimeout(3.0)
    return s


def _reply(sock: socket.socket):
    m = OscMessage(sock.recvfrom(65536)[0])
    return m.address, m.params


def test_a_control_port_beyond_loopback_warns_and_takes_only_loopback_senders_by_default(tmp_path):
    """Catches: a control port opened to the network without a word, and one that takes datagrams
    from any sender when no ?allow= list was given."""
    show = _show(tmp_path, "port-any", "osc://0.0.0.0:0").start()
    try:
        warned = [w for w in show.stats.warnings if "beyond this machine" in w]
        assert warned and "every interface" in warned[0] and "only loopback senders" in warned[0]
        ctl = show.control
        assert ctl.allowed("127.0.0.1") and ctl.allowed("127.4.5.6") and ctl.allowed("::1")
        assert ctl.allowed("::ffff:127.0.0.1")  # a dual-stack socket's form of a loopback sender
        assert not ctl.allowed("192.0.2.7") and not ctl.allowed("10.1.2.3") and not ctl.allowed("fe80::1%eth0")
    finally:
        show.close()
    show = _show(tmp_path, "port-net", "osc://0.0.0.0:0?allow=10.0.0.0/8,192.0.2.7").start()
    try:
        warned = [w for w in show.stats.warnings if "beyond this machine" in w]
        assert warned and "10.0.0.0/8, 192.0.2.7/32 can drive the show" in warned[0]
        ctl = show.control
        assert ctl.allowed("10.1.2.3") and ctl.allowed("192.0.2.7")
        assert not ctl.allowed("192.0.2.8") and not ctl.allowed("127.0.0.1")  # the list replaces loopback
    finally:
        show.close()
    show = _show(tmp_path, "port-lo", "osc://127.0.0.1:0").start()
    try:
        assert not [w for w in show.stats.warnings if "control port" in w]
    finally:
        show.close()


@pytest.mark.parametrize("url, problem", [("osc://127.0.0.1:0?allow=banana", "allow='banana'"),
                                          ("osc://127.0.0.1:0?allow=", "names no address"),
                                          ("osc://127.0.0.1:0?max_takes=0", "max_takes='0'"),
                                          ("osc://127.0.0.1:0?bind=all", "unknown option 'bind'")])
def test_bad_control_options_are_one_clear_error(tmp_path, url, problem):
    with pytest.raises(ValueError, match=problem.replace("?", r"\?")):
        _show(tmp_path, "port-bad", url).start()


def test_datagrams_from_senders_outside_allow_are_dropped_unanswered_and_counted(tmp_path):
    """Catches: an ?allow= list that is parsed but not enforced (a stranger's override applied, or
    answered), and refusals that nobody can see (not in /mimesys/state, not in the stats)."""
    with Running(_show(tmp_path, "port-allow", "osc://127.0.0.1:0?allow=127.0.0.2")) as r:
        stranger, director = _sender("127.0.0.1"), _sender("127.0.0.2")
        try:
            stranger.sendto(_message("/mimesys/motion/m0", 0.7), ("127.0.0.1", r.port))
            stranger.sendto(_message("/mimesys/state"), ("127.0.0.1", r.port))
            assert wait_for(lambda: r.show.control.refused == 2, 5)
            director.sendto(_message("/mimesys/motion/m0", 0.4), ("127.0.0.1", r.port))
            assert wait_for(lambda: r.weights and r.weights[-1] == pytest.approx(0.4), 5)
            assert 0.7 not in [round(w, 3) for w in r.weights]  # the stranger's override never applied
            director.sendto(_message("/mimesys/state"), ("127.0.0.1", r.port))
            address, params = _reply(director)
            state = json.loads(params[0])
            assert address == "/mimesys/state" and state["control"]["refused"] == 2
            assert state["control"]["refused_from"] == {"127.0.0.1": 2}
            stranger.settimeout(0.3)
            with pytest.raises(socket.timeout):  # nothing ever went back to the stranger
                stranger.recvfrom(65536)
        finally:
            stranger.close()
            director.close()
    assert r.stats.control["refused"] == 2 and r.stats.to_json()["control"]["refused_from"] == {"127.0.0.1": 2}


@pytest.mark.parametrize("option, limit", [("", 20), ("?max_takes=3", 3)])
def test_punch_ins_stop_at_max_takes_with_a_clear_refusal(tmp_path, option, limit):
    """Catches: `/mimesys/record start` making a new file every time it is sent (40 sends, 40 files:
    a director's loop or a stranger fills the disk), or a refusal that is silent."""
    take = tmp_path / "show.mcap"
    sends = limit + 5
    with Running(_show(tmp_path, f"port-takes-{limit}", f"osc://127.0.0.1:0{option}", record=str(take))) as r:
        director = _sender("127.0.0.1")
        try:
            for _ in range(sends):  # each punch-in beside the --record take, which goes on
                director.sendto(_message("/mimesys/record", "start"), ("127.0.0.1", r.port))
                director.sendto(_message("/mimesys/record", "stop"), ("127.0.0.1", r.port))
            # a refused start, then its stop with no punched-in take to end: both answered
            replies = [_reply(director) for _ in range(2 * (sends + 1 - limit))]
            refused = [p[0] for a, p in replies if a == "/mimesys/error" and "record start refused" in p[0]]
            assert len(refused) == sends + 1 - limit and all(f"max_takes={limit}" in p for p in refused), replies
            assert all("record start refused" in p[0] or "no punched-in take" in p[0] for _, p in replies), replies

            def state():
                director.sendto(_message("/mimesys/state"), ("127.0.0.1", r.port))
                return json.loads(_reply(director)[1][0])

            st = wait_for(lambda: (s := state())["takes_refused"] == sends + 1 - limit and s, 5)
            assert st and st["takes"] == limit
        finally:
            director.close()
    made = {p for p in os.listdir(tmp_path) if p.endswith(".mcap")}
    assert made == {"show.mcap"} | {f"show-{k:03d}.mcap" for k in range(2, limit + 1)}
    assert r.stats.recording["takes_refused"] == sends + 1 - limit
    assert sum("record start refused" in w for w in r.stats.warnings) == 1  # said once, counted always
