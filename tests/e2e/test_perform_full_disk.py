"""`mimesys perform --record` onto a disk that fills up mid-show, in a real process, as a user runs it."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from tests.diskfull import fill, small_disk, wait_for
from tests.show.rig_dirs import make_rig

pytest.importorskip("mcap")
pytest.importorskip("pythonosc")
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

MAPPING = """
[devices]
glove = "sim://glove?seed=1&rate=240"

[[motion]]
name = "m0"
input = "glove.thumb"

[[motion]]
name = "m1"
input = "glove.index"
"""


class Director:
    """Asks a running show for /mimesys/state over its control port."""

    def __init__(self, port: int):
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(0.5)

    def state(self) -> dict | None:
        from pythonosc.osc_message import OscMessage
        from pythonosc.osc_message_builder import OscMessageBuilder

        self.sock.sendto(OscMessageBuilder("/mimesys/state").build().dgram, ("127.0.0.1", self.port))
        try:
            data, _ = self.sock.recvfrom(65536)
        except socket.timeout:
            return None
        m = OscMessage(data)
        return json.loads(m.params[0]) if m.address == "/mimesys/state" else None

    def close(self):
        self.sock.close()


def _frames(path: str) -> list[int]:
    """The frame indices of a take's /mimesys/weights messages, read with the mcap library's reader."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [json.loads(m.data)["frame"] for *_, m in make_reader(f).iter_messages(topics=["/mimesys/weights"])]


def test_perform_record_on_a_full_disk_reports_at_once_keeps_the_take_and_exits_non_zero(tmp_path):
    """Catches: a show that goes on saying "recording" on a full disk, a take torn at the failure (or
    written on past it), a show that stalls on the disk, no take once the disk has room again, and the
    CLI printing "wrote take.mcap" and exiting 0."""
    rig = make_rig(tmp_path / "ball", mapping=MAPPING)
    stats = tmp_path / "stats.json"
    with small_disk(tmp_path / "disk") as disk, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))  # the show's weight output goes here (kept bound: nobody else gets the port)
        take = str(disk / "take.mcap")
        env = dict(os.environ, PYTHONPATH=ROOT)
        proc = subprocess.Popen([sys.executable, "-m", "runtime.cli", "perform", str(rig), "--quiet", "--fps", "30",
                                 "--output", f"vmc://127.0.0.1:{rx.getsockname()[1]}", "--record", take,
                                 "--control", "osc://127.0.0.1:0", "--stats", str(stats)],
                                cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
        reader.start()
        director = None
        try:
            started = wait_for(lambda: [m for ln in lines if (m := re.search(r"control osc://[\d.]+:(\d+)", ln))], 60)
            assert started, lines
            director = Director(int(started[0].group(1)))
            assert wait_for(lambda: (s := director.state()) and s["recording"] == take and s["frames"] > 30, 30)
            assert wait_for(lambda: os.path.getsize(take) > 3000, 30)  # chunks on disk

            filler = fill(disk)
            filled = time.monotonic()
            seen = wait_for(lambda: (s := director.state()) and s["recording"] is None and s, 10)
            noticed = time.monotonic() - filled
            assert seen, "the show still says it is recording on a full disk"
            assert seen["record_error"].startswith(f"recording to {take} failed at ")
            assert "No space left on device" in seen["record_error"]
            # the show's own clock: reported in the frame after the write error (1 s flushes: the error
            # itself comes at the next flush after the disk filled)
            assert 0 <= seen["t"] - seen["record_failed_at"] < 1.0, seen
            assert noticed < 5.0
            assert any("failed at" in ln and "not recording" in ln for ln in lines)  # and on stderr, at once
            assert wait_for(lambda: director.state()["frames"] > seen["frames"] + 30, 20)  # the show goes on
            kept = _frames(take)  # readable by the mcap library while the show runs: ended, not torn
            assert kept and kept == list(range(kept[0], kept[0] + len(kept)))

            os.unlink(filler)  # the disk has room again: a continuation take starts
            cont = str(disk / "take.1.mcap")
            assert wait_for(lambda: (s := director.state()) and s["recording"] == cont, 10)
            assert wait_for(lambda: os.path.exists(cont) and os.path.getsize(cont) > 3000, 20)
            proc.send_signal(signal.SIGINT)
            proc.wait(60)
            reader.join(10)
            out = proc.stdout.read()
        finally:
            if director is not None:
                director.close()
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 2, (out, lines)
        error = lines[-1]
        assert error.startswith(f"mimesys perform: error: recording to {take} failed at "), lines[-3:]
        assert "No space left on device; the take holds 0.0–" in error and f"continued in {cont}" in error
        assert f"kept {take}: 0.0–" in out and f"wrote {cont}" in out and f"wrote {take}\n" not in out
        assert _frames(take) == kept  # nothing written into it after the failure
        later = _frames(cont)
        assert later[0] > kept[-1] and later == list(range(later[0], later[0] + len(later)))
        from devices.take import read_take

        assert read_take(cont).topics["/mimesys/show"]  # the continuation starts with the show's set-up
    s = json.loads(stats.read_text())
    assert [p["path"] for p in s["recording"]["takes"]] == [take, cont] and s["recording"]["failures"]
