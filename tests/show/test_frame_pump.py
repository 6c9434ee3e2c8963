"""The live show through the frame pump, on a headless GL context: pictures read back without a
synchronous read, each in its own slot, and the take's frames stamped with their slots' timecodes."""

from __future__ import annotations

import time
from pathlib import Path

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
