"""MIDI through real JACK MIDI ports (dummy driver), and MIDI files with their timing."""

from __future__ import annotations

import pytest

import devices

pytestmark = pytest.mark.devices


def test_jack_port_cc14_nrpn_notes_bend_program(jack, store, wait):
    mido = jack
    out = mido.open_output("mimesys-desk", virtual=True)
    try:
        with devices.open("midi://mimesys-desk?hires=7", alias="desk", store=store) as dev:
            assert wait(lambda: dev.state.value == "live"), dev.last_error
            M = mido.Message
            for m in (M("control_change", channel=0, control=7, value=100),
                      M("control_change", channel=0, control=39, value=64),
                      M("control_change", channel=1, control=99, value=0),
                      M("control_change", channel=1, control=98, value=5),
                      M("control_change", channel=1, control=6, value=127),
                      M("control_change", channel=1, control=38, value=127),
                      M("note_on", note=36, velocity=127), M("note_off", note=38, velocity=0),
                      M("note_off", channel=1, note=36, velocity=0),
                      M("pitchwheel", channel=2, pitch=-8192), M("program_change", channel=3, program=9)):
                out.send(m)
            assert wait(lambda: store.get("desk.program.4") is not None)
            assert store.get("desk.cc.1.7").value == pytest.approx((100 << 7 | 64) / 16383)
            assert store.get("desk.nrpn.2.5").value == 1.0
            assert store.get("desk.note.1.36").value == 1.0 and store.get("desk.note.1.38").value == 0.0
            assert store.get("desk.note.2.36").value == 0.0  # the same note on channel 2 is another note
            assert store.get("desk.bend.3").value == -1.0 and store.get("desk.program.4").value == 9.0
            assert dev.port_name and "mimesys-desk" in dev.port_name
    finally:
        out.close()


def test_nanokontrol2_factory_layout_on_jack_gives_every_control_a_channel(jack, store, wait):
    """Bug: CC 32-63 were paired with CC 0-31 as 14-bit LSBs, so a factory nanoKONTROL2's Solo and
    Mute buttons moved its faders and knobs instead of appearing."""
    from devices.sim.network import NANOKONTROL2

    mido = jack
    out = mido.open_output("nanoKONTROL2 MIDI 1", virtual=True)
    try:
        with devices.open("midi://nanoKONTROL2", alias="desk", store=store) as dev:
            assert wait(lambda: dev.state.value == "live"), dev.last_error
            # every control once, in the order a performer might touch them: a fader to a value of
            # its own, a button pressed (127); the last message is a known one to wait for
            want = {}
            for k, (name, cc) in enumerate(NANOKONTROL2.items()):
                value = 10 + k if name.startswith(("slider", "knob")) else 127
                out.send(mido.Message("control_change", channel=0, control=cc, value=value))
                want[f"desk.cc.1.{cc}"] = value / 127
            out.send(mido.Message("control_change", channel=15, control=127, value=1))
            assert wait(lambda: store.get("desk.cc.16.127") is not None)
            got = {c: store.get(c).value for c in store.channels() if c != "desk.cc.16.127"}
            assert got == want and len(got) == len(NANOKONTROL2) == 51
            assert dev.counters.samples == 52 and dev.decoder.errors == 0
    finally:
        out.close()


def test_jack_port_unplug_replug(jack, store, wait):
    """Catches: a desk unplugged mid-show that still reads live (its faders frozen, not released), or one
    plugged back in that is never reopened (or reopened without its messages reaching the store).

    Waits on conditions only: JACK makes a new connection part of its graph a cycle or more after the
    port opens, so a desk's first message may precede it; like a performer moving a fader, the desk
    sends until the value arrives (each value once, to count what arrived)."""
    mido = jack
    out = mido.open_output("mimesys-replug", virtual=True)
    dev = devices.open("midi://mimesys-replug?check=0.1&retry_max=0.2", alias="desk", store=store)

    def arrives(value):  # the desk sends CC 1 = value every 50 ms until the store has it
        def sent_and_stored():
            e = store.get("desk.cc.1.1")
            if e is not None and e.value == value / 127:
                return True
            out.send(mido.Message("control_change", channel=0, control=1, value=value))
            return False
        return wait(sent_and_stored, timeout=20, interval=0.05)

    try:
        assert wait(lambda: dev.state.value == "live", timeout=20), dev.last_error
        assert arrives(64)
        out.close()
        assert wait(lambda: dev.state.value == "lost", timeout=20)
        assert store.snapshot().stale("desk.cc.1.1") and store.get("desk.cc.1.1").value == 64 / 127
        out = mido.open_output("mimesys-replug", virtual=True)
        assert wait(lambda: dev.state.value == "live" and dev.counters.reconnects >= 1, timeout=20), dev.last_error
        assert arrives(127)
        assert not store.snapshot().stale("desk.cc.1.1") and dev.counters.parse_errors == 0
    finally:
        dev.close()
        out.close()


def test_midifile_plays_with_its_timing(tmp_path, store, wait):
    mido = pytest.importorskip("mido")
    mf = mido.MidiFile(ticks_per_beat=480)
    track = mido.MidiTrack()
    mf.tracks.append(track)
    track.append(mido.MetaMessage("set_tempo", tempo=500000, time=0))  # 120 bpm: 480 ticks = 0.5 s
    track.append(mido.Message("note_on", note=60, velocity=100, time=0))
    track.append(mido.Message("control_change", control=1, value=64, time=48))  # 0.05 s
    track.append(mido.Message("note_off", note=60, velocity=0, time=48))
    path = str(tmp_path / "t.mid")
    mf.save(path)
    got = []
    dev = devices.make(f"midifile://{path}?speed=1", alias="mf", store=store)
    dev.subscribe(lambda alias, samples: got.extend((s.channel, s.value, s.host_ns) for s in samples))
    dev.open()
    assert dev.wait_ended(30)
    assert [(c, round(v, 3)) for c, v, _ in got] == [("note.1.60", round(100 / 127, 3)), ("cc.1.1", round(64 / 127, 3)),
                                                      ("note.1.60", 0.0)]
    # never early: each message no sooner than its time in the file after the pass started (the device's
    # own stamp of that start, `t0`, and of each message), however late a loaded machine makes any of them
    # (gaps between messages would not do: a late first message shortens the next gap); lateness is the
    # virtual-clock test's below
    early_ns = [dev.t0 + round(due * 1e9) - stamp for due, (_, _, stamp) in zip((0.0, 0.05, 0.1), got)]
    assert max(early_ns) <= 1_000_000, early_ns  # 1 ms: the clock's rounding, not a schedule
    fast = devices.open(f"midifile://{path}?speed=0", alias="mf2", store=store)
    assert fast.wait_ended(10) and fast.counters.samples == 3


class VirtualClock:
    """A clock that moves only when the device waits on it, each wait `late_ns` longer than asked
    (a loaded machine's oversleep), so lateness can be measured exactly, not on the wall clock."""

    def __init__(self, late_ns: int) -> None:
        self.now = 10**12
        self.late_ns = late_ns

    def __call__(self) -> int:
        return self.now

    def sleep(self, seconds: float) -> bool:
        self.now += round(seconds * 1e9) + self.late_ns
        return False


@pytest.mark.parametrize("speed", [1.0, 2.0])
def test_midifile_lateness_does_not_add_up(tmp_path, speed):
    """Bug: each pass of a looped file was scheduled from when the last one finished, so every
    wait's oversleep added up (a long show drifts off its music); each event must be due at its
    own time from the pass's start, and a pass one file length after the one before."""
    mido = pytest.importorskip("mido")
    mf = mido.MidiFile(ticks_per_beat=480)
    track = mido.MidiTrack()
    mf.tracks.append(track)
    track.append(mido.MetaMessage("set_tempo", tempo=500000, time=0))  # 480 ticks = 0.5 s
    for k, dt in enumerate([0, 48, 48, 336]):  # at 0, 0.05, 0.1 and 0.45 s (a wait over 0.1 s: in chunks)
        track.append(mido.Message("control_change", control=1, value=k, time=dt))
    track.append(mido.MetaMessage("end_of_track", time=240))  # the pass lasts 0.7 s
    path = str(tmp_path / "loop.mid")
    mf.save(path)
    dev = devices.make(f"midifile://{path}?speed={speed}&loop=1", alias="mf")
    clock = VirtualClock(late_ns=3_000_000)
    dev._clock, dev._sleep = clock, clock.sleep
    dev._connect()
    t0 = clock.now
    stamps = []
    while len(stamps) < 12:  # three passes
        stamps += [s.host_ns for s in dev._read()]
    due = [t0 + round((p * 0.7 + t) / speed * 1e9) for p in range(3) for t in (0, 0.05, 0.1, 0.45)]
    lateness = [s - d for s, d in zip(stamps, due)]
    assert lateness[0] == 0 and max(lateness) <= 3_000_000  # at most one oversleep late, never more
    assert min(lateness) >= 0  # never early
