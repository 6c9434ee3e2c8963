"""window:// under a real X server (Xvfb): the window shows the moving character; the loop ends on time."""

import os
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.gl, pytest.mark.slow]


SCRIPT = """
import json
import numpy as np
from tests.helpers import sphere, random_library
from runtime.playback import play_window
mesh = sphere(3)
lib = random_library(mesh, 4, seed=1)
shots = {}
times = []  # the loop's own clock at each frame (s from its start), as it asks for the weights
def grab(i, window):
    if i == 0 or i % 4 == 3:
        shots["first" if i == 0 else "last"] = window.read_screen()
def weights(t):
    times.append(t)
    return np.full(len(lib), 1.5 * np.sin(2.5 * t) ** 2)
r = play_window(mesh, lib, weights, duration=1.0, loop_length=2.0, size=(320, 180), on_frame=grab)
first, last = shots["first"].astype(int), shots["last"].astype(int)
print(json.dumps({"frames": r.frames, "seconds": r.seconds, "times": times, "backend": r.backend,
                  "shape": list(first.shape), "centre": first[90, 160].tolist(), "corner": first[3, 3].tolist(),
                  "changed": float((np.abs(first - last).max(axis=2) > 24).mean())}))
"""


def test_window_shows_the_character_moving_and_closes_on_time(display):
    """Catches a window loop that draws nothing visible (an unbound framebuffer, a frame never
    copied to the window), a frozen character, or a loop that does not end at `duration`."""
    import json

    env = dict(os.environ, DISPLAY=display)
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=120,
                       cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__))))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["frames"] >= 4 and out["shape"] == [180, 320, 3]
    # on time, measured on the loop's own clock against its own frame spacing (not the wall at a load):
    # no frame after the end, none missing before it (the next one would have started past 1 s),
    # not ended early, and closed right after its last frame
    times, seconds = out["times"], out["seconds"]
    gap = max(b - a for a, b in zip(times, times[1:]))
    assert len(times) == out["frames"] and times[-1] < 1.0 <= seconds, (times[-3:], seconds)
    assert 1.0 - times[-1] <= gap and seconds - times[-1] <= gap + 0.5, (times[-3:], seconds, gap)
    centre, corner = out["centre"], out["corner"]
    assert centre[1] > centre[0] and centre[1] > centre[2]  # the green character in the middle
    assert corner[2] > corner[1] > corner[0]  # the blue studio background at the edge
    assert out["changed"] > 0.01, out  # the face moved between the first and a later frame
