"""Calibration of any entry: channel spans for entries that combine devices and for [auto] ARKit entries, entry
ranges for the others, warnings for a rest outside the range and a direction that flips, profiles of both."""

from __future__ import annotations

import numpy as np
import pytest

from devices.base import ChannelStore, Sample
from runtime.errors import MimesysError
from runtime.show.calibrate import analyse, apply_profile, plan, write_calibration
from runtime.show.mapping import parse_mapping

NAMES = ["jawOpen", "smile", "turn_l", "turn_r", "look", "mouthSmileLeft", "solo", "both"]
TEXT = """\
# the test's mapping: comments stay
[devices]
glove = "serial:///dev/null?protocol=5dt"
body = "serial:///dev/null?protocol=fastrak"
face = "vmc://127.0.0.1:1"

[auto]
face = "arkit"

[[motion]]
name = "jawOpen"
input = "max(glove.thumb, face.jawOpen)"   # two performers, one range
range = [0.1, 0.85]

[[motion]]
name = "turn_l"
input = "body.s1.yaw"
range = [3, 30]

[[motion]]
name = "turn_r"
input = "body.s1.yaw"
range = [-3, -30]

[[motion]]
name = "look"
input = "max(glove.roll, 90 + 90 * face.eyeLookOutLeft)"
range = [100, 150]

[[motion]]
name = "solo"
input = "glove.index"

[[motion]]
name = "both"
input = "glove.thumb * 2"                  # reads a channel that gets a span: measured through it
"""


class Frames:
    """Snapshots of a store fed frame by frame on a virtual clock (60 frames a second)."""

    def __init__(self):
        self.t = [0]
        self.store = ChannelStore(clock=lambda: self.t[0], stamp=True)
        for a in ("glove", "body", "face"):
            self.store.set_stale_after(a, None)

    def take(self, frames: list[dict]) -> list:
        out = []
        for values in frames:
            self.t[0] += 16_666_667
            by_alias: dict = {}
            for name, v in values.items():
                alias, _, ch = name.partition(".")
                by_alias.setdefault(alias, []).append(Sample(ch, v, self.t[0]))
            for alias, samples in by_alias.items():
                self.store.update(alias, samples)
            self.t[0] += 1
            out.append(self.store.snapshot())
        return out


def mapping(text=TEXT):
    return parse_mapping(text, NAMES, source="m.toml")


def test_plan_puts_combined_and_auto_channels_on_the_channel_and_the_rest_on_entries():
    """Catches: 'no [[motion]] entry reads only glove' on a rig whose entries read max(glove.x, face.y), [auto]
    entries left out of a face's calibration, and an angle read with another device calibrated as a 0..1
    span (it is listed instead)."""
    m = mapping()
    glove = plan(m, {"glove"})
    assert [m.entries[i].name for i in glove.entries] == ["solo", "both"]
    assert glove.channels == ["glove.thumb"]
    assert len(glove.skipped) == 1 and glove.skipped[0].startswith("glove.roll (an angle or a position)")
    face = plan(m, {"face"})
    assert face.entries == [] and {"face.jawOpen", "face.mouthSmileLeft", "face.eyeLookOutLeft"} <= set(face.channels)
    assert [m.entries[i].name for i in plan(m, {"body"}).entries] == ["turn_l", "turn_r"]


def test_channel_spans_and_entry_ranges_through_them():
    """Catches: the glove's span written into the shared entry's range (it would re-map the face too), a
    span that misses the rest phase, and an entry reading the same channel measured on the raw value (it would
    be calibrated twice over once the span applies)."""
    m = mapping()
    f = Frames()
    rest = f.take([{"glove.thumb": 0.2, "glove.index": 0.1, "glove.roll": 90.0}] * 30)
    sweep = [0.2 + 0.5 * (0.5 - 0.5 * np.cos(k / 7)) for k in range(120)]
    span = f.take([{"glove.thumb": v, "glove.index": 0.1 + 0.8 * (v - 0.2) / 0.5, "glove.roll": 90.0} for v in sweep])
    got = analyse(m, {"glove"}, rest, span)
    assert got.channels == {"glove": {"thumb": (0.2, round(max(sweep), 4))}}
    assert got.ranges["solo"] == (0.1, pytest.approx(0.9, abs=2e-3))
    lo, hi = got.ranges["both"]                           # 2 * (thumb - 0.2) / 0.5: 0 .. 2, not 0.4 .. 1.4
    assert lo == pytest.approx(0.0, abs=1e-4) and hi == pytest.approx(2.0, abs=2e-3)
    assert "jawOpen" not in got.ranges and got.warnings == []


def test_auto_arkit_channels_get_spans_from_a_live_capture():
    """Catches in-show /mimesys/calibrate/face reporting 'face did not move' while jawOpen moved 0.2 -> 0.77:
    the [auto] entries' channels are calibrated, channels that never moved are left alone."""
    m = mapping()
    f = Frames()
    span = f.take([{"face.jawOpen": 0.2 + 0.57 * k / 50, "face.mouthSmileLeft": 0.3 + 0.3 * k / 50,
                    "face.cheekPuff": 0.1} for k in range(51)])
    got = analyse(m, {"face"}, [], span)      # mouthSmileLeft is read by its [auto] entry alone
    assert got.channels == {"face": {"jawOpen": (0.2, 0.77), "mouthSmileLeft": (0.3, 0.6)}} and got.ranges == {}


def test_a_rest_outside_the_range_and_a_flipped_tracker_direction_are_warned_about():
    """Catches a tracker whose rest moved getting a reversed range with no warning (the motion would run
    backwards), and a rest outside what the range phase reached passing in silence."""
    m = mapping()
    f = Frames()
    # the thumb rests below what it reaches later; the head rested turned 20 degrees to the left, then only turned right of that during the range phase
    import math

    def yaw(deg):
        a = math.radians(deg) / 2
        return {"body.s1.qw": math.cos(a), "body.s1.qx": 0.0, "body.s1.qy": 0.0, "body.s1.qz": math.sin(a)}

    rest = f.take([{**yaw(20.0), "glove.thumb": 0.05}] * 20)
    span = f.take([{**yaw(v), "glove.thumb": 0.3 + 0.4 * abs(np.sin(k / 5))} for k, v in
                   enumerate(np.linspace(10.0, -25.0, 60))])
    body = analyse(m, {"body"}, rest, span)
    assert "turn_l" not in body.ranges                               # would be [20, 10]: runs the other way
    assert any(w.startswith("turn_l:") and "other way" in w for w in body.warnings)
    assert body.ranges["turn_r"] == (pytest.approx(20.0, abs=1e-3), pytest.approx(-25.0, abs=1e-3))
    assert any(w.startswith("turn_r:") and "outside what the range phase reached" in w for w in body.warnings)
    glove = analyse(m, {"glove"}, rest, span)
    assert any(w.startswith("glove.thumb:") and "outside" in w for w in glove.warnings)
    assert glove.channels["glove"]["thumb"][0] == 0.05               # still written, the rest included


@pytest.mark.parametrize("numba", [False, True])
def test_channel_spans_apply_before_every_expression_and_profiles_lay_theirs_over(numba):
    """Catches: a [calibration] span not applied (or applied after the expression: 2 * thumb would be
    calibrated as a whole), an [auto] entry reading the raw face, a profile's spans ignored or replacing the
    mapping's other spans, and a bad span accepted."""
    text = TEXT + """
[calibration.glove]
thumb = [0.2, 0.7]

[calibration.face]
mouthSmile_L = [0.1, 0.5]

[profiles.anna]
solo = [0.0, 0.5]

[profiles.anna.calibration.glove]
thumb = [0.3, 0.5]
"""
    m = mapping(text)
    assert m.calibration == {"glove": {"thumb": (0.2, 0.7)}, "face": {"mouthSmileLeft": (0.1, 0.5)}}
    snap = Frames().take([{"glove.thumb": 0.45, "glove.index": 0.25, "face.mouthSmileLeft": 0.3,
                           "face.jawOpen": 0.0}])[0]
    idx = {e.name: i for i, e in enumerate(m.entries)}
    st = m.state(use_numba=numba)
    st.evaluate(snap)
    assert st.inputs[idx["jawOpen"]] == pytest.approx(0.5) and st.inputs[idx["both"]] == pytest.approx(1.0)
    assert st.inputs[idx["mouthSmileLeft"]] == pytest.approx(0.5)    # the [auto] entry, ARKit spelling folded
    anna = apply_profile(m, "anna")
    st = anna.state(use_numba=numba)
    w = st.evaluate(snap)
    assert st.inputs[idx["jawOpen"]] == pytest.approx(0.75)          # the profile's thumb span
    assert st.inputs[idx["mouthSmileLeft"]] == pytest.approx(0.5)    # the mapping's face span stays
    assert w[NAMES.index("solo")] == pytest.approx(0.5)              # and its entry range, as before
    bad = text.replace("thumb = [0.3, 0.5]", "thumb = [0.3, 0.3]")
    with pytest.raises(MimesysError, match=r"profiles.anna.calibration.glove\] thumb"):
        apply_profile(mapping(bad), "anna")
    with pytest.raises(MimesysError, match=r"m.toml:\d+:\d+: \[calibration.glove\] thumb = 'x'"):
        mapping(text.replace("thumb = [0.2, 0.7]", "thumb = 'x'"))


@pytest.mark.parametrize("profile", [None, "anna"])
def test_written_spans_and_ranges_read_back_with_the_file_kept(tmp_path, profile):
    """Catches: spans written where the mapping does not read them (or as a table that breaks the file), a
    second calibration adding a table instead of updating it, comments lost, no .bak."""
    pytest.importorskip("tomlkit")
    path = tmp_path / "m.toml"
    path.write_text(TEXT)
    write_calibration(path, {"solo": (0.1, 0.9)}, {"glove": {"thumb": (0.2, 0.7)}, "face": {"jawOpen": (0.1, 0.8)}},
                      profile)
    write_calibration(path, {}, {"glove": {"thumb": (0.25, 0.75)}}, profile)
    text = path.read_text()
    assert "# two performers, one range" in text and (tmp_path / "m.toml.bak").exists()
    m = mapping(text)
    if profile:
        assert text.startswith(TEXT)
        m = apply_profile(m, profile)
    assert m.calibration == {"glove": {"thumb": (0.25, 0.75)}, "face": {"jawOpen": (0.1, 0.8)}}
    assert next(e for e in m.entries if e.name == "solo").range == (0.1, 0.9)
    assert next(e for e in m.entries if e.name == "jawOpen").range == (0.1, 0.85)   # the shared range untouched
