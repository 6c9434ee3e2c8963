"""Property-based fuzzing of every decoder: random, truncated and spliced input.

Proves: `feed` never raises, whatever the bytes and however they are split;
after garbage, valid frames are decoded again (the last frame of a stream that
starts with garbage comes out exactly as it does from a clean decoder).
Frame values avoid each protocol's sync bytes where the protocol itself is
ambiguous (5DT classic data containing 0x80, 5DT 16 data containing '<'/'>').
"""

from __future__ import annotations


import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import devices
from devices import oscwire
from devices.decoders import (CyberGlove, Fastrak, FiveDT16, FiveDTClassic, FiveDTUSB, Flock, Midi,
                              OpenGloves, SpaceMouse, cyberglove, fivedt, opengloves, trackers)
from devices.decoders.osc import ARKIT52, Osc, Vmc

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

b7 = st.integers(0, 0x7F)


@st.composite
def classic_frame(draw):
    f = fivedt.encode_classic(draw(st.lists(b7, min_size=5, max_size=5)), draw(b7), draw(b7),
                              draw(st.sampled_from([None, 0x55, 0x40, 0x01])))
    assume(f[8] != 0x80)
    return f


safe16 = st.integers(0, 4095).filter(lambda v: v >> 8 not in (0x3C, 0x3E) and v & 0xFF not in (0x3C, 0x3E))
frame16 = st.lists(safe16, min_size=16, max_size=16).map(fivedt.encode_16)
cyber_frame = st.builds(lambda v, s: cyberglove.encode(v, s), st.lists(st.integers(1, 254), min_size=18, max_size=18),
                        st.one_of(st.none(), st.integers(1, 7)))
og_frame = st.builds(lambda v, f: opengloves.encode(dict(zip("ABCDE", v)), tuple(f)),
                     st.lists(st.integers(0, 1023), min_size=1, max_size=5),
                     st.lists(st.sampled_from("HIJKLMNO"), unique=True, max_size=3))
fl = st.floats(-100, 100, allow_nan=False, width=32)
fastrak_frame = st.builds(lambda s, p, q: trackers.encode_fastrak(s, p, q), st.integers(1, 4),
                          st.tuples(fl, fl, fl), st.tuples(fl, fl, fl, fl))
flock_frame = st.lists(st.integers(-32768, 32767), min_size=6, max_size=6).map(trackers.encode_flock_words)
midi_frame = st.one_of(
    st.builds(lambda c, n, v: bytes([0x90 | c, n, v]), st.integers(0, 15), b7, b7),
    st.builds(lambda c, n, v: bytes([0x80 | c, n, v]), st.integers(0, 15), b7, b7),
    st.builds(lambda c, a, b: bytes([0xE0 | c, a, b]), st.integers(0, 15), b7, b7),
    st.builds(lambda c, p: bytes([0xC0 | c, p]), st.integers(0, 15), b7),
)

STREAM = {
    "5dt": (FiveDTClassic, classic_frame()),
    "5dt16": (FiveDT16, frame16),
    "cyberglove": (lambda: CyberGlove(sensors=18), cyber_frame),
    "opengloves": (OpenGloves, og_frame),
    "fastrak": (Fastrak, fastrak_frame),
    "flock": (Flock, flock_frame),
    "midi": (Midi, midi_frame),
}

name_st = st.sampled_from(ARKIT52 + ["eyeBlink_L", "mouthSmile_R", "A", "Joy"])
unit = st.floats(0, 1, width=32)
vmc_frame = st.one_of(
    st.lists(st.tuples(name_st, unit), min_size=1, max_size=8).map(
        lambda kv: oscwire.bundle([oscwire.message("/VMC/Ext/Blend/Val", k, v) for k, v in kv]
                                  + [oscwire.message("/VMC/Ext/Blend/Apply")])),
    st.tuples(st.sampled_from(["Head", "Neck", "LeftHand"]), st.lists(unit, min_size=7, max_size=7)).map(
        lambda b: oscwire.message("/VMC/Ext/Bone/Pos", b[0], *b[1])),
)
osc_frame = st.builds(lambda a, v: oscwire.message("/" + "/".join(a), *v),
                      st.lists(st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True), min_size=1, max_size=3),
                      st.lists(fl, min_size=1, max_size=3))
sm_frame = st.one_of(
    st.builds(lambda r, v: bytes([r]) + b"".join(x.to_bytes(2, "little", signed=True) for x in v),
              st.sampled_from([1, 2]), st.lists(st.integers(-400, 400), min_size=3, max_size=3)),
    st.lists(st.integers(-400, 400), min_size=6, max_size=6).map(
        lambda v: b"\x01" + b"".join(x.to_bytes(2, "little", signed=True) for x in v)),
    st.binary(min_size=1, max_size=2).map(lambda b: b"\x03" + b),
)
usb_frame = st.lists(st.integers(0, 4095), min_size=16, max_size=16).map(
    lambda v: b"".join(x.to_bytes(2, "big", signed=True) for x in v) + bytes(32))

DATAGRAM = {
    "osc": (Osc, osc_frame),
    "vmc": (Vmc, vmc_frame),
    "spacemouse": (SpaceMouse, sm_frame),
    "5dt-usb": (FiveDTUSB, usb_frame),
}
ALL = {**STREAM, **DATAGRAM}


def split(data: bytes, cuts: list[int]) -> list[bytes]:
    cuts = sorted({min(c, len(data)) for c in cuts})
    return [data[a:b] for a, b in zip([0] + cuts, cuts + [len(data)])]


@pytest.mark.parametrize("name", sorted(ALL))
@FUZZ
@given(data=st.binary(max_size=600), cuts=st.lists(st.integers(0, 600), max_size=8))
def test_random_bytes_never_raise(name, data, cuts):
    dec = ALL[name][0]()
    for chunk in split(data, cuts):
        out = dec.feed(chunk, 1)
        assert isinstance(out, list)
    assert dec.errors >= 0 and dec.dropped >= 0


@pytest.mark.parametrize("name", sorted(STREAM))
@FUZZ
@given(st.data())
def test_stream_recovers_after_garbage_and_any_split(name, data):
    make, frame_st = STREAM[name]
    garbage = data.draw(st.binary(max_size=120), label="garbage")
    frames = data.draw(st.lists(frame_st, min_size=2, max_size=4), label="frames")
    stream = garbage + b"".join(frames)
    cuts = data.draw(st.lists(st.integers(0, len(stream)), max_size=8), label="cuts")
    expected = make().feed(frames[-1], 1)
    assert expected
    dec, out = make(), []
    for chunk in split(stream, cuts):
        out += dec.feed(chunk, 1)
    assert out[-len(expected):] == expected


@pytest.mark.parametrize("name", sorted(STREAM))
@FUZZ
@given(st.data())
def test_stream_truncated_then_spliced(name, data):
    """A frame cut short, garbage spliced in, then whole frames: no raise, the last frame decodes."""
    make, frame_st = STREAM[name]
    first = data.draw(frame_st, label="first")
    cut = data.draw(st.integers(0, len(first)), label="cut")
    junk = data.draw(st.binary(max_size=40), label="junk")
    frames = data.draw(st.lists(frame_st, min_size=2, max_size=3), label="frames")
    expected = make().feed(frames[-1], 1)
    dec = make()
    out = dec.feed(first[:cut] + junk, 1)
    out += dec.feed(b"".join(frames), 1)
    assert out[-len(expected):] == expected


@pytest.mark.parametrize("name", sorted(DATAGRAM))
@FUZZ
@given(st.data())
def test_datagram_recovers_after_garbage_datagrams(name, data):
    make, frame_st = DATAGRAM[name]
    valid = data.draw(frame_st, label="valid")
    junk = data.draw(st.lists(st.binary(max_size=80), max_size=4), label="junk")
    truncated = valid[:data.draw(st.integers(0, len(valid)), label="cut")]
    expected = make().feed(valid, 1)
    dec = make()
    for j in junk + [truncated, truncated + b"\x00garbage"]:
        dec.feed(j, 1)
    if name == "vmc":
        dec.pending.clear()  # a truncated Blend/Val may have parsed; Apply would release it too
    assert dec.feed(valid, 1) == expected


@pytest.mark.devices
@pytest.mark.parametrize("protocol", ["5dt", "5dt16", "cyberglove", "opengloves", "fastrak", "flock"])
@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(chunks=st.lists(st.binary(min_size=1, max_size=300), min_size=1, max_size=5))
def test_nothing_raises_out_of_an_adapter(protocol, chunks, wait):
    """Garbage through a running adapter: it stays live and its supervisor counts no exception."""
    dev = devices.open(f"loop://fz-{protocol}?protocol={protocol}", alias="f")
    try:
        for c in chunks:
            dev.write(c)
        assert wait(lambda: dev.counters.bytes == sum(map(len, chunks)), timeout=10)
        assert dev.counters.errors == 0 and dev.state.value in ("live", "stale")
    finally:
        dev.close()
