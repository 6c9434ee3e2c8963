"""Property-based fuzzing of every decoder: random, truncated and spliced input.

Frames are built here from the byte layouts in reference/devices.md, with the
values they must decode to computed from the same layouts (not by our encoders
or decoders), over the full range of each field - 5DT data bytes of 0x80, 5DT 16
bytes of '<' and '>', FASTRAK data bytes of '0' included.

Proves: `feed` never raises and never emits a value outside its protocol's
range, whatever the bytes; a stream decoder gives the same samples however its
input is split; after garbage, every frame but the first one hit comes out
exactly as the layout says.
"""

from __future__ import annotations

import math
import re
import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import devices
from devices.decoders import CyberGlove, Fastrak, FiveDT16, FiveDTClassic, FiveDTUSB, Flock, Midi, OpenGloves, SpaceMouse
from devices.decoders.base import MAX_BUFFER
from devices.decoders.osc import ARKIT52, Osc, Vmc

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
INCH = 0.0254
u8 = st.integers(0, 255)


def sum8(b) -> int:
    return sum(b) & 0xFF


# -- frames from the layouts: (bytes, [(channel, value), ...]) ----------------------------
@st.composite
def classic_frame(draw):
    d = draw(st.lists(u8, min_size=7, max_size=7))  # 0x80 data bytes included
    body = bytes([0x80, *d])
    names = ("thumb", "index", "middle", "ring", "little")
    want = [(n, d[k] / 255) for k, n in enumerate(names)] + [("pitch", 180 * d[5] / 255), ("roll", 180 * d[6] / 255)]
    return body + bytes([sum8(body)]), want


SENSOR14 = ("thumb_near thumb_far thumb_index index_near index_far index_middle middle_near middle_far "
            "middle_ring ring_near ring_far ring_little little_near little_far").split()


@st.composite
def frame16(draw):
    raw = draw(st.lists(st.integers(0, 4095), min_size=16, max_size=16))  # low bytes '<' and '>' included
    body = struct.pack(">16H", *raw)
    return b"<D" + body + bytes([sum8(body)]) + b">", [(SENSOR14[k], raw[k] / 4095) for k in range(14)]


MAP18 = ("thumb_roll thumb_mcp thumb_ip thumb_abduction index_mcp index_pip middle_mcp middle_pip "
         "middle_index_abduction ring_mcp ring_pip ring_middle_abduction little_mcp little_pip "
         "little_ring_abduction palm_arch wrist_pitch wrist_yaw").split()


@st.composite
def cyber_frame(draw):
    raw = draw(st.lists(st.integers(1, 254), min_size=18, max_size=18))
    status = draw(st.one_of(st.none(), st.integers(1, 7)))
    vals = [(b - 1) / 253 for b in raw]
    want = [(f"s{k}", v) for k, v in enumerate(vals)] + list(zip(MAP18, vals))
    if status is not None:
        want += [("wrist_button", float(bool(status & 2))), ("light", float(bool(status & 4)))]
    return b"S" + bytes(raw) + (bytes([status]) if status is not None else b"") + b"\x00", want


OG_AXES = dict(zip("ABCDE", ("thumb", "index", "middle", "ring", "pinky")))
OG_FLAGS = dict(zip("HIJKLMNO", ("joy_click", "trig_btn", "a", "b", "grab", "pinch", "menu", "calibrate")))


@st.composite
def og_frame(draw):
    keys = draw(st.lists(st.sampled_from("ABCDE"), min_size=1, max_size=5, unique=True))
    vals = draw(st.lists(st.integers(0, 1023), min_size=len(keys), max_size=len(keys)))
    flags = draw(st.lists(st.sampled_from("HIJKLMNO"), unique=True, max_size=3))
    line = "".join(f"{k}{v}" for k, v in zip(keys, vals)) + "".join(flags) + "\n"
    want = [(OG_AXES[k], v / 1023) for k, v in zip(keys, vals)]
    want += [(name, 1.0 if k in flags else 0.0) for k, name in OG_FLAGS.items()]
    return line.encode(), want


f32 = st.floats(-100, 100, allow_nan=False, width=32)


@st.composite
def fastrak_frame(draw):
    station = draw(st.integers(1, 4))
    v = draw(st.lists(f32, min_size=7, max_size=7))
    rec = b"0" + str(station).encode() + b" " + struct.pack("<7f", *v) + b" "
    names = ("x", "y", "z", "qw", "qx", "qy", "qz")
    return rec, [(f"s{station}.{n}", x * INCH if k < 3 else x) for k, (n, x) in enumerate(zip(names, v))]


@st.composite
def flock_frame(draw):
    words = draw(st.lists(st.integers(-32768, 32767), min_size=6, max_size=6))
    rec = bytearray()
    for k, w in enumerate(words):  # low byte first, 7 bits each, bit7 only on the record's first byte
        u = w & 0xFFFF
        rec += bytes([(u >> 2) & 0x7F | (0x80 if k == 0 else 0), (u >> 9) & 0x7F])
    kept = [((w & 0xFFFC) ^ 0x8000) - 0x8000 for w in words]  # the wire carries bits 2..15
    names = ("x", "y", "z", "az", "el", "roll")
    want = [(f"s1.{n}", w * 36 / 32768 * INCH if k < 3 else w * 180 / 32768)
            for k, (n, w) in enumerate(zip(names, kept))]
    return bytes(rec), want


b7 = st.integers(0, 0x7F)
plain_cc = st.integers(0, 127).filter(lambda c: c not in (6, 38, 98, 99, 100, 101))  # NRPN/RPN: tested apart
midi_frame = st.one_of(
    st.builds(lambda c, n, v: (bytes([0x90 | c, n, v]), [(f"note.{c + 1}.{n}", v / 127)]), st.integers(0, 15), b7, b7),
    st.builds(lambda c, n, v: (bytes([0x80 | c, n, v]), [(f"note.{c + 1}.{n}", 0.0)]), st.integers(0, 15), b7, b7),
    st.builds(lambda c, a, b: (bytes([0xE0 | c, a, b]), [(f"bend.{c + 1}", max(-1.0, ((b << 7 | a) - 8192) / 8192))]),
              st.integers(0, 15), b7, b7),
    st.builds(lambda c, p: (bytes([0xC0 | c, p]), [(f"program.{c + 1}", float(p))]), st.integers(0, 15), b7),
    st.builds(lambda c, n, v: (bytes([0xB0 | c, n, v]), [(f"cc.{c + 1}.{n}", v / 127)]), st.integers(0, 15),
              plain_cc, b7),
)

STREAM = {  # name: (decoder factory, frame strategy, bytes a last frame needs after it to be decided)
    "5dt": (FiveDTClassic, classic_frame(), b"\x80"),  # the next report's sync confirms a hunted report
    "5dt16": (FiveDT16, frame16(), b""),
    "cyberglove": (lambda: CyberGlove(sensors=18), cyber_frame(), b""),
    "opengloves": (OpenGloves, og_frame(), b""),
    "fastrak": (Fastrak, fastrak_frame(), b""),
    "flock": (Flock, flock_frame(), b""),
    "midi": (Midi, midi_frame, b""),
}


def _pad(b: bytes) -> bytes:
    return b + b"\x00" * (4 - len(b) % 4)


def osc_msg(address: str, tags: str, payload: bytes) -> bytes:
    return _pad(address.encode()) + _pad(("," + tags).encode()) + payload


def arkit(name: str) -> str:
    """The ARKit camelCase name of either spelling (from the reference: eyeBlink_L = eyeBlinkLeft)."""
    if name.endswith("_L"):
        return name[:-2] + "Left"
    if name.endswith("_R"):
        return name[:-2] + "Right"
    return name


name_st = st.sampled_from(ARKIT52 + ["eyeBlink_L", "mouthSmile_R", "A", "Joy"])
unit = st.floats(0, 1, width=32)


@st.composite
def vmc_frame(draw):
    kv = draw(st.lists(st.tuples(name_st, unit), min_size=1, max_size=8))
    elems = [osc_msg("/VMC/Ext/Blend/Val", "sf", _pad(k.encode()) + struct.pack(">f", v)) for k, v in kv]
    elems.append(osc_msg("/VMC/Ext/Blend/Apply", "", b""))
    dgram = b"#bundle\x00" + b"\x00" * 7 + b"\x01" + b"".join(struct.pack(">i", len(e)) + e for e in elems)
    want: dict = {}
    for k, v in kv:
        want[arkit(k)] = v  # a set: the last value of a name wins, in first-seen order
    return dgram, list(want.items())


@st.composite
def osc_frame(draw):
    parts = draw(st.lists(st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True), min_size=1, max_size=3))
    vals = draw(st.lists(f32, min_size=1, max_size=3))
    dgram = osc_msg("/" + "/".join(parts), "f" * len(vals), struct.pack(f">{len(vals)}f", *vals))
    ch = ".".join(parts)
    return dgram, [(ch if k == 0 else f"{ch}.{k}", v) for k, v in enumerate(vals)]


axis = st.integers(-400, 400)
sm_frame = st.one_of(
    st.builds(lambda r, v: (bytes([r]) + struct.pack("<3h", *v),
                            list(zip(("tx", "ty", "tz") if r == 1 else ("rx", "ry", "rz"),
                                     (max(-1.0, min(1.0, x / 350)) for x in v)))),
              st.sampled_from([1, 2]), st.lists(axis, min_size=3, max_size=3)),
    st.builds(lambda v: (b"\x01" + struct.pack("<6h", *v),
                         list(zip(("tx", "ty", "tz", "rx", "ry", "rz"), (max(-1.0, min(1.0, x / 350)) for x in v)))),
              st.lists(axis, min_size=6, max_size=6)),
    st.builds(lambda m: (bytes([3, m, 0]), [("b0", float(m & 1)), ("b1", float(m >> 1 & 1))]), u8),
)
usb_frame = st.lists(st.integers(0, 4095), min_size=16, max_size=16).map(
    lambda v: (struct.pack(">16h", *v) + bytes(32), [(SENSOR14[k], v[k] / 4096) for k in range(14)]))

DATAGRAM = {
    "osc": (Osc, osc_frame()),
    "vmc": (Vmc, vmc_frame()),
    "spacemouse": (SpaceMouse, sm_frame),
    "5dt-usb": (FiveDTUSB, usb_frame),
}
ALL = {**{k: v[0] for k, v in STREAM.items()}, **{k: v[0] for k, v in DATAGRAM.items()}}


def pairs(samples) -> list[tuple[str, float]]:
    return [(s.channel, s.value) for s in samples]


def approx(want):
    return [(c, pytest.approx(v, rel=1e-12, abs=1e-12)) for c, v in want]


def split(data: bytes, cuts: list[int]) -> list[bytes]:
    cuts = sorted({min(c, len(data)) for c in cuts})
    return [data[a:b] for a, b in zip([0] + cuts, cuts + [len(data)])]


# -- what garbage may produce ---------------------------------------------------------------
_MIDI = re.compile(r"(cc|nrpn)\.\d+\.\d+|note\.\d+\.\d+|aftertouch\.\d+\.\d+|(bend|program|pressure)\.\d+")
RANGE = {  # channel -> (lo, hi) by protocol; None: any finite value
    "5dt": lambda c: (0, 180) if c in ("pitch", "roll") else (0, 1),
    "5dt16": lambda c: (0, 1), "cyberglove": lambda c: (0, 1), "opengloves": lambda c: (0, 1),
    "5dt-usb": lambda c: (0, 1),
    "flock": lambda c: (-36 * INCH, 36 * INCH) if c[-1] in "xyz" else (-180, 180),
    "spacemouse": lambda c: (0, 2.55) if c == "battery" else (-1, 1),
    "midi": lambda c: (0, 127) if c.startswith("program") else (-1, 1),
    "fastrak": lambda c: None, "osc": lambda c: None, "vmc": lambda c: None,
}


def check_valid(name: str, dec, samples) -> None:
    declared = set(dec.channels())
    for s in samples:
        assert math.isfinite(s.value), (name, s)
        if name == "midi":
            assert _MIDI.fullmatch(s.channel), s
        elif declared:
            assert s.channel in declared, (name, s.channel)
        rng = RANGE[name](s.channel)
        if rng is not None:
            assert rng[0] <= s.value <= rng[1], (name, s)


@pytest.mark.parametrize("name", sorted(ALL))
@FUZZ
@given(data=st.binary(max_size=600), cuts=st.lists(st.integers(0, 600), max_size=8))
def test_random_bytes_never_raise_nor_leave_their_range(name, data, cuts):
    """Bug: garbage raises out of feed, or decodes to a value no device could send (out of range,
    an undeclared channel), or a stream decoder's output depends on how its input was split."""
    dec = ALL[name]()
    out = []
    for chunk in split(data, cuts):
        out += dec.feed(chunk, 1)
    check_valid(name, dec, out)
    assert len(dec.buf) <= MAX_BUFFER
    if name in STREAM:
        assert pairs(out) == pairs(ALL[name]().feed(data, 1))


@pytest.mark.parametrize("name", sorted(STREAM))
@FUZZ
@given(st.data())
def test_stream_recovers_after_garbage_and_any_split(name, data):
    """Bug: after garbage the decoder stays off the frame grid (or locks onto a data byte) and later
    frames decode wrong or not at all."""
    make, frame_st, tail = STREAM[name]
    garbage = data.draw(st.binary(max_size=120), label="garbage")
    frames = data.draw(st.lists(frame_st, min_size=2, max_size=4), label="frames")
    stream = garbage + b"".join(f for f, _ in frames) + tail
    cuts = data.draw(st.lists(st.integers(0, len(stream)), max_size=8), label="cuts")
    want = [x for _, w in frames[1:] for x in w]
    dec, out = make(), []
    for chunk in split(stream, cuts):
        out += dec.feed(chunk, 1)
    assert pairs(out)[len(out) - len(want):] == approx(want)
    if not garbage:
        assert pairs(out) == approx([x for _, w in frames for x in w]) and dec.errors == 0


@pytest.mark.parametrize("name", sorted(STREAM))
@FUZZ
@given(st.data())
def test_stream_truncated_then_spliced(name, data):
    """A frame cut short, garbage spliced in, then whole frames: no raise, the frames after the first decode."""
    make, frame_st, tail = STREAM[name]
    first, _ = data.draw(frame_st, label="first")
    cut = data.draw(st.integers(0, len(first)), label="cut")
    junk = data.draw(st.binary(max_size=40), label="junk")
    frames = data.draw(st.lists(frame_st, min_size=2, max_size=3), label="frames")
    want = [x for _, w in frames[1:] for x in w]
    dec = make()
    out = dec.feed(first[:cut] + junk, 1)
    out += dec.feed(b"".join(f for f, _ in frames) + tail, 1)
    assert pairs(out)[len(out) - len(want):] == approx(want)


@pytest.mark.parametrize("name", sorted(DATAGRAM))
@FUZZ
@given(st.data())
def test_datagram_recovers_after_garbage_datagrams(name, data):
    """Bug: a garbage or truncated datagram leaves state behind that corrupts the next good one."""
    make, frame_st = DATAGRAM[name]
    valid, want = data.draw(frame_st, label="valid")
    junk = data.draw(st.lists(st.binary(max_size=80), max_size=4), label="junk")
    truncated = valid[:data.draw(st.integers(0, len(valid)), label="cut")]
    assert pairs(make().feed(valid, 1)) == approx(want)
    dec = make()
    for j in junk + [truncated, truncated + b"\x00garbage"]:
        dec.feed(j, 1)
    if name == "vmc":
        dec.pending.clear()  # a truncated Blend/Val may have parsed; Apply would release it too
    assert pairs(dec.feed(valid, 1)) == approx(want)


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
