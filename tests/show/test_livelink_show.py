"""A Live Link Face take through the show: a CSV made from the format imports, replays through the show loop
(``--input face=replay://TAKE.mcap``) and its face-lost rows ease the face to rest; the same frames sent live
to ``livelink://`` give the same weights; a take replayed nested under a live device (live over recorded)."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from tests.helpers import random_library, sphere

from devices.decoders.livelink import WIRE_NAMES
from runtime.show.loop import Show
from runtime.show.mapping import parse_mapping

START = ((10 * 60 + 0) * 60 + 5) * 60  # 10:00:05:00 at 60 fps
RELEASE = 0.25
MAPPING = f"""
[[motion]]
name = "m0"
input = "face.jawOpen"
release = {RELEASE}

[[motion]]
name = "m1"
input = "face.mouthSmileLeft"
range = [0.2, 0.9]
curve = "smoothstep"
release = {RELEASE}
"""


def write_csv(path, rows):
    """rows: [(frame at 60 fps, {WireName: value} or None for a face-lost row)]; all 61 columns, wire order."""
    lines = ["Timecode,BlendShapeCount," + ",".join(WIRE_NAMES)]
    for f, vals in rows:
        secs, ff = divmod(f, 60)
        tc = f"{secs // 3600:02d}:{secs // 60 % 60:02d}:{secs % 60:02d}:{ff:02d}.000"
        if vals is None:
            lines.append(f"{tc},0")
        else:
            lines.append(f"{tc},61," + ",".join(repr(vals.get(n, 0.0)) for n in WIRE_NAMES))
    path.write_text("\n".join(lines) + "\n")
    return path


def f32(x):
    return float(np.float32(x))


def smoothstep01(u):
    u = min(max(u, 0.0), 1.0)
    return u * u * (3 - 2 * u)


def phases():
    """1 s of face (jaw 0.8), 1 s face lost, 1 s of face (jaw 0.4), rows every 2nd frame of 60."""
    rows = []
    for k in range(90):
        vals = None if 30 <= k < 60 else {"JawOpen": 0.8 if k < 30 else 0.4, "MouthSmileLeft": 0.5}
        rows.append((START + 2 * k, vals))
    return rows


def _rig():
    mesh = sphere(2, colors=False)
    lib = random_library(mesh, n_motions=2, seed=1, normals=False)
    return mesh, lib


@pytest.fixture
def take(tmp_path):
    from devices.livelinkcsv import import_csv

    path = tmp_path / "face.mcap"
    import_csv(str(write_csv(tmp_path / "face.csv", phases())), str(path))
    return path


def test_face_lost_rows_ease_the_face_to_rest_in_a_replay(take):
    """Catches: an imported take whose lost rows hold the face (no stale time on its device, or a replay that
    ignores it), a face that drops to rest in one frame instead of easing, or one that never comes back.
    Offline (the render path), frame for frame against the closed form of the easing."""
    from devices.schemes.replay import recorded_stale
    from runtime.show.pipeline import WeightPipeline
    from runtime.show.takes import frame_times, read_show_take, replay_weights

    mesh, lib = _rig()
    mapping = parse_mapping(MAPPING, lib.names, aliases={"face": f"replay://{take}"})
    st = read_show_take(str(take))
    stale = recorded_stale(st.take.devices["face"])
    assert stale == 0.084
    times, _ = frame_times(st, 30.0)
    w = replay_weights(st, WeightPipeline(mapping, lib.names, [m.clamp for m in lib]), times)
    rows = [b.log_ns for b in st.take.batches]
    last_a, first_c = rows[29], rows[30]
    assert first_c - last_a == pytest.approx(31 / 30 * 1e9, abs=2)  # the 30 lost rows left a gap
    smile = smoothstep01((0.5 - 0.2) / 0.7)
    t_lost = next(t for t in times if t - last_a > stale * 1e9)  # the first frame that sees the face stale
    for t, (w0, w1) in zip(times, w):
        if t <= last_a:
            assert (w0, w1) == (pytest.approx(f32(0.8), abs=1e-12), pytest.approx(smile, abs=1e-6))
        elif t < first_c:
            fade = 1 - smoothstep01((t - t_lost) / (RELEASE * 1e9)) if t >= t_lost else 1.0
            assert w0 == pytest.approx(f32(0.8) * fade, abs=1e-9), (t - last_a) / 1e9
            assert w1 == pytest.approx(smile * fade, abs=1e-6)
    assert any(0.1 < w0 < 0.7 for t, (w0, _) in zip(times, w) if last_a < t < first_c)  # eased, not dropped
    back = [w0 for t, (w0, _) in zip(times, w) if t >= first_c + RELEASE * 1e9 + 1e8]
    assert back and all(v == pytest.approx(f32(0.4), abs=1e-12) for v in back)


def run_until(show, done, timeout=60.0):
    """Run `show` on a thread until ``done()`` holds (checked between frames' arrivals) or `timeout` s
    pass; returns the stats. The show runs as long as the condition needs, not a fixed time."""
    th = threading.Thread(target=show.run, daemon=True)
    th.start()
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline and th.is_alive() and not done():
            time.sleep(0.01)
    finally:
        show.stop()
        th.join(30)
    assert not th.is_alive(), "the show did not stop"
    return show.stats


def steady(t, fresh, settle):
    """(N,) bool: frame k saw a fresh input, and so did every frame of the `settle` s before it (an input
    that went stale for a moment, e.g. a device thread a loaded machine did not run, eases the motion
    for a while: those frames say nothing about the steady value)."""
    out = np.zeros(len(t), bool)
    for k in range(len(t)):
        out[k] = fresh[(t > t[k] - settle) & (t <= t[k])].all()
    return out


@pytest.mark.devices
def test_show_replays_a_live_link_take_and_eases_the_lost_face(take):
    """Catches: the live show holding the face frozen through the take's face-lost rows (`--input
    face=replay://TAKE.mcap` never stale), dropping it in one frame, or not picking it up again.

    Timed from the stamps the show's store gave each row as it arrived (a loaded machine delays the
    replay's rows, and the show sees them when they come), and run until the take has ended."""
    mesh, lib = _rig()
    mapping = parse_mapping(MAPPING, lib.names, aliases={"face": f"replay://{take}"})
    show = Show(mesh, lib, mapping, inputs={"face": f"replay://{take}"}, outputs=[], fps=30, live_line=False)
    log = []  # (frame slot, start ns, w0, w1, the jaw row the frame saw: value and arrival ns)

    def record(f):
        jaw = f.snapshot.values.get("face.jawOpen")
        log.append((f.index, f.start_ns, float(f.weights[0]), float(f.weights[1]),
                    jaw.value if jaw else np.nan, jaw.host_ns if jaw else 0))

    show.on_frame.append(record)
    show.start()
    try:
        face = show.devices[0]
        stats = run_until(show, lambda: face.wait_ended(0) and log and log[-1][1] > face.last_sample_ns + 1e8)
    finally:
        show.close()
    slot, start, w0, w1, jaw, row_ns = (np.array(c) for c in zip(*log))
    t = start / 1e9
    seen_a, seen_c = jaw == f32(0.8), jaw == f32(0.4)
    first_a, last_a = row_ns[seen_a].min() / 1e9, row_ns[seen_a].max() / 1e9  # as the rows arrived
    first_c, last_c = row_ns[seen_c].min() / 1e9, face.last_sample_ns / 1e9
    stale = 0.084
    fresh = (jaw == jaw) & (start - row_ns <= stale * 1e9)
    held = steady(t, fresh, RELEASE + 0.1)
    a = held & (t > first_a + RELEASE + 0.1) & (t <= last_a)  # the face eased in from rest, then holds
    gone = (t > last_a + stale + RELEASE + 0.15) & (t < first_c)
    easing = (t > last_a) & (t < last_a + stale + RELEASE + 0.1)
    c = held & (t > first_c + RELEASE + 0.15) & (t <= last_c)
    assert a.sum() >= 5 and np.allclose(w0[a], f32(0.8), atol=1e-9)
    assert gone.sum() >= 5 and np.abs(w0[gone]).max() < 1e-9 and np.abs(w1[gone]).max() < 1e-9
    assert np.all(np.diff(w0[easing]) <= 1e-12) and ((w0[easing] > 0.05) & (w0[easing] < 0.75)).any()
    assert c.sum() >= 5 and np.allclose(w0[c], f32(0.4), atol=1e-9)
    assert stats.frames + stats.dropped == slot[-1] + 1  # every slot it ran was a frame or counted dropped


@pytest.mark.devices
def test_the_same_frames_live_over_udp_give_the_weights_of_the_imported_csv(tmp_path):
    """Catches: a live phone and its CSV take mapping to different weights (names, float32 vs decimal text,
    units), so a take made on the phone would not look like the live show; and no-face frames from the phone
    that leave the face frozen instead of easing it to rest."""
    from devices.livelinkcsv import import_csv
    from devices.sim.livelink import LiveLinkPhone
    from runtime.show.pipeline import WeightPipeline
    from runtime.show.takes import read_show_take, replay_weights

    n = 40
    rows = [(START + 2 * k, {"JawOpen": round(0.3 + 0.6 * math.sin(0.2 * k) ** 2, 6),
                             "MouthSmileLeft": round(0.25 + 0.015 * k, 6)}) for k in range(n)]
    mesh, lib = _rig()
    mapping = parse_mapping(MAPPING, lib.names, aliases={"face": "livelink://127.0.0.1:0"})
    path = tmp_path / "same.mcap"
    import_csv(str(write_csv(tmp_path / "same.csv", rows)), str(path))
    st = read_show_take(str(path))
    per_row = replay_weights(st, WeightPipeline(mapping, lib.names, [m.clamp for m in lib]),
                             [b.log_ns for b in st.take.batches])  # the weights of every row

    show = Show(mesh, lib, mapping, inputs={"face": "livelink://127.0.0.1:0?stale=30"}, outputs=[], fps=60,
                live_line=False)
    log = []  # (start ns, w0, w1, arrival ns of the face row the frame saw, face lost in that frame)

    def record(f):
        jaw = f.snapshot.values.get("face.jawOpen")
        log.append((f.start_ns, float(f.weights[0]), float(f.weights[1]), jaw.host_ns if jaw else 0,
                    "face" in f.snapshot._lost))

    show.on_frame.append(record)
    show.start()
    port = show.devices[0].address[1]
    index = {n: i for i, n in enumerate(WIRE_NAMES)}
    frames = []
    for _, vals in rows:
        v = [0.0] * 61
        for name, x in vals.items():
            v[index[name]] = x
        frames.append(v)
    frames += [None] * 30  # the phone loses the face: header-only frames (stale=30: only they can lose it)
    phone = LiveLinkPhone(f"127.0.0.1:{port}", rate=30, frames=frames, fps=60, step=2, start_frame=START)

    phone.start()
    try:  # until every frame was sent and the face is at rest
        run_until(show, lambda: phone.done.is_set() and log and log[-1][1:3] == (0.0, 0.0), timeout=30)
    finally:
        phone.stop()
        show.close()
    assert phone.done.is_set() and phone.send_errors == 0
    t = np.array([r[0] for r in log]) / 1e9
    w = np.array([r[1:3] for r in log])
    row_s = np.array([r[3] for r in log]) / 1e9
    lost = np.array([r[4] for r in log])
    seen = np.flatnonzero(w[:, 1] > 0)  # the smile is never 0 while the face is there
    assert len(seen) >= 10
    t_first, t_last_row = t[seen[0]], row_s.max()  # the first frame with the face; the last row's arrival
    held = steady(t, ~lost & (row_s > 0), RELEASE + 0.1)
    window = held & (t > t_first + RELEASE + 0.1) & (t <= t_last_row)  # eased in, rows still coming
    row_of = {(float(a), float(b)): k for k, (a, b) in enumerate(per_row)}
    pairs = [(float(a), float(b)) for a, b in w[window]]
    assert all(p in row_of for p in pairs), [p for p in pairs if p not in row_of][:3]
    order = [row_of[p] for p in pairs]
    assert len(set(pairs)) >= 8 and order == sorted(order)  # many rows, in order, each with its CSV weights
    last = max(k for k in range(len(log)) if (log[k][1], log[k][2]) in row_of)
    after = w[last + 1:, 0]
    assert len(after) >= 3 and after[-1] == 0.0 and w[last + 1:, 1].max() < w[last, 1] + 1e-12
    assert ((after > 0.0) & (after < w[last, 0])).any()  # the no-face frames eased the face to rest
    assert np.all(np.diff(after) <= 1e-12)


@pytest.mark.devices
def test_a_nested_take_under_a_live_glove_hands_over_when_the_glove_goes(tmp_path):
    """Catches: a replay that writes its recorded glove into the live glove's channels (the two could not be
    told apart, fresh() would always pick the live name), or nested names the mapping cannot read."""
    from devices.base import Sample
    from devices.recording import Recorder
    from devices.schemes.loop import _loops

    take = tmp_path / "glove.mcap"
    with Recorder(str(take), compression="none") as rec:
        rec.add_device("glove", "loop://recorded?protocol=samples")
        for k in range(50):
            rec.write("glove", [Sample("thumb", 0.3, 1_000_000_000 + k * 20_000_000)])
    text = ('[devices]\nglove = "loop://live-glove?protocol=samples&stale=0.2"\n'
            f'take = "replay://{take}?nest=1&loop=1"\n'
            '[[motion]]\nname = "m0"\ninput = "fresh(glove.thumb, take.glove.thumb)"\nrelease = 0.1\n')
    mesh, lib = _rig()
    mapping = parse_mapping(text, lib.names)
    show = Show(mesh, lib, mapping, inputs=mapping.devices, outputs=[], fps=30, live_line=False)
    log = []
    show.on_frame.append(lambda f: log.append((time.monotonic(), float(f.weights[0]))))
    show.start()
    glove = _loops["live-glove"]
    marks = {}

    def perform():
        marks["start"] = time.monotonic()
        while time.monotonic() - marks["start"] < 0.9:
            glove.push("thumb", 0.9)
            time.sleep(0.01)
        marks["gone"] = time.monotonic()  # the glove stops sending: stale after 0.2 s

    th = threading.Thread(target=perform, daemon=True)
    th.start()
    try:
        show.run(1.8)
    finally:
        th.join()
        show.close()
    live = [w for t, w in log if marks["start"] + 0.4 < t < marks["gone"]]
    back = [w for t, w in log if t > marks["gone"] + 0.2 + 0.1 + 0.15]
    assert len(live) > 5 and all(w == pytest.approx(0.9) for w in live)
    assert len(back) > 5 and all(w == pytest.approx(0.3) for w in back)
    assert {c for c in show.store.channels() if c.endswith("thumb")} == {"glove.thumb", "take.glove.thumb"}
