"""Hostile OSC: datagrams that lie about their sizes, tags and padding, offline and against a live vmc://.

The datagrams are built here from the OSC 1.0 spec (int32 big-endian sizes,
NUL-padded strings, ``#bundle\\0`` + timetag + sized elements), not with our
encoder, and every byte that holds structure is recorded so it can be broken on
purpose: element sizes, type tags, padding.
"""

from __future__ import annotations

import logging
import random
import socket
import struct
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import devices
from devices.decoders.osc import Osc, Vmc

pytest.importorskip("pythonosc")

NEGATIVE_SIZE = (b"#bundle\x00" + b"\x00" * 7 + b"\x01" + struct.pack(">i", -4)
                 + b"/a\x00\x00,f\x00\x00" + struct.pack(">f", 1.0))
"""The datagram of the report: a bundle whose one element claims size -4 (python-osc loops forever)."""


class Dgram:
    """OSC bytes under construction, with the offsets of every structural byte."""

    def __init__(self) -> None:
        self.b = bytearray()
        self.sizes: list[int] = []    # offsets of bundle element sizes (int32)
        self.tags: list[int] = []     # offsets of type tag characters (after ',')
        self.pads: list[int] = []     # offsets of padding bytes after a string's terminator
        self.bundle_ends: dict[int, int] = {}  # element size offset -> end of its enclosing bundle

    def string(self, s: bytes) -> None:
        self.b += s + b"\x00"
        while len(self.b) % 4:
            self.pads.append(len(self.b))
            self.b.append(0)


def put_message(d: Dgram, address: str, args: list) -> None:
    """args: (tag, value) pairs; tags i f s b T F N I."""
    d.string(address.encode())
    if not args:
        return
    tag_at = len(d.b) + 1
    d.string(b"," + "".join(t for t, _ in args).encode())
    d.tags += range(tag_at, tag_at + len(args))
    for t, v in args:
        if t == "i":
            d.b += struct.pack(">i", v)
        elif t == "f":
            d.b += struct.pack(">f", v)
        elif t == "s":
            d.string(v.encode())
        elif t == "b":
            d.b += struct.pack(">i", len(v)) + v + b"\x00" * (-len(v) % 4)


def put_bundle(d: Dgram, elements: list) -> None:
    """elements: ("msg", address, args) or ("bundle", [elements])."""
    d.b += b"#bundle\x00" + b"\x00" * 7 + b"\x01"
    open_sizes = []
    for e in elements:
        at = len(d.b)
        d.b += b"\x00\x00\x00\x00"
        d.sizes.append(at)
        open_sizes.append(at)
        if e[0] == "msg":
            put_message(d, e[1], e[2])
        else:
            put_bundle(d, e[1])
        d.b[at:at + 4] = struct.pack(">i", len(d.b) - at - 4)
    for at in open_sizes:
        d.bundle_ends[at] = len(d.b)


def build(tree) -> Dgram:
    d = Dgram()
    if tree[0] == "msg":
        put_message(d, tree[1], tree[2])
    else:
        put_bundle(d, tree[1])
    return d


def expected(tree) -> list[tuple[str, float]]:
    """(channel, value) the generic decoder must give for a well-formed tree (from the spec's values)."""
    if tree[0] == "bundle":
        return [x for e in tree[1] for x in expected(e)]
    _, address, args = tree
    nums = []
    for t, v in args:
        if t in "if":
            nums.append(float(v))
        elif t in "TF":
            nums.append(1.0 if t == "T" else 0.0)
    ch = address.lstrip("/").replace("/", ".")
    return [(ch if k == 0 else f"{ch}.{k}", n) for k, n in enumerate(nums)]


# -- strategies --------------------------------------------------------------------------
f32 = st.floats(-1e6, 1e6, width=32, allow_nan=False)
arg = st.one_of(
    st.tuples(st.just("f"), f32), st.tuples(st.just("i"), st.integers(-2**31, 2**31 - 1)),
    st.tuples(st.just("s"), st.text("abcxyz_", max_size=9)),
    st.tuples(st.just("b"), st.binary(max_size=9)),
    st.tuples(st.sampled_from("TFNI"), st.none()),
)
address = st.lists(st.from_regex(r"[a-z][a-z0-9]{0,6}", fullmatch=True), min_size=1, max_size=3).map(
    lambda p: "/" + "/".join(p))
message = st.tuples(st.just("msg"), address, st.lists(arg, max_size=4))
tree = st.recursive(message, lambda inner: st.tuples(st.just("bundle"), st.lists(inner, max_size=4)),
                    max_leaves=8)
UNKNOWN_TAGS = b"aegjklnopquvwxyzABCDEGHJKLMOPQRUVWXYZ0"
FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def mutate(d: Dgram, how: str, r: random.Random) -> bytes | None:
    """A copy of `d` broken in one structural place; None when `d` has no such place.

    Every mutation here makes the datagram malformed by the spec's own rules.
    """
    b = bytearray(d.b)
    if how == "size" and d.sizes:
        at = r.choice(d.sizes)
        cur = struct.unpack(">i", b[at:at + 4])[0]
        room = d.bundle_ends[at] - at - 4
        new = r.choice([-4, -1, -2**31, 0, cur + r.choice([1, 2, 3, -1, -2, -3]), room + 4, 2**31 - 4])
        if new == cur or (new > 0 and new % 4 == 0 and new <= room):
            new = -4
        b[at:at + 4] = struct.pack(">i", new)
    elif how == "tag" and d.tags:
        b[r.choice(d.tags)] = r.choice(UNKNOWN_TAGS)
    elif how == "pad" and d.pads:
        b[r.choice(d.pads)] = r.randrange(1, 256)
    elif how == "cut" and len(b) > 1:
        cut = r.randrange(1, len(b))
        b = b[:cut if cut % 4 else cut - 1]
    elif how == "deep":
        inner = bytes(d.b) if d.b.startswith(b"#bundle") else None
        if inner is None:
            return None
        for _ in range(9):  # wrap nine more levels: deeper than any sender nests
            inner = b"#bundle\x00" + b"\x00" * 7 + b"\x01" + struct.pack(">i", len(inner)) + inner
        return inner
    else:
        return None
    return bytes(b)


# -- offline ------------------------------------------------------------------------------
def test_negative_element_size_is_counted_not_looped(hang_guard):
    """Bug: python-osc's bundle parser loops forever on an element of size -4 (the device thread hangs)."""
    dec = Vmc()
    with hang_guard(5):
        assert dec.feed(NEGATIVE_SIZE, 1) == []
    assert dec.errors == 1 and dec.dropped == len(NEGATIVE_SIZE)
    assert "size -4" in dec.last_error
    good = b"/VMC/Ext/T\x00\x00,f\x00\x00" + struct.pack(">f", 2.5)
    assert [(s.channel, s.value) for s in dec.feed(good, 2)] == [("time", 2.5)]


def test_nested_bundles_are_bounded_and_sizes_must_fit(hang_guard):
    """Bug: unbounded nesting and sizes running past their bundle reach python-osc (recursion, misparse)."""
    msg = b"/x\x00\x00,f\x00\x00" + struct.pack(">f", 0.5)
    deep = msg
    for _ in range(20):
        deep = b"#bundle\x00" + b"\x00" * 7 + b"\x01" + struct.pack(">i", len(deep)) + deep
    past = b"#bundle\x00" + b"\x00" * 7 + b"\x01" + struct.pack(">i", len(msg) + 4) + msg
    odd = b"#bundle\x00" + b"\x00" * 7 + b"\x01" + struct.pack(">i", len(msg) - 2) + msg
    dec = Osc()
    reasons = []
    with hang_guard(5):
        for bad in (deep, past, odd):
            assert dec.feed(bad, 1) == []
            reasons.append(dec.last_error)
    assert dec.errors == 3
    assert "nested deeper than 8" in reasons[0]
    assert f"size {len(msg) + 4}" in reasons[1] and f"size {len(msg) - 2}" in reasons[2]
    shallow = msg
    for _ in range(3):
        shallow = b"#bundle\x00" + b"\x00" * 7 + b"\x01" + struct.pack(">i", len(shallow)) + shallow
    assert [(s.channel, s.value) for s in dec.feed(shallow, 1)] == [("x", 0.5)]


def test_impulse_symbol_and_char_tags_log_nothing(caplog):
    """Bug: python-osc logs a warning on the root logger for every 'I' argument (one per packet at 1 kHz)."""
    d = Dgram()
    put_message(d, "/knob", [("I", None), ("f", 0.25), ("i", 3)])
    sym = b"/sym\x00\x00\x00\x00,Sf\x00" + b"ab\x00\x00" + struct.pack(">f", 0.5)
    char = b"/chr\x00\x00\x00\x00,cf\x00" + b"\x00\x00\x00A" + struct.pack(">f", 0.75)
    dec = Osc()
    with caplog.at_level(logging.DEBUG):
        out = dec.feed(bytes(d.b), 1) + dec.feed(sym, 1) + dec.feed(char, 1)
    assert [(s.channel, s.value) for s in out] == [("knob", 0.25), ("knob.1", 3.0), ("sym", 0.5), ("chr", 0.75)]
    assert caplog.records == [] and dec.errors == 0


@FUZZ
@given(t=tree, how=st.sampled_from(["size", "tag", "pad", "cut", "deep"]), seed=st.integers(0, 2**32 - 1))
def test_structured_mutations_are_counted_and_never_hang(t, how, seed, hang_guard):
    """Bug: a datagram with a broken size, tag or padding hangs, raises, half-applies or goes uncounted."""
    d = build(t)
    bad = mutate(d, how, random.Random(seed))
    dec = Osc()
    with hang_guard(5):
        if bad is not None:
            assert dec.feed(bad, 1) == []
            assert dec.errors == 1 and dec.frames == 0 and dec.last_error
        good = dec.feed(bytes(d.b), 2)
    assert [(s.channel, s.value) for s in good] == expected(t)
    assert dec.errors == (bad is not None) and dec.frames == 1


@FUZZ
@given(t=tree, flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), min_size=1, max_size=6))
def test_byte_flips_anywhere_are_each_decoded_or_counted(t, flips, hang_guard):
    """Bug: some flipped byte makes the decoder hang, raise, or neither decode nor count the datagram."""
    b = bytearray(build(t).b)
    for at, v in flips:
        b[at % len(b)] = v
    dec = Osc()
    with hang_guard(5):
        dec.feed(bytes(b), 1)
    assert dec.frames + dec.errors == 1


# -- live -----------------------------------------------------------------------------------
def _malformed(n: int, seed: int) -> list[bytes]:
    """`n` datagrams, each broken in one structural place (spec-invalid by construction)."""
    r = random.Random(seed)
    out = [NEGATIVE_SIZE]
    while len(out) < n:
        names = [f"leak{len(out)}_{k}" for k in range(r.randint(1, 3))]
        elems = [("msg", "/VMC/Ext/Blend/Val", [("s", nm), ("f", 0.5)]) for nm in names]
        elems.append(("msg", "/VMC/Ext/Blend/Apply", []))
        tree_ = ("bundle", elems if r.random() < 0.7 else [("bundle", elems)])
        bad = mutate(build(tree_), r.choice(["size", "tag", "pad", "cut", "deep"]), r)
        if bad is not None:
            out.append(bad)
    return out


@pytest.mark.devices
def test_live_vmc_survives_hostile_datagrams_and_stays_idle(store, wait):
    """Bug: one negative-size bundle hangs a live vmc:// input: later messages never arrive, 0 errors,
    the thread spins."""
    bad = _malformed(200, seed=13)
    with devices.open("vmc://127.0.0.1:0", alias="face", store=store) as dev:
        addr = dev.address
        clock = time.pthread_getcpuclockid(dev._thread.ident)
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for k, d in enumerate(bad):
            s.sendto(d, addr)
            if k % 50 == 49:
                time.sleep(0.01)  # let the receiver drain: the test is about parsing, not buffers
        good = Dgram()
        put_bundle(good, [("msg", "/VMC/Ext/Blend/Val", [("s", "jawOpen"), ("f", 0.75)]),
                          ("msg", "/VMC/Ext/Blend/Apply", [])])
        s.sendto(bytes(good.b), addr)
        assert wait(lambda: store.get("face.jawOpen") is not None), getattr(dev.decoder, "last_error", "")
        assert store.get("face.jawOpen").value == 0.75
        assert wait(lambda: dev.counters.parse_errors == len(bad))
        assert not [c for c in store.channels() if "leak" in c]  # nothing of a broken bundle applied
        assert dev.counters.errors == 0 and dev.state.value == "live"
        cpu0 = time.clock_gettime(clock)
        time.sleep(1.0)
        idle_cpu = time.clock_gettime(clock) - cpu0
        # a waiting receiver wakes 10 times a second for microseconds; a spinning one uses the core
        assert idle_cpu < 0.1, f"device thread used {idle_cpu:.3f} s of CPU in 1 s with nothing to do"
        s.sendto(b"/VMC/Ext/T\x00\x00,f\x00\x00" + struct.pack(">f", 9.0), addr)
        assert wait(lambda: store.get("face.time") is not None)
