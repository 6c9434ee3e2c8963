"""NaN and infinity from the wire: counted per device, dropped before the store, never in a take."""

from __future__ import annotations

import json
import socket
import struct

import pytest

import devices
from devices.decoders.osc import Osc, Vmc

NAN = b"\x7f\xc0\x00\x00"   # float32 quiet NaN, big-endian
INF = b"\x7f\x80\x00\x00"   # +inf
NINF = b"\xff\x80\x00\x00"  # -inf


def f32(x: float) -> bytes:
    return struct.pack(">f", x)


# "/g/xyz" ,fff  0.5 NaN 0.25
TRIPLE = b"/g/xyz\x00\x00,fff\x00\x00\x00\x00" + f32(0.5) + NAN + f32(0.25)
BLEND_INF = b"/VMC/Ext/Blend/Val\x00\x00,sf\x00jawOpen\x00" + INF
BLEND_OK = b"/VMC/Ext/Blend/Val\x00\x00,sf\x00mouthClose\x00\x00" + f32(0.5)
APPLY = b"/VMC/Ext/Blend/Apply\x00\x00\x00\x00"
BONE_NAN = (b"/VMC/Ext/Bone/Pos\x00\x00\x00,sfffffff\x00\x00\x00Head\x00\x00\x00\x00"
            + f32(1) + f32(2) + f32(3) + f32(0) + NINF + f32(0) + f32(1))


def test_osc_nonfinite_arguments_are_dropped_and_counted():
    """Bug: NaN/inf passed into the store and into takes as NaN/Infinity (invalid JSON)."""
    d = Osc()
    assert [(s.channel, s.value) for s in d.feed(TRIPLE)] == [("g.xyz", 0.5), ("g.xyz.2", 0.25)]
    assert d.nonfinite == 1 and d.errors == 0
    assert Osc(vectors=True).feed(TRIPLE) == []  # a vector with a NaN in it is no vector


def test_vmc_nonfinite_blend_and_pose_are_dropped_and_counted():
    """Bug: an infinite blend value or a NaN bone rotation went into the store."""
    d = Vmc()
    for dg in (BLEND_INF, BLEND_OK, BONE_NAN):
        assert d.feed(dg) == []
    assert [(s.channel, s.value) for s in d.feed(APPLY)] == [("mouthClose", 0.5)]
    assert d.nonfinite == 2 and d.errors == 0


@pytest.mark.devices
def test_take_of_nonfinite_input_is_strict_json(tmp_path, store, wait):
    """Bug: a take recorded NaN/Infinity from the wire; strict JSON readers (Foxglove) reject the file."""
    pytest.importorskip("mcap")
    from mcap.reader import NonSeekingReader

    from devices.recording import Recorder

    path = str(tmp_path / "nan.mcap")
    osc = devices.make("osc://127.0.0.1:0", alias="osc", store=store)
    vmc = devices.make("vmc://127.0.0.1:0", alias="vmc", store=store)
    lp = devices.make("loop://nan-push", alias="lp", store=store)  # samples pushed in-process, no decoder
    with Recorder(path) as rec:
        for d in (osc, vmc, lp):
            rec.attach(d)
            d.open()
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.sendto(TRIPLE, osc.address)
        for dg in (BLEND_INF, BLEND_OK, BONE_NAN, APPLY):
            s.sendto(dg, vmc.address)
        lp.push("x", float("nan"))
        lp.push("v", (1.0, float("inf")))
        lp.push("x", 0.75)
        assert wait(lambda: store.get("osc.g.xyz.2") and store.get("vmc.mouthClose") and store.get("lp.x"))
        for d in (osc, vmc, lp):
            d.close()

    def strict(name):
        raise ValueError(f"non-JSON constant {name}")

    seen = {}
    with open(path, "rb") as f:
        for _schema, channel, message in NonSeekingReader(f).iter_messages():
            for item in json.loads(message.data, parse_constant=strict)["samples"]:
                seen[f"{channel.topic}.{item['channel']}"] = item["value"]
    assert seen == {"osc.g.xyz": 0.5, "osc.g.xyz.2": 0.25, "vmc.mouthClose": 0.5, "lp.x": 0.75}
    assert (osc.counters.nonfinite, vmc.counters.nonfinite, lp.counters.nonfinite) == (1, 2, 2)
    assert store.get("lp.x").value == 0.75 and store.get("lp.v") is None and store.get("osc.g.xyz.1") is None
