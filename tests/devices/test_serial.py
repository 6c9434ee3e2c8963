"""Serial adapters against wire-level simulators on real pty pairs."""

from __future__ import annotations

import os

import pytest

import devices
from devices.sim.serial import PtyDevice

pytestmark = pytest.mark.devices
pytest.importorskip("serial")

EXPECT = {  # protocol: (bytes the host must send, a channel that must arrive)
    "5dt": (b"AD", "glove.index"),
    "5dt16": (b"", "glove.index_near"),
    "cyberglove": (b"S", "glove.s17"),
    "opengloves": (b"", "glove.pinky"),
    "fastrak": (b"O1,2,11,0\rO2,2,11,0\rO3,2,11,0\rO4,2,11,0\rfC", "glove.s1.qz"),
    "flock": (b"Y@", "glove.s1.roll"),
}


@pytest.fixture
def link(tmp_path):
    return str(tmp_path / "ttyGLOVE")


@pytest.mark.parametrize("protocol", sorted(EXPECT))
def test_handshake_and_stream(protocol, link, store, wait):
    sent_cmds, channel = EXPECT[protocol]
    with PtyDevice(protocol, link, rate=200, seed=3) as sim, \
            devices.open(f"serial://{link}?protocol={protocol}", alias="glove", store=store) as dev:
        assert wait(lambda: dev.decoder.frames >= 20)
        assert store.get(channel) is not None
        assert bytes(sim.commands).startswith(sent_cmds)
        assert dev.counters.errors == 0 and dev.decoder.errors == 0
        assert dev.state.value == "live"


def test_values_match_the_simulated_performer(link, store, wait):
    """The glove's bytes decode back to what the simulator encoded (within 1/255)."""
    seen = []
    dev = devices.make(f"serial://{link}?protocol=5dt", alias="glove", store=store)
    dev.subscribe(lambda alias, samples: seen.extend(samples))
    with PtyDevice("5dt", link, rate=200, seed=5) as sim, dev:
        assert wait(lambda: len(seen) >= 70)
    frames = [seen[i:i + 7] for i in range(0, 70, 7)]
    per = 1 / sim.rate
    # frame k of the stream carries the performer's values at k/rate; find the first one
    for k in range(sim.sent):
        v = sim.performer.values(k * per)
        if abs(v["index"] - frames[0][1].value) < 1 / 255 and abs(v["thumb"] - frames[0][0].value) < 1 / 255:
            break
    else:
        pytest.fail("first decoded frame matches no simulated frame")
    for j, f in enumerate(frames):
        v = sim.performer.values((k + j) * per)
        assert [s.channel for s in f] == ["thumb", "index", "middle", "ring", "little", "pitch", "roll"]
        assert f[2].value == pytest.approx(v["middle"], abs=1 / 255)
        assert f[5].value == pytest.approx(v["pitch"], abs=180 / 255)


def test_unplug_and_replug_survived_without_restart(link, store, wait):
    with PtyDevice("5dt", link, rate=200) as sim, \
            devices.open(f"serial://{link}?protocol=5dt&stale=0.3&retry_max=0.2", alias="glove",
                         store=store) as dev:
        assert wait(lambda: dev.decoder.frames >= 10)
        sim.unplug()
        assert wait(lambda: dev.state.value == "lost")
        before = store.get("glove.index")
        assert store.snapshot().stale("glove.index")  # lost: stale at once
        assert store.get("glove.index") == before  # the last value is kept while lost
        sim.plug()  # a new pty behind the same path; the glove must be asked again (A -> U, D)
        assert wait(lambda: dev.state.value == "live" and store.get("glove.index").seq > before.seq)
        assert dev.counters.reconnects >= 1
        assert bytes(sim.commands).count(b"A") >= 2
        assert not store.snapshot().stale("glove.index")


def test_silent_5dt_is_retried_not_raised(tmp_path, wait):
    """A port where nothing answers 'A': the handshake fails, is counted and retried."""
    master, slave = os.openpty()
    try:
        path = os.ttyname(slave)
        dev = devices.open(f"serial://{path}?protocol=5dt&answer=0.1&retry_max=0.1", alias="g")
        try:
            assert wait(lambda: dev.counters.errors >= 2)
            assert "did not answer" in dev.last_error and dev.state.value == "lost"
        finally:
            dev.close()
    finally:
        os.close(master)
        os.close(slave)
