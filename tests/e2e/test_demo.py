"""`mimesys demo` without a display: a playable video of the Frog whose face moves."""

import os
import subprocess
import sys

import numpy as np
import pytest

av = pytest.importorskip("av")

pytestmark = pytest.mark.slow


def test_demo_writes_a_video_in_which_the_face_moves(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run([sys.executable, "-m", "runtime.cli", "demo", "--duration", "6", "--size", "480x270"],
                       capture_output=True, text=True, cwd=tmp_path, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    video = tmp_path / "frog-demo.mp4"
    sheet = tmp_path / "frog-demo-contact.png"
    assert video.is_file() and sheet.is_file()
    assert f"wrote {video}" in r.stdout
    assert "performing weather.mcap" in r.stdout  # the weather report take, through the show's mapping
    assert "blend: cpu" in r.stdout or "blend: gpu" in r.stdout
    assert "renderer:" in r.stdout and "frames/s" in r.stdout
    with av.open(str(video)) as container:
        stream = container.streams.video[0]
        frames = [f.to_ndarray(format="rgb24").astype(np.int16) for f in container.decode(stream)]
    assert len(frames) == 181  # 6 s at 30 fps, both ends included
    assert frames[0].shape == (270, 480, 3)
    # the face is in the upper middle of the frame; the rest pose does not move the background
    face = (slice(20, 180), slice(140, 340))
    changes = [np.abs(frames[i][face] - frames[0][face]).mean() for i in range(0, 181, 15)]
    print("face change per sampled frame:", [round(float(c), 1) for c in changes])
    assert max(changes) > 4.0, changes  # eyes open, lids and mouth move
    corner = (slice(0, 20), slice(0, 40))
    assert np.abs(frames[-1][corner] - frames[0][corner]).mean() < 2.0  # the backdrop holds still
