"""The studio's journey: the README's "On air" commands, run as real `mimesys` processes. A show on
the Frog at the default 1280x720 (more than this machine draws at 30 frames/s, so it drops slots)
records key+fill, a proxy and the take; the files must keep the show's time and carry its
timecode, a render of the take must too, and a full disk under the key+fill recording must stop that
file alone, cleanly, with the show going on.

What is read back is what a studio reads: the files through PyAV (frames, times, the tmcd track's
timecode), the take through the `mcap` library, `/mimesys/state` over OSC, the process's output.
Timecodes are checked with arithmetic written here (30 frames/s, non-drop), not the project's.
"""

from __future__ import annotations

import json
import os
import re
import socket

import pytest

from tests.diskfull import fill, small_disk
from tests.journeys.journey import Perform, read_take, readme_commands, wait_for, wired

pytestmark = [pytest.mark.slow]
av = pytest.importorskip("av")
pytest.importorskip("mcap")

SECTION = "On air: files in real time, timecode"
SHOW, RENDER = "perform frog", "render frog show.mcap"
FPS = 30
SECONDS = 10


def command(marker: str) -> str:
    found = [c for c in readme_commands(SECTION) if marker in c]
    assert len(found) == 1, f"README {SECTION!r}: {len(found)} commands with {marker!r}: {found}"
    return found[0]


def movie(path) -> dict:
    """A movie as a player reads it: decoded frames' times (s), the duration, the timecode tracks."""
    with av.open(str(path)) as c:
        vs = c.streams.video[0]
        times = [float(f.pts * vs.time_base) for f in c.decode(vs)]
        return {"times": times, "duration": c.duration / 1e6 if c.duration else None,
                "timecode": [dict(s.metadata).get("timecode") for s in c.streams],
                "tmcd": [s.type for s in c.streams].count("data")}


def tc_frames(text: str) -> int:
    """HH:MM:SS:FF at 30 frames/s non-drop as a frame count."""
    h, m, s, f = (int(x) for x in re.split("[:;]", text))
    return ((h * 60 + m) * 60 + s) * FPS + f


def check_real_time(path, slots: int, first_tc: str) -> dict:
    """One frame per slot, evenly spaced, lasting the show's time within a frame, at its timecode."""
    got = movie(path)
    times = got["times"]
    assert len(times) == slots, f"{path}: {len(times)} frames for {slots} slots"
    assert times[0] == 0.0
    steps = {round(b - a, 6) for a, b in zip(times, times[1:])}
    assert steps == {round(1 / FPS, 6)}, f"{path}: frame times step by {sorted(steps)[:5]}"
    end = times[-1] + 1 / FPS
    assert abs(end - SECONDS) <= 1 / FPS + 1e-6, f"{path}: {end:.3f} s for a {SECONDS} s show"
    assert abs(got["duration"] - SECONDS) <= 1 / FPS + 1e-6, got["duration"]
    assert got["tmcd"] == 1 and set(got["timecode"]) == {first_tc}, got["timecode"]
    return got


def test_readme_on_air_commands_are_run_by_a_journey():
    """Catches: an on-air command added to the README that no journey runs."""
    commands = readme_commands(SECTION)
    assert commands and all(SHOW in c or RENDER in c for c in commands), commands
    command(SHOW), command(RENDER)


def test_a_dropping_show_writes_files_of_its_own_length_with_the_takes_timecode(tmp_path):
    """Catches: files that count only the pictures the machine managed (an 8 s show as a 1.5 s mp4),
    repeats that shift the pictures against the take, a movie without its timecode track or with one
    that is not the take's, and `render TAKE` covering only the recorded frames or another rate."""
    argv = wired(command(SHOW), {"--output preview://": f"--duration {SECONDS} --quiet --stats show.json",
                                 "--timecode 10:00:00:00": "--timecode 10:00:00:00 --fps 30"})
    with Perform(argv, tmp_path) as show:
        assert show.wait(300) == 0, "\n".join(show.err[-20:])
    stats = json.loads((tmp_path / "show.json").read_text())
    slots = SECONDS * FPS
    assert stats["slots"] == slots and stats["frames"] + stats["dropped"] == slots
    assert stats["dropped"] > 0, "the show kept up: this test needs one that drops slots"
    take = read_take(tmp_path / "show.mcap")
    frames = [f for _, f in take["frames"]]
    assert len(frames) == stats["frames"]
    first_tc, last_tc = frames[0]["tc"], frames[-1]["tc"]
    assert first_tc == "10:00:00:00" and frames[0]["frame"] == 0
    for f in frames:  # every recorded frame's timecode is its slot's
        assert tc_frames(f["tc"]) - tc_frames(first_tc) == f["frame"]
    for name in ("fill-key.mov", "program.mp4"):
        check_real_time(tmp_path / name, slots, first_tc)
        out = next(o for o in stats["outputs"] if o["url"].endswith(name))
        assert out["frames"] + out["repeated"] == slots and out["repeated"] >= stats["dropped"]
    assert f"{slots} frames, " in show.out and "repeated" in show.out

    render = wired(command(RENDER), {"--output keyfill://again.mov": "--size 640x360 --output keyfill://again.mov"})
    with Perform(render, tmp_path) as r:
        assert r.wait(600) == 0, "\n".join(r.err[-20:])
    for name in ("again.mov", "again.mp4"):
        got = check_real_time(tmp_path / name, slots, first_tc)
        last = tc_frames(first_tc) + len(got["times"]) - 1  # the file's last frame's timecode
        assert last == tc_frames(first_tc) + slots - 1
        # the take's last frame message sits at its slot in the file; the take's end names the last slot
        assert tc_frames(last_tc) == tc_frames(first_tc) + frames[-1]["frame"] <= last
    end = [m for _, m in take["end"]]
    assert len(end) == 1 and end[0]["slots"] == slots and tc_frames(end[0]["timecode"]) == last


FRAGMENT = 400_000  # bytes: about a second of 320x240 ProRes 4444 of the Frog


def size(path) -> int:
    try:
        return os.path.getsize(path)
    except OSError:
        return 0


class State:
    """/mimesys/state from the show's control port."""

    def __init__(self, port: int):
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(0.5)

    def get(self) -> dict:
        from pythonosc.osc_message import OscMessage
        from pythonosc.osc_message_builder import OscMessageBuilder

        self.sock.sendto(OscMessageBuilder("/mimesys/state").build().dgram, ("127.0.0.1", self.port))
        try:
            m = OscMessage(self.sock.recv(65536))
        except OSError:
            return {}
        return json.loads(m.params[0]) if m.address == "/mimesys/state" else {}

    def close(self) -> None:
        self.sock.close()


@pytest.mark.devices
def test_a_full_disk_stops_only_the_key_fill_file_which_stays_readable(tmp_path):
    """Catches: a full disk under keyfill:// that stops or stalls the show, takes the other outputs and
    the take with it, leaves a movie with no index (a torn moov: unplayable), goes unreported until
    the end, or ends with exit status 0."""
    pytest.importorskip("pythonosc")
    with small_disk(tmp_path / "disk", "32m") as disk:
        argv = wired(command(SHOW), {"--output keyfill://fill-key.mov": f"--output keyfill://{disk}/fill-key.mov",
                                     "--output preview://": "--duration 30 --quiet --size 320x240 "
                                                            "--control osc://127.0.0.1:0"})
        with Perform(argv, tmp_path) as show:
            port = int(re.search(r"control osc://127\.0\.0\.1:(\d+)", show.line("perform: frog")).group(1))
            state = State(port)
            try:
                show.until(lambda: size(disk / "fill-key.mov.partial") > 2 * FRAGMENT, 120,
                           what="two fragments of key+fill on the small disk")
                before = wait_for(lambda: (s := state.get()) and s.get("frames", 0) > 0 and s, 10)
                fill(disk)
                failed = wait_for(lambda: (s := state.get()) and s.get("output_error") and s, 30)
                assert failed, "the show does not say the key+fill output failed:\n" + "\n".join(show.err[-10:])
                assert "keyfill://" in failed["output_error"] and "No space left" in failed["output_error"]
                errors = {o["url"].split("/")[-1]: o["error"] for o in failed["outputs"]}
                assert errors["fill-key.mov"] and errors["program.mp4"] is None
                # the show goes on at its pace: as many of its slots drawn after the failure as before
                after = wait_for(lambda: (s := state.get()) and s.get("frame", 0) >= failed["frame"] + 90 and s, 60)
                assert after, "the show stalled after the disk filled"
                rate_before = before["frames"] / (before["frame"] + 1)
                rate_after = (after["frames"] - failed["frames"]) / (after["frame"] - failed["frame"])
                assert rate_after >= 0.5 * rate_before, (rate_before, rate_after)
                assert show.wait(120) == 2
            finally:
                state.close()
        errors = [ln for ln in show.err if ln.startswith("mimesys perform: error:")]
        assert len(errors) == 1 and "keyfill://" in errors[0] and "No space left on device" in errors[0], show.err[-5:]
        assert any(ln.startswith("perform: output keyfill://") and "goes on without it" in ln for ln in show.err)
        kept = disk / "fill-key.mov"
        assert f"kept {kept}: 0.0–" in show.out and "up to a write error" in show.out, show.out
        got = movie(kept)  # a clean movie: it opens and decodes to its end, at the show's rate, from 0
        times = got["times"]
        assert len(times) >= FPS and times[0] == 0.0
        assert {round(b - a, 6) for a, b in zip(times, times[1:])} == {round(1 / FPS, 6)}
        assert got["tmcd"] == 1 and got["timecode"][0] == "10:00:00:00"
    program = movie(tmp_path / "program.mp4")  # the other output went on to the end of the show
    assert len(program["times"]) == 30 * FPS
    take = read_take(tmp_path / "show.mcap")
    assert take["frames"][-1][1]["frame"] > after["frame"] - FPS
