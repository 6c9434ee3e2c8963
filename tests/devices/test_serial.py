"""Serial adapters against wire-level simulators on real pty pairs."""

from __future__ import annotations

import math
import os
import time

import pytest

import devices
from devices.sim.serial import PtyDevice

pytestmark = pytest.mark.devices
pytest.importorskip("serial")

INCH = 0.0254
FINGERS = ("thumb", "index", "middle", "ring", "little")


def _euler(v):
    """(az, el, roll) degrees of the performer's quaternion: azimuth about Z, elevation about Y, roll about X."""
    w, x, y, z = v["s1.qw"], v["s1.qx"], v["s1.qy"], v["s1.qz"]
    return (math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))),
            math.degrees(math.asin(2 * (w * y - z * x))),
            math.degrees(math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))))


def want(protocol: str, v: dict, url: str) -> dict:
    """{channel: (value, tolerance)} a frame carrying performer values `v` must decode to: the
    value from the protocol's units, the tolerance its resolution on the wire."""
    if protocol == "5dt":
        return {**{c: (v[c], 1 / 255) for c in FINGERS}, "pitch": (v["pitch"], 180 / 255), "roll": (v["roll"], 180 / 255)}
    if protocol == "5dt16":  # the simulator repeats the five fingers over the 16 sensors
        names = ("thumb_near thumb_far thumb_index index_near index_far index_middle middle_near "
                 "middle_far middle_ring ring_near ring_far ring_little little_near little_far").split()
        return {n: (v[FINGERS[k % 5]], 1 / 4095) for k, n in enumerate(names)}
    if protocol == "cyberglove":
        return {f"s{k}": (v[FINGERS[k % 5]], 1 / 253) for k in range(18)}
    if protocol == "opengloves":
        return {("pinky" if c == "little" else c): (v[c], 1 / 1023) for c in FINGERS}
    if protocol == "fastrak":
        return {f"s1.{c}": (v[f"s1.{c}"], 1e-6) for c in ("x", "y", "z", "qw", "qx", "qy", "qz")}
    rng = 144 if "range=144" in url else 36  # flock: 14 bits of a 16-bit word reach the host
    az, el, roll = _euler(v)
    return {**{f"s1.{c}": (v[f"s1.{c}"], 4 * rng / 32768 * INCH) for c in "xyz"},
            "s1.az": (az, 4 * 180 / 32768), "s1.el": (el, 4 * 180 / 32768), "s1.roll": (roll, 4 * 180 / 32768)}


def _match(frame: dict, expect: dict) -> bool:
    return all(abs(frame[c] - x) <= tol + 1e-9 for c, (x, tol) in expect.items())


def assert_stream_matches(sim, frames: list, url: str, protocol: str, n: int = 20) -> None:
    """`frames` (channel dicts, in order) are the performer's frames k, k+1, ... for some k: nothing
    lost, nothing out of place, every value within the protocol's resolution."""
    period = 1 / sim.rate
    for k in range(sim.sent + 1):
        if _match(frames[0], want(protocol, sim.performer.values(k * period), url)):
            break
    else:
        pytest.fail(f"first decoded frame {frames[0]} matches none of the {sim.sent} simulated frames")
    for j, f in enumerate(frames[:n]):
        expect = want(protocol, sim.performer.values((k + j) * period), url)
        assert set(expect) <= set(f)
        for c, (x, tol) in expect.items():
            assert f[c] == pytest.approx(x, abs=tol + 1e-9), (j, c)


def collect(dev) -> list:
    """Subscribe: the device's samples as {channel: value} frames (a batch may hold several: a
    channel seen again starts the next frame)."""
    frames = []

    def listener(alias, samples):
        cur = {}
        for s in samples:
            if s.channel in cur:
                frames.append(cur)
                cur = {}
            cur[s.channel] = s.value
        frames.append(cur)

    dev.subscribe(listener)
    return frames


@pytest.fixture
def link(tmp_path):
    return str(tmp_path / "ttyGLOVE")


URLS = {
    "5dt": "protocol=5dt", "5dt16": "protocol=5dt16", "cyberglove": "protocol=cyberglove&sensors=18",
    "opengloves": "protocol=opengloves", "fastrak": "protocol=fastrak", "flock": "protocol=flock&range=144",
}


@pytest.mark.parametrize("protocol", sorted(URLS))
def test_stream_decodes_to_the_performers_values(protocol, link, store, wait):
    """Bug: a protocol whose handshake or decoding is off still 'works' as long as some channel appears
    (the old test's only check). The simulators stream only once asked as the manuals say
    (5DT A/U then D, CyberGlove S, FASTRAK C, Flock @); the values must come through exactly."""
    url = f"serial://{link}?{URLS[protocol]}"
    with PtyDevice(protocol, link, rate=200, seed=3, flock_range=144) as sim:
        dev = devices.make(url, alias="g", store=store)
        frames = collect(dev)
        with dev:
            assert wait(lambda: len(frames) >= 25)
            assert dev.counters.errors == 0 and dev.decoder.errors == 0 and dev.state.value == "live"
        assert_stream_matches(sim, frames[1:], url, protocol)  # the first may predate the sim's k=0 pacing


def test_fastrak_ascii_power_up_stream_is_decoded(link, store, wait):
    """Bug: FASTRAK ASCII records (the power-up default: position, Euler angles, CR LF) were all errors."""
    with PtyDevice("fastrak", link, rate=200, seed=4, streaming=True) as sim:  # left streaming, never set up
        dev = devices.make(f"serial://{link}?protocol=fastrak&handshake=0", alias="t", store=store)
        frames = collect(dev)
        with dev:
            assert wait(lambda: len(frames) >= 25)
        assert dev.decoder.ascii_records >= 25 and dev.decoder.errors == 0
    period = 1 / sim.rate
    first = frames[1]
    for k in range(sim.sent):
        v = sim.performer.values(k * period)
        if abs(first["s1.x"] - v["s1.x"]) <= 0.005 * INCH and abs(first["s1.y"] - v["s1.y"]) <= 0.005 * INCH:
            break
    for j, f in enumerate(frames[1:21]):
        v = sim.performer.values((k + j) * period)
        for c in "xyz":
            assert f[f"s1.{c}"] == pytest.approx(v[f"s1.{c}"], abs=0.005 * INCH + 1e-12)  # Sxxx.xx inches
        for c, a in zip(("az", "el", "roll"), _euler(v)):
            assert f[f"s1.{c}"] == pytest.approx(a, abs=0.005 + 1e-9)  # Sxxx.xx degrees


def test_flock_left_streaming_another_format_is_stopped_before_set_up(link, store, wait):
    """Bug: a bird still streaming pos_quat from an earlier session fed 14-byte records into the
    12-byte pos_angles decoder (garbage values); 'B' first stops it, and its backlog is dropped."""
    with PtyDevice("flock", link, rate=200, seed=5, flock_range=144, flock_format="pos_quat",
                   streaming=True) as sim:
        time.sleep(0.2)  # a backlog of old-format records waits in the port
        url = f"serial://{link}?protocol=flock&range=144"
        dev = devices.make(url, alias="g", store=store)
        frames = collect(dev)
        with dev:
            assert wait(lambda: len(frames) >= 25)
        assert dev.decoder.errors == 0 and sim.flock_format == "pos_angles"
    assert_stream_matches(sim, frames, url, "flock")


def test_flock_standard_range_saturates_instead_of_wrapping(link, store, wait):
    """Bug: the simulator wrapped positions beyond +-36 in into the negative (a head at 1.5 m read -1.4 m)."""
    with PtyDevice("flock", link, rate=200, seed=5):
        with devices.open(f"serial://{link}?protocol=flock", alias="g", store=store) as dev:
            assert wait(lambda: dev.decoder.frames >= 10)
    assert store.get("g.s1.y").value == pytest.approx(32767 * 36 / 32768 * INCH, abs=4 * 36 / 32768 * INCH)


def test_flock_group_mode_names_each_bird_by_its_address(link, store, wait):
    """Bug: group mode (several birds, an address byte after each record) was not understood."""
    with PtyDevice("flock", link, rate=200, seed=6, flock_range=144, flock_address=3):
        with devices.open(f"serial://{link}?protocol=flock&group=1&range=144", alias="g", store=store) as dev:
            assert wait(lambda: dev.decoder.frames >= 10)
            assert dev.decoder.errors == 0
    assert store.get("g.s3.x") is not None and store.get("g.s1.x") is None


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


def test_fastrak_with_three_stations_streams_the_head_and_both_wrists(link, store, wait):
    """Catches a simulated FASTRAK that sends station 1 only (the body performer's wrists, stations 2
    and 3, never reach the show), or records of one station decoded into another's channels: each
    station's binary records decode, in order, to that station's performer values."""
    with PtyDevice("fastrak", link, rate=200, seed=6, stations=3) as sim:
        dev = devices.make(f"serial://{link}?protocol=fastrak", alias="b", store=store)
        got: list = []
        dev.subscribe(lambda alias, samples: got.extend((s.channel, s.value) for s in samples))
        with dev:
            assert wait(lambda: sum(c == "s3.qz" for c, _ in got) >= 25)
            assert dev.counters.errors == 0 and dev.decoder.errors == 0
    period = 1 / sim.rate
    for n in (1, 2, 3):
        names = [f"s{n}.{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
        rows = {c: [v for ch, v in got if ch == c][1:21] for c in names}
        start = next(k for k in range(sim.sent + 1)  # the record the first one kept is
                     if all(abs(sim.performer.values(k * period)[c] - rows[c][0]) <= 1e-6 for c in names))
        for j in range(20):
            v = sim.performer.values((start + j) * period)
            for c in names:
                assert rows[c][j] == pytest.approx(v[c], abs=1e-6), (c, j)
