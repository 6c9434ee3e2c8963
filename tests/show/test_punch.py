"""Punch-ins during a show: beside --record's take, named STEM-NNN.mcap, in --take-dir; what cannot be
done is answered, never silently ignored."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from tests.helpers import random_library, sphere

pytest.importorskip("mcap")
pytest.importorskip("pythonosc")

from devices import oscwire  # noqa: E402
from runtime.show.loop import Show  # noqa: E402
from runtime.show.mapping import parse_mapping  # noqa: E402

MAPPING = '[devices]\nglove = "sim://glove?seed=3&rate=120"\n[[motion]]\nname = "m0"\ninput = "glove.thumb"\n'


def wait_for(pred, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not pred():
        time.sleep(0.02)
    return bool(pred())


def _reply(sock) -> tuple[str, list]:
    from pythonosc.osc_message import OscMessage

    m = OscMessage(sock.recvfrom(65536)[0])
    return m.address, m.params


@pytest.mark.parametrize("record", [None, "main.mcap"])
def test_punch_ins_go_to_the_take_dir_and_what_cannot_be_done_is_answered(tmp_path, record):
    """Catches: a punch-in path in the working directory instead of --take-dir, a second start or a stop
    with nothing punched in passing silently, or a stop that ends --record's take."""
    mesh = sphere(2, colors=False)
    lib = random_library(mesh, n_motions=2, seed=2, normals=False)
    m = parse_mapping(MAPPING, lib.names)
    takes = tmp_path / "takes"
    takes.mkdir()
    show = Show(mesh, lib, m, inputs=m.devices, outputs=[], fps=30, live_line=False, control="osc://127.0.0.1:0",
                record=str(tmp_path / record) if record else None, take_dir=str(takes)).start()
    runner = threading.Thread(target=show.run, daemon=True)
    runner.start()
    director = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    director.settimeout(5)
    port = show.control.address

    def send(action: str) -> None:
        director.sendto(oscwire.message("/mimesys/record", action), port)

    try:
        send("stop")                                   # nothing punched in
        address, (text,) = _reply(director)
        assert address == "/mimesys/error" and "no punched-in take" in text
        assert (f"{tmp_path / record}, from --record, runs until the show ends" in text) if record else True
        send("start")
        first = takes / ("main-002.mcap" if record else "take-001.mcap")
        assert wait_for(lambda: show.punch is not None and show.punch.path == str(first))
        send("start")                                  # already punched in
        address, (text,) = _reply(director)
        assert address == "/mimesys/error" and f"already recording {first}" in text
        send("stop")
        assert wait_for(lambda: show.punch is None)
        assert (show.recorder is not None) == bool(record)  # --record's take goes on
    finally:
        director.close()
        show.stop()
        runner.join(10)
        show.close()
    written = sorted(p["path"] for p in show.recorded if p["complete"])
    assert written == sorted([str(first)] + ([str(tmp_path / record)] if record else []))
