"""The director's cues in the weight pipeline, on a virtual clock: expressions on every trigger kind,
neutral, hand-back by input kind, OSC address patterns. Exact values, from the definitions."""

from __future__ import annotations

import queue

import numpy as np
import pytest

from devices.base import ChannelStore, Sample
from runtime.show.mapping import parse_mapping
from runtime.show.pipeline import WeightPipeline

NAMES = ["face_m", "fader_m", "glove_m", "soft_m", "ease_m", "e_note", "e_key", "e_thr", "e_ctl"]
MAPPING = """
[devices]
face = "vmc://127.0.0.1:39539"
desk = "midi://nanoKONTROL2"
glove = "serial:///dev/ttyUSB0?protocol=5dt"
src = "loop://director?protocol=samples"

[[motion]]
name = "face_m"
input = "face.jawOpen"
release = 0.4

[[motion]]
name = "fader_m"
input = "desk.cc.1.0"

[[motion]]
name = "glove_m"
input = "glove.thumb"
release = 0.2

[[motion]]
name = "soft_m"
input = "src.a"
takeover = "soft"

[[motion]]
name = "ease_m"
input = "desk.cc.1.1"
takeover = "ease"
release = 0.5

[[expression]]
name = "by_note"
weights = { e_note = 0.5 }
trigger = "desk.note.1.36"
attack = 0.2
release = 0.4

[[expression]]
name = "by_key"
weights = { e_key = 0.6 }
trigger = "key:h"
attack = 0.2
release = 0.4

[[expression]]
name = "by_threshold"
weights = { e_thr = 0.7 }
trigger = "glove.index > 0.7"
attack = 0.2
release = 0.4

[[expression]]
name = "by_control"
weights = { e_ctl = 0.8 }
trigger = "control"
attack = 0.2
release = 0.4
"""


class Clock:
    """A stamping store on a virtual clock, and the pipeline evaluated at chosen times."""

    def __init__(self, text: str = MAPPING, names=NAMES):
        self.now = 0
        self.store = ChannelStore(clock=lambda: self.now, stamp=True)
        self.names = names
        self.pipeline = WeightPipeline(parse_mapping(text, names), names)

    def send(self, t: float, alias: str, **values) -> None:
        self.now = int(round(t * 1e9))
        self.store.update(alias, [Sample(k.replace("__", "."), float(v), 0) for k, v in values.items()])

    def at(self, t: float) -> dict:
        self.now = int(round(t * 1e9))
        w = self.pipeline.evaluate(self.store.snapshot())
        return dict(zip(self.names, w))


def smooth(tau: float) -> float:
    tau = min(max(tau, 0.0), 1.0)
    return tau * tau * (3 - 2 * tau)


@pytest.mark.parametrize("name, motion, value", [("by_note", "e_note", 0.5), ("by_key", "e_key", 0.6),
                                                 ("by_threshold", "e_thr", 0.7), ("by_control", "e_ctl", 0.8)])
def test_a_director_cue_fires_an_expression_whatever_its_trigger(name, motion, value):
    """Catches: /mimesys/expression/NAME doing nothing unless the expression's trigger is "control"
    (the bundled Frog's expressions are on MIDI pads), or a cue that skips the envelope."""
    c = Clock()
    c.send(0.0, "glove", index=0.1, thumb=0.0)
    c.send(0.0, "desk", cc__1__0=0.0)
    assert c.at(0.5)[motion] == 0
    c.send(1.0, "control", **{f"expression__{name}": 0.5})               # strength 0.5, from t = 1.0
    assert c.at(1.1)[motion] == pytest.approx(0.5 * value * 0.5, abs=1e-12)  # half way up the attack
    assert c.at(1.5)[motion] == pytest.approx(0.5 * value, abs=1e-12)
    c.send(1.6, "control", **{f"expression__{name}": 1.0})               # a new strength while cued
    assert c.at(1.7)[motion] == pytest.approx(value, abs=1e-12)
    c.send(2.0, "control", **{f"expression__{name}": 0.0})               # let go: the release
    assert c.at(2.2)[motion] == pytest.approx(value * 0.5, abs=1e-12)
    assert c.at(2.5)[motion] == 0


def test_the_trigger_and_the_cue_both_hold_a_momentary_expression():
    """Catches: the director's cue and the expression's own trigger fighting (a cue's release cutting
    a pad that is still held, or the pad's release cutting the cue)."""
    c = Clock()
    c.send(0.0, "desk", note__1__36=1.0)                  # the pad is pressed
    assert c.at(0.5)["e_note"] == pytest.approx(0.5)
    c.send(0.6, "control", expression__by_note=1.0)
    assert c.at(0.65)["e_note"] == pytest.approx(0.5)
    c.send(0.7, "control", expression__by_note=0.0)       # the cue goes: the pad still holds it
    assert c.at(0.75)["e_note"] == pytest.approx(0.5)
    assert c.at(1.5)["e_note"] == pytest.approx(0.5)
    c.send(1.6, "control", expression__by_note=1.0)
    assert c.at(1.65)["e_note"] == pytest.approx(0.5)
    c.send(1.7, "desk", note__1__36=0.0)                  # the pad goes: the cue still holds it
    assert c.at(1.75)["e_note"] == pytest.approx(0.5)
    assert c.at(2.5)["e_note"] == pytest.approx(0.5)
    c.send(3.0, "control", expression__by_note=0.0)       # neither: released from 3.0
    assert c.at(3.2)["e_note"] == pytest.approx(0.25)
    assert c.at(3.5)["e_note"] == 0


def test_neutral_eases_every_motion_to_rest_over_its_release_and_holds_until_released():
    """Catches: /mimesys/neutral missing, jumping instead of easing, leaving expressions or overrides
    on, or letting a moving input through while it is on."""
    c = Clock()
    c.send(0.0, "face", jawOpen=0.6)
    c.send(0.0, "glove", thumb=0.8, index=0.0)
    c.send(0.0, "control", expression__by_control=1.0, motion__fader_m=0.9)
    w = c.at(1.0)
    assert (w["face_m"], w["glove_m"], w["e_ctl"], w["fader_m"]) == pytest.approx((0.6, 0.8, 0.8, 0.9))
    c.send(2.0, "control", neutral=1.0)
    w = c.at(2.1)                                          # releases: face 0.4 s, glove 0.2 s, the rest 0.3 s
    assert w["face_m"] == pytest.approx(0.6 * (1 - smooth(0.1 / 0.4)), abs=1e-12)
    assert w["glove_m"] == pytest.approx(0.8 * (1 - smooth(0.1 / 0.2)), abs=1e-12)
    assert w["e_ctl"] == pytest.approx(0.8 * (1 - smooth(0.1 / 0.3)), abs=1e-12)
    assert w["fader_m"] == pytest.approx(0.9 * (1 - smooth(0.1 / 0.3)), abs=1e-12)
    assert c.at(2.4)["face_m"] == 0 and c.at(2.4)["glove_m"] == 0
    c.send(3.0, "glove", thumb=0.3, index=0.0)             # the performer moves: neutral holds
    c.send(3.0, "control", expression__by_note=1.0)        # and a cue: still at rest
    assert not any(c.at(5.0).values())
    c.send(6.0, "control", neutral=0.0)
    w = c.at(6.1)
    assert w["glove_m"] == pytest.approx(0.3 * smooth(0.1 / 0.2), abs=1e-12)
    w = c.at(6.4)
    assert (w["face_m"], w["glove_m"], w["e_ctl"], w["fader_m"], w["e_note"]) == \
        pytest.approx((0.6, 0.3, 0.8, 0.9, 0.5), abs=1e-12)


def test_a_hand_back_eases_a_face_glove_or_tracker_and_waits_for_a_fader():
    """Catches: soft takeover applied to a face tracker (the jaw freezes at the director's value until
    the performer's jaw happens to cross it), or a fader jumping back instead of being picked up."""
    c = Clock()
    c.send(0.0, "face", jawOpen=0.3)
    c.send(0.0, "desk", cc__1__0=0.2, cc__1__1=0.1)
    c.send(0.0, "src", a=0.2)
    c.send(0.5, "control", motion__face_m=0.9, motion__fader_m=0.9, motion__soft_m=0.9, motion__ease_m=0.9)
    assert c.at(0.6) == pytest.approx({**c.at(0.6), "face_m": 0.9, "fader_m": 0.9, "soft_m": 0.9, "ease_m": 0.9})
    c.send(1.0, "control", motion__face_m=-1, motion__fader_m=-1, motion__soft_m=-1, motion__ease_m=-1)
    c.send(1.0, "face", jawOpen=0.35)                       # the face moves on its own during the ease
    w = c.at(1.2)
    assert w["face_m"] == pytest.approx(0.9 + (0.35 - 0.9) * smooth(0.2 / 0.4), abs=1e-12)
    assert w["ease_m"] == pytest.approx(0.9 + (0.1 - 0.9) * smooth(0.2 / 0.5), abs=1e-12)  # takeover = "ease"
    assert (w["fader_m"], w["soft_m"]) == (0.9, 0.9)        # MIDI CC and takeover = "soft": they wait
    w = c.at(1.4)                                            # release (0.4 s) after the hand-back: live
    assert w["face_m"] == 0.35 and w["fader_m"] == 0.9
    c.send(2.0, "desk", cc__1__0=0.5)
    assert c.at(2.1)["fader_m"] == 0.9                       # below the held value: still held
    c.send(2.2, "desk", cc__1__0=0.95)                       # the fader passes it: picked up
    assert c.at(2.3)["fader_m"] == 0.95
    c.send(2.4, "desk", cc__1__0=0.4)
    assert c.at(2.5)["fader_m"] == 0.4


def test_osc_address_patterns_match_as_osc_1_0_defines():
    """Catches: a pattern character taken literally, a wildcard crossing a '/', or a bracket or brace
    form read wrongly."""
    from runtime.show.control import osc_pattern

    cases = [("/mimesys/expression/*", "/mimesys/expression/happy", True),
             ("/mimesys/expression/*", "/mimesys/expression/a/b", False),
             ("/mimesys/*/happy", "/mimesys/expression/happy", True),
             ("/mimesys/expression/h?ppy", "/mimesys/expression/happy", True),
             ("/mimesys/expression/h?ppy", "/mimesys/expression/hppy", False),
             ("/mimesys/expression/viseme_[A-Z][A-Z]", "/mimesys/expression/viseme_PP", True),
             ("/mimesys/expression/viseme_[A-Z][A-Z]", "/mimesys/expression/viseme_kk", False),
             ("/mimesys/expression/viseme_[!A-Z]*", "/mimesys/expression/viseme_kk", True),
             ("/mimesys/expression/viseme_[!A-Z]*", "/mimesys/expression/viseme_PP", False),
             ("/mimesys/expression/{happy,sad}", "/mimesys/expression/sad", True),
             ("/mimesys/expression/{happy,sad}", "/mimesys/expression/sadness", False),
             ("/mimesys/motion/eyeBlink{Left,Right}", "/mimesys/motion/eyeBlinkRight", True),
             ("/mimesys/motion/jaw.pen", "/mimesys/motion/jawXpen", False),   # '.' is no wildcard
             ("/mimesys/motion/[-a]", "/mimesys/motion/-", True)]
    for pattern, address, expected in cases:
        assert bool(osc_pattern(pattern).fullmatch(address)) is expected, (pattern, address)
    for bad in ("/mimesys/expression/[ab", "/mimesys/expression/{a,b"):
        with pytest.raises(ValueError):
            osc_pattern(bad)


def test_a_pattern_message_acts_on_every_match_in_one_batch_and_one_matching_nothing_is_an_error():
    """Catches: patterns sent to the control port ignored or answered as unknown addresses, matches
    applied over several frames, or a pattern that matches nothing passing silently."""
    from runtime.show.control import ControlServer

    store = ChannelStore(stamp=True)
    server = ControlServer("osc://127.0.0.1:0", store=store, names=["jawOpen", "eyeBlinkLeft", "eyeBlinkRight"],
                           expressions=["viseme_aa", "viseme_PP", "happy"], aliases=["glove"],
                           commands=queue.SimpleQueue(), state=dict)
    try:
        assert server.handle("/mimesys/expression/viseme_*", [1.0], None) is None
        assert server.handle("/mimesys/motion/eyeBlink{Left,Right}", [0.5], None) is None
        assert server.handle("/mimesys/neutral", [1], None) is None
        values = store.snapshot().values
        assert {k: e.value for k, e in values.items()} == {
            "control.expression.viseme_aa": 1.0, "control.expression.viseme_PP": 1.0,
            "control.motion.eyeBlinkLeft": 0.5, "control.motion.eyeBlinkRight": 0.5, "control.neutral": 1.0}
        assert values["control.expression.viseme_aa"].host_ns == values["control.expression.viseme_PP"].host_ns
        assert "matches no address" in server.handle("/mimesys/expression/z*", [1.0], None)
        assert "no expression 'nope'" in server.handle("/mimesys/expression/nope", [1.0], None)
        assert "expected one number" in server.handle("/mimesys/neutral", ["on"], None)
    finally:
        server.close()
