"""The puppeteer's journey: the README's "Performing live" commands, run verbatim as real `mimesys`
processes, with wire-level devices where the README names hardware (a 5DT glove on a pty writing
real 5DT bytes, a face tracker sending VMC over UDP, a nanoKONTROL2 as a JACK MIDI port of that
name) and outputs in a temporary directory where it names a window. Ended with Ctrl-C, as a
performer ends a show.

What a performer must be able to trust: the devices that move the character are the ones named on
the command line (a simulated performer never moves it by itself), the start-up line says which
devices are real, and nothing moves when nothing is sent.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from tests.journeys.journey import Perform, read_take, readme_commands, take_info, wired

pytestmark = [pytest.mark.slow, pytest.mark.devices]
pytest.importorskip("serial")
pytest.importorskip("mcap")
pytest.importorskip("pythonosc")

SECTION = "Performing live"
HEAD = ["head_turn_l", "head_turn_r", "head_nod", "head_up", "head_tilt_l", "head_tilt_r"]
# the one command of the section each journey runs: found by a phrase only it has
ANYWHERE, PUPPETEER, REHEARSAL, PHONE = "--duration 10", "--stats show.json", "--sim --drop face", "livelink://"


def command(marker: str) -> str:
    found = [c for c in readme_commands(SECTION) if marker in c]
    assert len(found) == 1, f"README {SECTION!r}: {len(found)} commands with {marker!r}: {found}"
    return found[0]


def weights_of(take: dict, name: str) -> np.ndarray:
    return np.array([f["weights"][name] for _, f in take["frames"]])


def recorded(tmp_path, alias: str, take: str = "show.mcap") -> int:
    """Samples of `alias` in the take being written so far (`mimesys take info`)."""
    return take_info(tmp_path / take).get("devices", {}).get(alias, {}).get("samples", 0)


def last_frame(directory) -> int:
    """The highest frame number among the PNGs written so far (a busy encoder skips some numbers)."""
    names = [p for p in os.listdir(directory) if p.startswith("frame_") and p.endswith(".png")] \
        if os.path.isdir(directory) else []
    return max((int(p[6:-4]) for p in names), default=-1)


def glove(tmp_path):
    from devices.sim.serial import PtyDevice

    link = str(tmp_path / "ttyUSB0")
    return link, PtyDevice("5dt", link, rate=100, seed=7)


def test_every_command_of_the_puppeteers_section_is_run_by_a_journey():
    """Catches: a README command added to the puppeteer's section that no journey runs (so nobody
    knows whether it does what the README says)."""
    commands = readme_commands(SECTION)
    claimed = [c for c in commands if any(m in c for m in (ANYWHERE, PUPPETEER, REHEARSAL, PHONE))]
    assert commands and claimed == commands, set(commands) - set(claimed)
    assert all(len([c for c in commands if m in c]) == 1 for m in (ANYWHERE, PUPPETEER, REHEARSAL, PHONE))


def test_without_any_input_the_mapping_simulated_performers_run_anywhere(tmp_path):
    """Catches: `mimesys perform frog` (the "runs anywhere" command) losing its simulated performers,
    or a start-up line that does not say they are simulated."""
    with Perform(wired(command(ANYWHERE), {}), tmp_path) as show:
        start = show.line("perform: frog")
        assert show.wait(180) == 0, "\n".join(show.err[-20:])
    for alias in ("glove", "body", "face"):
        assert f"{alias}=sim://" in start and "(sim)" in start
    assert "not running" not in start
    assert f"wrote {tmp_path / 'show.mp4'}" in show.out and (tmp_path / "show.mp4").stat().st_size > 10_000


def test_the_puppeteers_show_runs_the_named_devices_only_and_the_head_rests(tmp_path, jack):
    """Catches: the mapping's simulated body tracker driving the head beside the puppeteer's real
    devices, a named device not driving its motions (glove, VMC face, the desk's pads), or the
    start-up line hiding what runs."""
    from devices.sim.network import UdpPerformer

    mido, env = jack
    link, pty = glove(tmp_path)
    argv = wired(command(PUPPETEER), {"serial:///dev/ttyUSB0": f"serial://{link}",
                                      "vmc://0.0.0.0:39539": "vmc://0.0.0.0:0",   # the port the OS gives
                                      "--output window://": "--output video://show.mp4"})
    desk = mido.open_output("nanoKONTROL2", virtual=True)
    try:
        with pty.start(), Perform(argv, tmp_path, env) as show:
            start = show.line("perform: frog")
            port = show.ports("face")["face"]                       # as the show bound it: the tracker aims there
            with UdpPerformer("face", f"vmc://127.0.0.1:{port}", rate=60, seed=3).start():
                show.until(lambda: recorded(tmp_path, "glove") > 100 and recorded(tmp_path, "face") > 100,
                           what="glove and face samples in the take")
                desk.send(mido.Message("note_on", channel=0, note=37, velocity=100))  # the "happy" pad
                show.until(lambda: recorded(tmp_path, "desk") > 0, what="the pad in the take")
                desk.send(mido.Message("note_off", channel=0, note=37, velocity=0))
                show.until(lambda: recorded(tmp_path, "desk") > 1, what="the pad's release in the take")
                assert show.ctrl_c() == 0, "\n".join(show.err[-20:])
    finally:
        desk.close()
    assert f"glove=serial://{link}?protocol=5dt (real)" in start
    assert f"face=vmc://0.0.0.0:0 (real, listening on 0.0.0.0:{port})" in start
    assert "desk=midi://nanoKONTROL2 (real)" in start and "not running: body (sim://tracker" in start
    resting = next(ln for ln in show.err if "rest at 0" in ln)
    assert all(h in resting for h in HEAD) and sum("rest at 0" in ln for ln in show.err) == 1
    for f in ("show.mcap", "show.json"):
        assert f"wrote {f}" in show.out, show.out
    take = read_take(tmp_path / "show.mcap")
    assert set(take["samples"]) >= {"glove", "face", "desk"} and "body" not in take["samples"]
    for h in HEAD:
        assert not weights_of(take, h).any(), f"{h} moved with no body tracker"
    for name in ("jawOpen", "eyeLookOutLeft", "cheekPuff"):  # glove and face; the face alone
        assert np.ptp(weights_of(take, name)) > 0.05, f"{name} never moved"
    grin = weights_of(take, "mouth_grin")   # only "happy" (pad 37, velocity 100) moves it
    assert grin[0] == 0 and grin.max() == pytest.approx(0.3 * 100 / 127, abs=1e-9)


def test_with_a_pty_glove_only_the_head_does_not_move(tmp_path, jack):
    """Catches: a simulated performer moving the character when only a glove is attached (the
    README's puppeteer command with a real glove and nothing else), or a missing device stopping
    the show."""
    mido, env = jack
    link, pty = glove(tmp_path)
    argv = wired(command(PUPPETEER), {"serial:///dev/ttyUSB0": f"serial://{link}",
                                      "vmc://0.0.0.0:39539": "vmc://0.0.0.0:0",   # the port the OS gives
                                      "--output window://": "--output video://show.mp4"})
    with pty.start(), Perform(argv, tmp_path, env) as show:  # no face sender, no desk port
        show.ports("face")                                    # the face bound, listening, silent
        show.until(lambda: recorded(tmp_path, "glove") > 300, what="3 s of glove in the take")
        assert show.ctrl_c() == 0, "\n".join(show.err[-20:])
    assert any("input desk (midi://nanoKONTROL2) cannot open" in ln for ln in show.err)
    take = read_take(tmp_path / "show.mcap")
    assert len(take["frames"]) > 10
    for h in HEAD:
        assert not weights_of(take, h).any(), f"{h} moved with a glove only"
    assert not weights_of(take, "cheekPuff").any()                    # the face: nobody sent one
    assert np.ptp(weights_of(take, "eyeLookOutLeft")) > 0.05           # the glove's wrist roll


def test_sim_brings_back_the_mapping_simulators_beside_a_real_glove_and_drop_leaves_one_out(tmp_path):
    """Catches: --sim or --drop ignored, or a start-up line that does not say which devices are
    simulated and which are left out."""
    link, pty = glove(tmp_path)
    argv = wired(command(REHEARSAL), {"serial:///dev/ttyUSB0": f"serial://{link}",
                                      "--output window://": "--output png://frames/"})
    with pty.start(), Perform(argv, tmp_path) as show:
        start = show.line("perform: frog")
        show.until(lambda: last_frame(tmp_path / "frames") >= 30, what="30 frames")
        assert show.ctrl_c() == 0, "\n".join(show.err[-20:])
    assert f"glove=serial://{link}?protocol=5dt (real), body=sim://tracker?seed=3 (sim), " \
           "mic=sim://voice?seed=4&rate=60 (sim); not running: face (sim://face?seed=2, --drop)" in start
    resting = next(ln for ln in show.err if "rest at 0" in ln)
    assert "cheekPuff" in resting and "head_nod" not in resting


def test_a_phone_alone_with_no_sender_moves_nothing(tmp_path):
    """Catches: simulated performers (the mapping's glove and body tracker) moving the jaw, head and
    blink of a show whose only device is a phone that sends nothing."""
    from PIL import Image

    argv = wired(command(PHONE), {"livelink://0.0.0.0:11111": "livelink://0.0.0.0:0",   # the port the OS gives
                                  "--output window://": "--output png://frames/"})
    frames = tmp_path / "frames"
    with Perform(argv, tmp_path) as show:
        start = show.line("perform: frog")
        port = show.ports("face")["face"]
        # 150 frames written: at least 5 s of show at 30 frames/s
        show.until(lambda: last_frame(frames) >= 149, 240, what="150 frames")
        assert show.ctrl_c() == 0, "\n".join(show.err[-20:])
    assert f"face=livelink://0.0.0.0:0 (real, listening on 0.0.0.0:{port}); not running: glove (sim://glove" \
        in start
    files = sorted(p for p in os.listdir(frames) if p.endswith(".png"))
    assert len(files) >= 30 and files[-1] >= "frame_000149.png"  # a busy encoder skips some, never the span
    first = np.asarray(Image.open(frames / files[0]))
    moved = [f for f in files if not np.array_equal(np.asarray(Image.open(frames / f)), first)]
    assert not moved, f"{len(moved)} of {len(files)} frames differ from the first: something moved"
