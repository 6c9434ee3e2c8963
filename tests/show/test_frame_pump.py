"""The live show through the frame pump, on a headless GL context: pictures read back without a
synchronous read, each in its own slot, and the take's frames stamped with their slots' timecodes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from runtime.show.loop import Show
from runtime.show.mapping import parse_mapping
from tests.helpers import random_library, sphere

pytestmark = pytest.mark.gl
Image = pytest.importorskip("PIL.Image")

SIZE = (160, 96)


def _show(tmp_path, **kw):
    mesh = sphere(2, colors=False)
    lib = random_library(mesh, n_motions=3, seed=1, normals=False)
    mapping = parse_mapping('[[motion]]\nname = "m0"\ninput = "0"\n', lib.names)
    return mesh, lib, Show(mesh, lib, mapping, inputs={}, outputs=[f"png://{tmp_path}/frames/"], fps=10,
                           size=SIZE, live_line=False, supersample=1, msaa=0, **kw)


def test_each_slots_picture_is_its_own_render_read_back_without_a_synchronous_read(tmp_path, monkeypatch):
    """Catches: the live loop reading frames back synchronously (Renderer.read), a pipelined read-back
    that hands slot k the picture of slot k-1 (files one frame late against the take and its
    timecode), or slots the show drew missing from the outputs."""
    from runtime.render import Renderer

    def no_sync_read(self):
        raise AssertionError("the live loop read a frame back synchronously")

    mesh, lib, show = _show(tmp_path, timecode="09:59:59:08")
    weights = {}

    def layer(snap, w, t):  # every slot its own pose: a weight that only grows
        w[:] = 0.05 * (len(weights) + 1)

    show.layers.append(layer)
    show.on_frame.append(lambda f: weights.__setitem__(f.index, (f.weights.copy(), f.timecode)))
    monkeypatch.setattr(Renderer, "read", no_sync_read)
    show.start()
    show.run(1.5)
    stats = show.close()
    monkeypatch.undo()
    frames = sorted((tmp_path / "frames").glob("frame_*.png"))
    assert [p.name for p in frames] == [f"frame_{k:06d}.png" for k in range(15)] and stats.slots == 15
    assert weights[0][1] == "09:59:59:08" and weights[min(weights)][1] == "09:59:59:08"
    for k, (w, tc) in weights.items():  # the slot's timecode at 10 frames/s: k frames after slot 0's
        n = (9 * 3600 + 59 * 60 + 59) * 10 + 8 + k
        assert tc == f"{n // 36000:02d}:{n // 600 % 60:02d}:{n // 10 % 60:02d}:{n % 10:02d}"

    from runtime.blend import Blender
    from runtime.render import HeadlessContext

    hc = HeadlessContext(SIZE)
    try:
        blender = Blender(mesh, lib, ctx=hc.ctx)
        renderer = Renderer(hc.ctx, mesh, blender.vertex_buffer, size=SIZE, supersample=1, samples=0)
        for k, (w, _) in weights.items():
            blender.update(w)
            renderer.render()
            expected = renderer.read()[..., :3]
            got = np.asarray(Image.open(frames[k]))[..., :3]
            assert np.abs(got.astype(int) - expected).max() <= 1, f"slot {k} does not hold its own picture"
        renderer.release()
        blender.release()
    finally:
        hc.release()


def test_take_frames_carry_their_slots_timecode_and_the_take_its_end(tmp_path):
    """Catches: takes without timecodes, or without the show's end (a render of the take would stop at
    its last drawn frame when the show dropped its last slots)."""
    from runtime.show.takes import read_show_take

    take = tmp_path / "t.mcap"
    _, _, show = _show(tmp_path, timecode="01:00:00:00", record=str(take))
    show.start()
    show.run(1.0)
    show.close()
    st = read_show_take(str(take))
    assert st.frames and all(f["tc"] == f"01:00:00:{f['frame']:02d}" for f in st.frames)
    assert st.end == {"slots": 10, "timecode": "01:00:00:09"}


def test_a_takes_timeline_has_every_slot_of_the_show_it_dropped_slots_of(tmp_path):
    """Catches: `render TAKE` giving only the frames the show drew (files shorter than the show), slots
    it dropped re-mapped at another time than their deadline (the re-mapped timeline out of order with
    the samples), --recorded-weights not holding the last frame over a dropped slot, or old takes (no
    timecodes, no end) no longer rendering."""
    import time as _time

    from runtime.rig import load_rig
    from runtime.show.takes import read_show_take, recorded_weights, show_slots, take_timeline
    from tests.show.rig_dirs import make_rig

    mapping = '[devices]\nglove = "sim://glove?seed=3&rate=240"\n[[motion]]\nname = "m0"\ninput = "glove.thumb"\n'
    rig = load_rig(str(make_rig(tmp_path / "ball", mapping=mapping)))
    from runtime.show.cli import load_show_mapping

    m = load_show_mapping(rig, None, {})
    take = tmp_path / "t.mcap"
    show = Show(rig.mesh, rig.library, m, inputs=m.devices, outputs=[], fps=20, record=str(take), live_line=False,
                timecode="00:00:10:00")
    n = [0]

    def stall(snap, w, t):  # slots 3 and 11 take three periods: two slots after each are dropped
        if n[0] in (3, 9):
            _time.sleep(3.0 / 20)
        n[0] += 1

    show.layers.append(stall)
    show.start()
    stats = show.run(1.5)
    show.close()
    assert stats.dropped >= 4 and stats.slots == 30
    st = read_show_take(str(take))
    made = [f["frame"] for f in st.frames]
    slots, times, source = show_slots(st)
    assert slots == list(range(30)) and times == sorted(times)
    assert [made[i] for i in source] == [max(k for k in made if k <= s) for s in slots]
    t0 = st.frame_ns[0] - round(st.frames[0]["t"] * 1e9)
    for s, t in zip(slots, times):
        if s not in made:  # a dropped slot is mapped at its deadline
            assert t == t0 + s * 10**9 // 20

    rec = take_timeline(rig, str(take), recorded=True)
    w = recorded_weights(st, rig.library.names)
    assert len(rec.weights) == 30 and rec.timecode.text == "00:00:10:00"
    np.testing.assert_array_equal(rec.weights, w[source])
    remapped = take_timeline(rig, str(take))
    assert len(remapped.weights) == 30
    at_made = [slots.index(k) for k in made]
    np.testing.assert_allclose(remapped.weights[at_made], w, atol=1e-9)

    # a take from before slots had timecodes and an end: its frames, at their slots
    from devices.recording import Recorder
    from runtime.show.takes import (SHOW_SCHEMA, SHOW_SCHEMA_NAME, SHOW_TOPIC, WEIGHTS_SCHEMA, WEIGHTS_SCHEMA_NAME,
                                    WEIGHTS_TOPIC)

    old = tmp_path / "old.mcap"
    r = Recorder(str(old))
    r.add_topic(WEIGHTS_TOPIC, WEIGHTS_SCHEMA_NAME, WEIGHTS_SCHEMA)
    r.add_topic(SHOW_TOPIC, SHOW_SCHEMA_NAME, SHOW_SCHEMA)
    base = _time.monotonic_ns()
    r.write_message(SHOW_TOPIC, base, json.dumps({"fps": 20, "motions": rig.library.names}).encode())
    for k in (0, 1, 4):
        msg = {"frame": k, "t": k / 20 + 0.001, "weights": {"m0": 0.1 * k}}
        r.write_message(WEIGHTS_TOPIC, base + k * 50_000_000 + 1_000_000, json.dumps(msg).encode())
    r.close()
    tl = take_timeline(rig, str(old), recorded=True)
    assert tl.timecode is None and list(tl.weights[:, 0].round(6)) == [0.0, 0.1, 0.1, 0.1, 0.4]
