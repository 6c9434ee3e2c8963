"""Recording takes (MCAP), reading them back, replaying them, and surviving SIGKILL."""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import time

import pytest

import devices
from devices.recording import Recorder
from devices.take import read_take, take_info

pytest.importorskip("mcap")
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SIMS = {"glove": "sim://glove?seed=1&rate=120&noise=0.01", "body": "sim://tracker?seed=2&rate=120",
        "face": "sim://face?seed=3&rate=60&noise=0.02"}


def make_take(path: str, seconds: float) -> dict:
    """Record the three simulated performers for `seconds` of virtual time (faster than realtime).

    Returns what each device produced, in order: {alias: [(channel, value, host_ns), ...]}.
    """
    produced: dict = {a: [] for a in SIMS}
    start = time.monotonic_ns()
    store = devices.ChannelStore()
    devs = []
    with Recorder(path) as rec:
        for alias, url in SIMS.items():
            d = devices.make(f"{url}&realtime=0&duration={seconds}", alias=alias, store=store)
            d.start_ns = start  # one virtual clock for all three
            d.subscribe(lambda a, samples: produced[a].extend((s.channel, s.value, s.host_ns) for s in samples))
            rec.attach(d)
            devs.append(d)
        for d in devs:
            d.open()
        for d in devs:
            assert d.wait_ended(60)
    return produced


@pytest.fixture(scope="module")
def take60(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("take") / "take60.mcap")
    return path, make_take(path, 60.0)


def cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "runtime.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def test_take_holds_every_sample_with_a_json_schema(take60):
    path, produced = take60
    take = read_take(path)
    assert take.complete and take.error is None
    assert take.devices == {a: f"{u}&realtime=0&duration=60.0" for a, u in SIMS.items()}
    off = take.monotonic_offset_ns  # log time = the host's monotonic time + the take's fixed offset
    for alias, seq in produced.items():
        assert [(s.channel, s.value, s.host_ns - off) for _, s in take.samples(alias)] == seq
    assert take.duration_s == pytest.approx(60.0, abs=0.02)
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    schema = next(iter(summary.schemas.values()))
    assert schema.encoding == "jsonschema" and json.loads(schema.data)["type"] == "object"
    assert {c.message_encoding for c in summary.channels.values()} == {"json"}
    assert sorted(c.topic for c in summary.channels.values()) == sorted(SIMS)


def test_60s_take_of_three_devices_replays_sample_exact(take60):
    path, produced = take60
    take = read_take(path)
    order = [(a, s.channel, s.value) for a, s in take.samples()]
    seen = []
    store = devices.ChannelStore()
    dev = devices.make(f"replay://{path}?speed=0", alias="replay", store=store)
    dev.subscribe(lambda alias, samples: seen.extend((alias, s.channel, s.value) for s in samples))
    dev.open()
    assert dev.wait_ended(120)
    assert seen == order  # values and order, all three devices interleaved by time
    for alias, seq in produced.items():
        assert [(c, v) for a, c, v in seen if a == alias] == [(c, v) for c, v, _ in seq]
    assert store.get("face.jawOpen").value == [v for a, c, v in order if c == "jawOpen"][-1]


def _timing_errors(path: str) -> list[float]:
    """Replay at speed 1; per batch: |emitted offset - recorded offset| in ms."""
    take = read_take(path)
    emitted = []
    dev = devices.make(f"replay://{path}?speed=1")
    dev.subscribe(lambda alias, samples: emitted.append(samples[0].host_ns))
    dev.open()
    assert dev.wait_ended(take.duration_s * 3 + 30)
    rec = [b.log_ns for b in take.batches]
    assert len(emitted) == len(rec)
    return [abs((e - emitted[0]) - (r - rec[0])) / 1e6 for e, r in zip(emitted, rec)]


def test_replay_timing_within_2ms(tmp_path):
    """Median timing error of a replay at speed 1 stays under 2 ms (robust to a loaded machine), over the
    whole take and over its last quarter: each batch is due at its own time from the start, so waits'
    oversleep never adds up (it would, ~0.1 ms a wait over ~900 batches, scheduled from the one before).
    A 60 s take proved nothing more than these 3 s: the same ~300 batches a second."""
    path = str(tmp_path / "take3.mcap")
    make_take(path, 3.0)
    errors = _timing_errors(path)
    end = errors[-len(errors) // 4:]
    assert len(errors) > 800 and statistics.median(errors) < 2.0, f"median {statistics.median(errors):.3f} ms"
    assert statistics.median(end) < 2.0, f"median of the last quarter {statistics.median(end):.3f} ms"


def test_replay_options(take60, wait):
    path, produced = take60
    with pytest.raises(ValueError, match="speed"):
        devices.open(f"replay://{path}?speed=-1")
    store = devices.ChannelStore()
    d = devices.open(f"replay://{path}?speed=0&device=face", alias="f2", store=store)
    assert d.wait_ended(60)
    assert d.counters.samples == len(produced["face"])
    assert all(c.startswith("f2.") for c in store.channels())
    assert "glove.index" in devices.channels(f"replay://{path}")


def test_the_devices_of_one_take_read_it_once_and_a_changed_take_again(take60, monkeypatch):
    """Catches: each replay device of one take reading (and inflating) the whole take again on its own thread
    after the show starts: the weather show's devices spent 1.5 s each at load 12 before their first sample,
    each starting its clock one reading later than the one before. Also: a take changed on disk (still being
    recorded, or replaced) replayed from a stale reading, and `render`/`demo` reading a take for its timeline
    and again for its sound."""
    from collections import OrderedDict

    from devices import take as takes

    path, produced = take60
    reads = []
    real = takes.read_take
    monkeypatch.setattr(takes, "read_take", lambda p: reads.append(p) or real(p))
    monkeypatch.setattr(takes, "_TAKES", OrderedDict())   # nothing read before this test
    assert "glove.index" in devices.channels(f"replay://{path}")  # the start-up line's channel list
    store = devices.ChannelStore()
    devs = [devices.open(f"replay://{path}?speed=0&device={a}", alias=f"r{a}", store=store) for a in SIMS]
    try:
        assert all(d.wait_ended(60) for d in devs)
        assert [d.counters.samples for d in devs] == [len(produced[a]) for a in SIMS]
    finally:
        for d in devs:
            d.close()
    assert reads == [path]
    st = os.stat(path)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # the file changed (same size)
    d = devices.open(f"replay://{path}?speed=0&device=face", alias="again", store=store)
    try:
        assert d.wait_ended(60) and d.counters.samples == len(produced["face"])
    finally:
        d.close()
    assert reads == [path, path]
    from runtime.show.takes import read_show_take

    assert read_show_take(path).take is read_show_take(path).take  # a render's timeline and its sound
    assert reads == [path, path]


@pytest.mark.devices
def test_recorder_killed_with_sigkill_leaves_a_readable_take(tmp_path):
    path = str(tmp_path / "killed.mcap")
    proc = subprocess.Popen([sys.executable, "-m", "runtime.cli", "record", "--quiet",
                             "--input", "g=sim://glove?rate=200", "--input", "b=sim://tracker?rate=100",
                             "-o", path], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        def flushed():
            try:
                return take_info(path)["devices"].get("g", {}).get("samples", 0) > 0
            except devices.DeviceError:
                return False
        deadline = time.monotonic() + 30
        while not flushed() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(1.5)
        kill_ns = time.monotonic_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    r = cli("take", "info", path, "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["complete"] is False and info["devices"]["g"]["samples"] > 0
    assert info["devices"]["b"]["channels"]["s1.qw"] > 0
    take = read_take(path)
    last = max(b.log_ns for b in take.batches) - take.monotonic_offset_ns  # the recorder's monotonic time
    assert info["started_utc"] and info["monotonic_offset_ns"] == take.monotonic_offset_ns  # written first
    # flushed every second; 1 s of slack for a loaded machine
    assert kill_ns - last < 2.0e9, f"lost {(kill_ns - last) / 1e9:.2f} s"
    text = cli("take", "info", path)
    assert text.returncode == 0 and "unfinished, recovered" in text.stdout


@pytest.mark.devices
def test_record_cli_take_info_and_replay_to_osc(tmp_path, wait):
    path = str(tmp_path / "cli.mcap")
    r = cli("record", "--input", "g=sim://glove?rate=100&duration=1&realtime=0",
            "--input", "f=sim://face?rate=50&duration=1&realtime=0", "-o", path)
    assert r.returncode == 0, r.stderr
    assert "g: 700" in r.stderr  # the live line of counts per device
    info = json.loads(cli("take", "info", path, "--json").stdout)
    assert set(info) >= {"duration_s", "devices"}
    assert info["devices"]["g"]["samples"] == 700 and info["devices"]["g"]["channels"]["index"] == 100
    assert info["devices"]["f"]["url"].startswith("sim://face") and info["complete"]
    store = devices.ChannelStore()
    with devices.open("osc://127.0.0.1:0", alias="net", store=store) as rx:
        r = cli("replay", path, "--to", f"osc://127.0.0.1:{rx.address[1]}", "--speed", "0")
        assert r.returncode == 0, r.stderr
        assert wait(lambda: rx.counters.samples == 700 + 50 * 52)
    take = read_take(path)
    last_index = [s.value for a, s in take.samples("g") if s.channel == "index"][-1]
    assert store.get("net.g.index").value == pytest.approx(last_index, rel=1e-6)  # float32 on the wire
    bad = cli("take", "info", str(tmp_path / "missing.mcap"))
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "error" in bad.stderr


@pytest.mark.devices
def test_wire_level_take_of_three_devices_replays_sample_exact(tmp_path, jack, wait):
    """A glove on a pty, a face tracker over VMC/UDP and a fader desk on a JACK port, recorded
    for real; the replay gives back every sample, values and order, with the recorded spacing."""
    from devices.sim.network import JackMidiDesk, UdpPerformer
    from devices.sim.serial import PtyDevice

    link = str(tmp_path / "ttyGLOVE")
    path = str(tmp_path / "wire.mcap")
    store = devices.ChannelStore()
    with PtyDevice("5dt", link, rate=100) as glove_sim, JackMidiDesk("mimesys-take", rate=50) as desk_sim:
        devs = [devices.make(f"serial://{link}?protocol=5dt", alias="glove", store=store),
                devices.make("vmc://127.0.0.1:0", alias="face", store=store),
                devices.make("midi://mimesys-take?hires=1-5", alias="desk", store=store)]
        with Recorder(path) as rec:
            for d in devs:
                rec.attach(d)
                d.open()
            with UdpPerformer("face", f"vmc://127.0.0.1:{devs[1].address[1]}", rate=60):
                assert wait(lambda: all(d.counters.samples > 0 for d in devs))
                time.sleep(2.0)
            for d in devs:
                d.close()
    assert glove_sim.sent > 0 and desk_sim.sent > 0
    take = read_take(path)
    info = take_info(path)
    assert {a: info["devices"][a]["samples"] for a in ("glove", "face", "desk")} == \
        {d.alias: d.counters.samples for d in devs}
    assert info["devices"]["desk"]["channels"]["cc.1.1"] > 0 and "jawOpen" in info["devices"]["face"]["channels"]
    seen = []
    r = devices.make(f"replay://{path}?speed=0")
    r.subscribe(lambda alias, samples: seen.extend((alias, s.channel, s.value) for s in samples))
    r.open()
    assert r.wait_ended(60)
    assert seen == [(a, s.channel, s.value) for a, s in take.samples()]
    assert statistics.median(_timing_errors(path)) < 2.0


@pytest.mark.devices
def test_record_stops_cleanly_on_sigterm_and_replay_prints(tmp_path):
    path = str(tmp_path / "term.mcap")
    proc = subprocess.Popen([sys.executable, "-m", "runtime.cli", "record", "--input", "g=sim://glove?rate=50",
                             "-o", path], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (not os.path.exists(path) or os.path.getsize(path) < 2000):
            time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "g: " in err and "samples from 1 devices" in out  # the live line, then the summary
    info = take_info(path)
    assert info["complete"] and info["devices"]["g"]["samples"] > 0
    r = cli("replay", path, "--speed", "0")
    assert r.returncode == 0
    lines = r.stdout.splitlines()
    assert len(lines) == info["devices"]["g"]["samples"] and lines[0].split()[1] == "g.thumb"


def test_log_time_is_wall_clock_with_the_offset_kept(tmp_path):
    """Bug: log times were CLOCK_MONOTONIC (a take started at 1970-01-01 00:11:20 in Foxglove)."""
    path = str(tmp_path / "wall.mcap")
    wall0 = time.time_ns()
    skew = time.time_ns() - time.monotonic_ns()  # this host's wall - monotonic, measured here
    with Recorder(path) as rec:
        rec.write("g", [devices.Sample("x", 1.0, time.monotonic_ns())])
    take = read_take(path)
    assert abs(take.monotonic_offset_ns - skew) < 1e9  # same clocks read twice: within a second
    assert abs(take.batches[0].log_ns - wall0) < 60e9  # today, not 1970
    meta = take.metadata["mimesys.take"]
    import datetime
    started = datetime.datetime.fromisoformat(meta["started_utc"])
    assert abs(started.timestamp() - wall0 / 1e9) < 60 and meta["host"]


def test_two_stations_with_different_monotonic_clocks_align(tmp_path, monkeypatch):
    """Bug: two stations' takes of one event were apart by the difference of their boot times."""
    import types

    import devices.recording as recording

    a = Recorder(str(tmp_path / "a.mcap"))
    skew = 1000 * 10**9  # station B booted 1000 s earlier: its monotonic clock is 1000 s ahead
    clock_b = types.SimpleNamespace(monotonic_ns=lambda: time.monotonic_ns() + skew, time_ns=time.time_ns,
                                    monotonic=time.monotonic)
    monkeypatch.setattr(recording, "time", clock_b)
    b = Recorder(str(tmp_path / "b.mcap"))
    for rec, now in ((a, time.monotonic_ns()), (b, clock_b.monotonic_ns())):  # one event, seen by both
        rec.write("cue", [devices.Sample("go", 1.0, now)])
    a.close()
    b.close()
    ta, tb = read_take(a.path), read_take(b.path)
    assert tb.monotonic_offset_ns - ta.monotonic_offset_ns == pytest.approx(-skew, abs=0.5e9)
    assert abs(ta.batches[0].log_ns - tb.batches[0].log_ns) < 0.5e9  # the clocks differ by 1000 s


WEIGHTS_SCHEMA = {"type": "object", "properties": {"frame": {"type": "integer"},
                                                   "weights": {"type": "object"}}}


def test_topics_are_kept_apart_from_devices_in_one_time_base(tmp_path):
    """Bug: a take held only device batches; the show's per-frame weights had nowhere to go."""
    import threading

    path = str(tmp_path / "show.mcap")
    t0 = time.monotonic_ns()
    with Recorder(path) as rec:
        rec.add_device("glove", "sim://glove")
        rec.add_topic("/mimesys/weights", "mimesys.Weights", WEIGHTS_SCHEMA)
        with pytest.raises(ValueError, match="not declared"):
            rec.write_message("/nope", t0, b"{}")
        with pytest.raises(ValueError, match="already a device"):
            rec.add_topic("glove", "x", {})

        def frames(start):  # from two threads at once, like the show loop and a control server
            for k in range(start, 200, 2):
                rec.write_message("/mimesys/weights", t0 + k * 1000 + 1,
                                  json.dumps({"frame": k, "weights": {"jaw": k / 200}}).encode())

        threads = [threading.Thread(target=frames, args=(s,)) for s in (0, 1)]
        for th in threads:
            th.start()
        for k in range(200):
            rec.write("glove", [devices.Sample("index", k / 200, t0 + k * 1000)])
        for th in threads:
            th.join()
        off = rec.offset_ns
    take = read_take(path)
    assert take.devices == {"glove": "sim://glove"} and set(take.topics) == {"/mimesys/weights"}
    assert take.topic_schemas == {"/mimesys/weights": "mimesys.Weights"}
    frames_ = take.topics["/mimesys/weights"]
    assert [json.loads(d)["frame"] for _, d in frames_] == list(range(200))
    assert [t for t, _ in frames_] == [t0 + k * 1000 + 1 + off for k in range(200)]
    assert [b.log_ns for b in take.batches] == [t0 + k * 1000 + off for k in range(200)]
    assert all(s.host_ns == b.log_ns for b in take.batches for s in b.samples)
    merged = sorted([(b.log_ns, "s") for b in take.batches] + [(t, "f") for t, _ in frames_])
    assert [k for _, k in merged[:4]] == ["s", "f", "s", "f"]  # sample k, then frame k: one clock
    info = take_info(path)
    assert info["topics"] == {"/mimesys/weights": {"schema": "mimesys.Weights", "messages": 200,
                                                   "rate_hz": pytest.approx(1e6, rel=1e-6)}}
    assert "/mimesys/weights" not in info["devices"]
    r = cli("take", "info", path)
    assert r.returncode == 0 and "/mimesys/weights  (mimesys.Weights)  200 messages" in r.stdout
