"""Which devices a show runs: the ones the performer names (runtime.show.lineup)."""

from __future__ import annotations

import pytest

from runtime.show.lineup import device_kind, lineup, resting_entries
from runtime.show.mapping import parse_mapping

DECLARED = {"glove": "sim://glove?seed=1", "body": "sim://tracker?seed=3", "face": "sim://face?seed=2",
            "take": "replay://pass1.mcap?nest=1"}


def test_an_input_replaces_its_alias_and_the_mapping_simulators_stay_off_unless_asked():
    """Catches: the mapping's simulated performers running beside a real device the performer named
    (the head moved by sim://tracker while a real glove plays), or --sim / --drop doing nothing."""
    inputs = {"glove": "serial:///dev/ttyUSB0?protocol=5dt"}
    got = lineup({**DECLARED, **inputs}, inputs)
    assert got.devices == {"glove": inputs["glove"], "take": DECLARED["take"]}  # a replay is no simulator
    assert set(got.absent) == {"body", "face"} and "--sim" in got.absent["body"]
    assert lineup(DECLARED, {}).devices == DECLARED                               # no --input: runs anywhere
    both = lineup({**DECLARED, **inputs}, inputs, sim=True, drop=["face"])
    assert both.devices == {"glove": inputs["glove"], "body": DECLARED["body"], "take": DECLARED["take"]}
    assert "--drop" in both.absent["face"]
    assert lineup(DECLARED, {}, drop=["take"]).devices == {k: v for k, v in DECLARED.items() if k != "take"}
    added = lineup({**DECLARED, "desk": "midi://nanoKONTROL2"}, {"desk": "midi://nanoKONTROL2"})
    assert added.devices == {"desk": "midi://nanoKONTROL2", "take": DECLARED["take"]}


def test_the_start_line_names_every_device_with_its_kind():
    """Catches: a start-up line that hides which devices are simulated (a surprise on air)."""
    inputs = {"glove": "serial:///dev/ttyUSB0?protocol=5dt"}
    text = lineup({**DECLARED, **inputs}, inputs, sim=True, drop=["take"]).describe()
    assert text.startswith("glove=serial:///dev/ttyUSB0?protocol=5dt (real), body=sim://tracker?seed=3 (sim), "
                           "face=sim://face?seed=2 (sim); not running: take (")
    # a network input says where it listens, as bound: port 0 is the one the OS gave, what a sender aims at
    face = lineup({"face": "vmc://0.0.0.0:0", "glove": "sim://glove"}, {}).describe(
        {"face": ("0.0.0.0", 40123)})
    assert face == "face=vmc://0.0.0.0:0 (real, listening on 0.0.0.0:40123), glove=sim://glove (sim)"
    assert lineup({"face": "osc://[::1]:0"}, {}).describe({"face": ("::1", 9)}) == \
        "face=osc://[::1]:0 (real, listening on [::1]:9)"
    assert [device_kind(u) for u in ("vmc://0.0.0.0:39539", "sim://face", "replay://t.mcap", "midifile://a.mid",
                                     "loop://x", "midi://nano")] == ["real", "sim", "replay", "replay", "loop", "real"]


@pytest.mark.parametrize("drop, inputs, problem", [(["desk"], {}, "the mapping has no device 'desk'"),
                                                    (["glove"], {"glove": "sim://glove"}, "name the same device")])
def test_a_drop_the_mapping_does_not_declare_is_one_clear_error(drop, inputs, problem):
    with pytest.raises(ValueError, match=problem):
        lineup({**DECLARED, **inputs}, inputs, drop=drop)


def test_the_motions_resting_for_an_absent_device_are_those_reading_only_absent_devices():
    """Catches: an entry that still has a live device (max(glove.x, face.y)) listed as resting, or an
    entry of an absent device left out of the one list at the start."""
    text = ('[devices]\nglove = "sim://glove"\nface = "sim://face"\nbody = "sim://tracker"\n[auto]\nface = "off"\n'
            '[[motion]]\nname = "a"\ninput = "max(glove.thumb, face.jawOpen)"\n'
            '[[motion]]\nname = "b"\ninput = "face.jawOpen + body.s1.yaw"\n'
            '[[motion]]\nname = "c"\ninput = "glove.index"\n')
    m = parse_mapping(text, ["a", "b", "c"])
    assert resting_entries(m, {"face": "", "body": ""}) == ["b"]
    assert resting_entries(m, {"glove": ""}) == ["c"]
