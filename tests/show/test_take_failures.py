"""A show's take when the disk fails: "not recording" everywhere the show reports, and never a stall."""

from __future__ import annotations

import io
import os
import threading
import time

import pytest

from tests.diskfull import fill, small_disk, wait_for
from tests.helpers import random_library, sphere

pytest.importorskip("mcap")

from runtime.show.loop import Show  # noqa: E402
from runtime.show.mapping import parse_mapping  # noqa: E402

MAPPING = """
[devices]
glove = "sim://glove?seed=3&rate=240"

[[motion]]
name = "m0"
input = "glove.thumb"
"""


def _show(**kw) -> Show:
    mesh = sphere(2, colors=False)
    lib = random_library(mesh, n_motions=2, seed=2, normals=False)
    m = parse_mapping(MAPPING, lib.names)
    return Show(mesh, lib, m, inputs=m.devices, outputs=[], fps=30, live_line=False, **kw)


class Running:
    def __init__(self, show: Show):
        self.show = show.start()
        self.frames = 0
        show.on_frame.append(lambda f: setattr(self, "frames", self.frames + 1))
        self.thread = threading.Thread(target=show.run, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.show.stop()
        self.thread.join(30)
        self.stats = self.show.close()


def test_a_failed_take_reads_not_recording_in_the_status_line_the_monitor_and_the_state(tmp_path):
    """Catches: a take that failed on a full disk still shown as recording (the status line, the
    monitor, /mimesys/state), and its failure missing from what the show ends with."""
    from runtime.show.monitor import monitor_lines
    from runtime.show.stats import LiveLine

    with small_disk(tmp_path / "disk") as disk:
        take = str(disk / "show.mcap")
        with Running(_show(record=take)) as r:
            show = r.show
            assert wait_for(lambda: show.record_status() == f"rec {take}", 10)
            assert wait_for(lambda: os.path.getsize(take) > 3000, 20)
            filler = fill(disk)
            assert wait_for(lambda: show.record_status().startswith("NOT RECORDING"), 10)
            assert show.record_status() == "NOT RECORDING (No space left on device)"
            line = LiveLine(stream=io.StringIO(), enabled=True)
            text = line.render(show.stats, show.devices, show.names, show.pipeline.evaluate(show.store.snapshot()),
                               time.monotonic(), show.record_status())
            assert text.startswith("NOT RECORDING (No space left on device) | ")
            assert any("take" in ln and "NOT RECORDING" in ln for ln in monitor_lines(show))
            state = show._record_state()
            assert state["recording"] is None and "No space left on device" in state["record_error"]
            frames = r.frames
            assert wait_for(lambda: r.frames > frames + 15, 10)  # the show goes on
        os.unlink(filler)
    assert len(show.record_failures) == 1 and show.record_failures[0].startswith(f"recording to {take} failed at ")
    assert r.stats.to_json()["recording"]["takes"][0]["error"] == "No space left on device"


def test_a_punch_out_never_waits_on_the_disk(tmp_path, monkeypatch):
    """Catches: `/mimesys/record stop` finishing the take on the render thread, so a slow or hung disk
    (here: fsync that does not return) freezes the character until the disk answers."""
    release, blocked = threading.Event(), threading.Event()
    real_fsync = os.fsync

    def hung_fsync(fd):
        blocked.set()
        release.wait(30)
        real_fsync(fd)

    take = tmp_path / "show.mcap"
    with Running(_show(record=str(take))) as r:
        try:
            r.show.commands.put(("record", "start"))  # punch in beside the --record take
            assert wait_for(lambda: r.show.punch is not None, 10)
            monkeypatch.setattr(os, "fsync", hung_fsync)
            assert blocked.wait(10)  # a recorder's thread is stuck in the disk
            r.show.commands.put(("record", "stop"))
            frames = r.frames
            assert wait_for(lambda: r.frames > frames + 30, 10), "the show froze on the punch-out"
            assert r.show.punch is None and r.show.recorder is not None  # --record's take goes on
        finally:
            release.set()
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert not r.show.record_failures and [p["complete"] for p in r.show.recorded] == [True, True]
