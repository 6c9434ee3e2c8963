"""Expressions: envelopes against closed forms, trigger kinds, groups, modes and VRM-style override flags.

Driven through the real pipeline with snapshots of a virtual-clock ChannelStore, the way a show
(and a replay) drives it."""

from __future__ import annotations

import numpy as np
import pytest

from devices.base import ChannelStore, Sample
from runtime.show.mapping import MappingError, parse_mapping
from runtime.show.pipeline import WeightPipeline

NAMES = ["smile_l", "smile_r", "blink_l", "brow_up", "jaw_open", "mouth_oo"]


class Clock:
    def __init__(self):
        self.ns = 1_000_000_000

    def __call__(self):
        return self.ns

    def at(self, t: float):
        self.ns = 1_000_000_000 + int(round(t * 1e9))


def _pipeline(expressions: str, motions: str = "", devices: str = 'desk = "midi://desk"\n'):
    text = f"[devices]\n{devices}\n{motions}\n{expressions}"
    m = parse_mapping(text, NAMES, source="test.toml")
    clock = Clock()
    store = ChannelStore(clock=clock, stamp=True)
    return WeightPipeline(m, NAMES), store, clock


def _run(pipe, store, clock, events: dict, times):
    """events: {t: [(alias, channel, value)]} applied before the frame at t; returns (len(times), K)."""
    out = []
    pending = sorted(events.items())
    for t in times:
        while pending and pending[0][0] <= t + 1e-12:  # every event up to this frame, in time order
            ev_t, evs = pending.pop(0)
            clock.at(ev_t)
            for alias, ch, v in evs:
                store.update(alias, [Sample(ch, v, 0)])
        clock.at(t)
        out.append(pipe.evaluate(store.snapshot()).copy())
    return np.array(out)


def closed_momentary(t, t_on, t_off, A, R, amp):
    """The envelope from its definition: linear rise over A from 0, linear fall over R from the level at t_off."""
    def rise(x):
        return 1.0 if A == 0 else min(1.0, max(0.0, (x - t_on) / A))
    if t < t_on:
        return 0.0
    if t < t_off:
        return amp * rise(t)
    l1 = rise(t_off)
    return amp * (0.0 if R == 0 else l1 * max(0.0, 1.0 - (t - t_off) / R))


@pytest.mark.parametrize("t_off", [0.35, 0.1])  # let go after full attack, and mid-attack
def test_momentary_envelope_matches_the_closed_form_with_velocity(t_off):
    """Catches: an envelope stepped per frame (drifts with the frame rate), a release that starts from 1
    instead of the level reached (a jump when a note is let go mid-attack), velocity ignored."""
    pipe, store, clock = _pipeline('[[expression]]\nname = "happy"\nweights = { smile_l = 0.8, brow_up = 0.5 }\n'
                                   'trigger = "desk.note.1.36"\nattack = 0.2\nrelease = 0.5\n')
    times = np.round(np.arange(0.0, 1.2, 1 / 60), 9)
    events = {0.05: [("desk", "note.1.36", 0.75)], t_off: [("desk", "note.1.36", 0.0)]}
    w = _run(pipe, store, clock, events, times)
    expect = np.array([closed_momentary(t, 0.05, t_off, 0.2, 0.5, 0.75) for t in times])
    np.testing.assert_allclose(w[:, 0], 0.8 * expect, atol=1e-12)
    np.testing.assert_allclose(w[:, 3], 0.5 * expect, atol=1e-12)
    assert w[:, 0].max() > 0.1 and w[-1, 0] == 0


def test_latch_toggles_timed_holds_oneshot_plays_once():
    """Catches: a latch that follows the key like a momentary, a timed expression that ends when the
    trigger is let go, a oneshot that holds."""
    exprs = ('[[expression]]\nname = "a"\nweights = { smile_l = 1.0 }\ntrigger = "desk.note.1.1"\nkind = "latch"\n'
             'attack = 0.1\nrelease = 0.1\n'
             '[[expression]]\nname = "b"\nweights = { smile_r = 1.0 }\ntrigger = "desk.note.1.2"\nkind = "timed"\n'
             'attack = 0.1\nhold = 0.3\nrelease = 0.2\n'
             '[[expression]]\nname = "c"\nweights = { brow_up = 1.0 }\ntrigger = "desk.note.1.3"\nkind = "oneshot"\n'
             'attack = 0.1\nrelease = 0.2\n')
    pipe, store, clock = _pipeline(exprs)
    events = {0.0: [("desk", f"note.1.{n}", 1.0) for n in (1, 2, 3)],   # tap all three pads
              0.05: [("desk", f"note.1.{n}", 0.0) for n in (1, 2, 3)],
              1.0: [("desk", "note.1.1", 1.0)], 1.05: [("desk", "note.1.1", 0.0)]}  # and the latch again
    times = [0.0, 0.05, 0.1, 0.2, 0.35, 0.45, 0.5, 0.6, 0.7, 0.9, 1.0, 1.05, 1.1, 1.2]
    w = _run(pipe, store, clock, events, times)
    a, b, c = w[:, 0], w[:, 1], w[:, 3]
    t = np.array(times)
    np.testing.assert_allclose(a[t < 1.0], np.minimum(t[t < 1.0] / 0.1, 1.0), atol=1e-12)  # stays on after let go
    np.testing.assert_allclose(a[t >= 1.0], np.maximum(0, 1 - (t[t >= 1.0] - 1.0) / 0.1), atol=1e-12)
    exp_b = [min(x / 0.1, 1) if x < 0.4 else max(0.0, 1 - (x - 0.4) / 0.2) for x in t]
    np.testing.assert_allclose(b, exp_b, atol=1e-12)
    exp_c = [min(x / 0.1, 1) if x < 0.1 else max(0.0, 1 - (x - 0.1) / 0.2) for x in t]
    np.testing.assert_allclose(c, exp_c, atol=1e-12)


def test_exclusive_group_with_default_member_and_modes():
    """Catches: two mouth shapes of one group up at once, a default member that does not come back when
    the others are down, and add / max / override computed wrongly."""
    motions = '[[motion]]\nname = "jaw_open"\ninput = "desk.cc.1.1"\n'
    exprs = ('[[expression]]\nname = "rest"\nweights = { mouth_oo = 0.2 }\ngroup = "mouth"\ndefault = true\n'
             'attack = 0\nrelease = 0\nmode = "max"\n'
             '[[expression]]\nname = "oo"\nweights = { mouth_oo = 1.0 }\ntrigger = "desk.note.1.1"\ngroup = "mouth"\n'
             'attack = 0\nrelease = 0\nmode = "max"\n'
             '[[expression]]\nname = "ah"\nweights = { jaw_open = 0.9 }\ntrigger = "desk.note.1.2"\n'
             'group = "mouth"\nattack = 0\nrelease = 0\nmode = "override"\n')
    pipe, store, clock = _pipeline(exprs, motions)
    events = {0.0: [("desk", "cc.1.1", 0.3)], 0.1: [("desk", "note.1.1", 1.0)], 0.2: [("desk", "note.1.2", 1.0)],
              0.3: [("desk", "note.1.2", 0.0), ("desk", "note.1.1", 0.0)]}
    w = _run(pipe, store, clock, events, [0.0, 0.1, 0.2, 0.3])
    oo, jaw = w[:, 5], w[:, 4]
    np.testing.assert_allclose(oo, [0.2, 1.0, 0.0, 0.2])   # default, oo (max), ah lets oo go, default again
    np.testing.assert_allclose(jaw, [0.3, 0.3, 0.9, 0.3])  # ah overrides the live jaw while up
    assert pipe.expressions.levels[0] == 1.0                  # the default member is up, at rest...
    assert pipe.expressions.active() == {}                    # ...and is not listed as an active expression


def test_override_flags_block_and_blend_the_live_blink():
    """Catches: an expression's squint fighting a live blink (flags ignored), block that only scales."""
    motions = '[[motion]]\nname = "blink_l"\ninput = "face.eyeBlinkLeft"\n'
    exprs = ('[[expression]]\nname = "happy"\nweights = { smile_l = 1.0 }\ntrigger = "desk.note.1.1"\n'
             'attack = 0.2\nrelease = 0\nblink = "blend"\n'
             '[[expression]]\nname = "shock"\nweights = { brow_up = 1.0 }\ntrigger = "desk.note.1.2"\n'
             'attack = 0.2\nrelease = 0\nblink = "block"\n')
    pipe, store, clock = _pipeline(exprs, motions, devices='desk = "midi://desk"\nface = "vmc://127.0.0.1:1"\n')
    events = {0.0: [("face", "eyeBlinkLeft", 0.8), ("desk", "note.1.1", 1.0)], 0.5: [("desk", "note.1.1", 0.0)],
              0.6: [("desk", "note.1.2", 1.0)]}
    w = _run(pipe, store, clock, events, [0.0, 0.1, 0.2, 0.5, 0.65])
    np.testing.assert_allclose(w[:, 2], [0.8, 0.8 * 0.5, 0.0, 0.8, 0.0], atol=1e-12)


def test_bad_expression_tables_name_file_line_and_column():
    """Catches: a typo in an expression (unknown motion, kind, trigger) starting a show that then does
    nothing when the pad is hit."""
    text = ('[devices]\ndesk = "midi://d"\n\n[[expression]]\nname = "x"\n'
            'weights = { smiel_l = 1.0 }\nkind = "toggle"\ntrigger = "desk note"\n')
    m = parse_mapping(text, NAMES, source="show.toml")
    from runtime.show.expressions import parse_expressions

    with pytest.raises(MappingError) as err:
        parse_expressions(m)
    msg = str(err.value)
    assert "show.toml:6:11: expression 'x': unknown motion 'smiel_l' (did you mean smile_l" in msg
    assert "show.toml:7:8: kind = 'toggle'" in msg
    assert "show.toml:8:11: trigger 'desk note'" in msg


def test_a_groups_resting_member_never_mutes_the_live_mouth():
    """Catches: a default viseme ("sil", full whenever no other viseme is up) whose mouth flag scales the
    live mouth to 0 for the whole show, while a pressed viseme still blends it."""
    motions = '[[motion]]\nname = "jaw_open"\ninput = "face.jawOpen"\n'
    exprs = ('[[expression]]\nname = "sil"\nweights = { jaw_open = 0.0 }\ngroup = "v"\ndefault = true\n'
             'mouth = "blend"\nattack = 0\nrelease = 0\nmode = "max"\n'
             '[[expression]]\nname = "oo"\nweights = { mouth_oo = 1.0 }\ntrigger = "desk.note.2.60"\ngroup = "v"\n'
             'mouth = "blend"\nattack = 0\nrelease = 0\nmode = "max"\n')
    pipe, store, clock = _pipeline(exprs, motions, devices='desk = "midi://desk"\nface = "vmc://127.0.0.1:1"\n')
    events = {0.0: [("face", "jawOpen", 0.6)], 0.1: [("desk", "note.2.60", 1.0)], 0.2: [("desk", "note.2.60", 0.0)]}
    w = _run(pipe, store, clock, events, [0.0, 0.1, 0.2])
    np.testing.assert_allclose(w[:, 4], [0.6, 0.0, 0.6])  # live jaw, blended out while "oo" is up, live again
    np.testing.assert_allclose(w[:, 5], [0.0, 1.0, 0.0])


def test_threshold_trigger_with_hysteresis_and_a_window_key():
    """Catches: a threshold trigger that chatters around its threshold (no hysteresis), one that never
    lets go, and window keys (window.key.NAME samples) not firing their expression."""
    motions = '[[motion]]\nname = "jaw_open"\ninput = "glove.index"\n'
    exprs = ('[[expression]]\nname = "grab"\nweights = { smile_l = 1.0 }\ntrigger = "glove.index > 0.7"\n'
             'hysteresis = 0.1\nattack = 0\nrelease = 0\n'
             '[[expression]]\nname = "h"\nweights = { brow_up = 0.5 }\ntrigger = "key:h"\nattack = 0\nrelease = 0\n')
    pipe, store, clock = _pipeline(exprs, motions, devices='glove = "serial:///dev/null?protocol=5dt"\n')
    values = [0.5, 0.72, 0.65, 0.61, 0.59, 0.75, 0.2]
    events = {0.1 * i: [("glove", "index", v)] for i, v in enumerate(values)}
    events[0.2] = events[0.2] + [("window", "key.h", 1.0)]
    events[0.4] = events[0.4] + [("window", "key.h", 0.0)]
    w = _run(pipe, store, clock, events, [0.1 * i for i in range(len(values))])
    np.testing.assert_allclose(w[:, 0], [0, 1, 1, 1, 0, 1, 0])  # held down to 0.6, not 0.7
    np.testing.assert_allclose(w[:, 3], [0, 0, 0.5, 0.5, 0, 0, 0])


def test_mirror_swaps_left_and_right_motions_of_the_live_input_only():
    """Catches: --mirror leaving a performer's left smile on the character's left, or mirroring the
    expression presets (which are the character's own)."""
    names = ["mouthSmileLeft", "mouthSmileRight", "brow_raise_l", "brow_raise_r", "jawOpen"]
    text = ('[devices]\nface = "vmc://127.0.0.1:1"\ndesk = "midi://d"\n'
            '[[motion]]\nname = "brow_raise_l"\ninput = "face.browOuterUpLeft"\n'
            '[[expression]]\nname = "wink"\nweights = { brow_raise_l = 0.3 }\ntrigger = "desk.note.1.1"\n'
            'attack = 0\nrelease = 0\nmode = "max"\n')
    m = parse_mapping(text, names)
    clock = Clock()
    store = ChannelStore(clock=clock, stamp=True)
    pipe = WeightPipeline(m, names, mirror=True)
    store.update("face", [Sample("mouthSmileLeft", 0.8, 0), Sample("browOuterUpLeft", 0.6, 0)])
    store.update("desk", [Sample("note.1.1", 1.0, 0)])
    clock.at(0.5)
    w = pipe.evaluate(store.snapshot())
    np.testing.assert_allclose(w, [0.0, 0.8, 0.3, 0.6, 0.0])
