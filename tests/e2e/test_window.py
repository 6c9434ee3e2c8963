"""window:// under a real X server (Xvfb): the window shows the moving character; the loop ends on time."""

import os
import shutil
import subprocess
import sys
import time

import pytest

pytestmark = [pytest.mark.gl, pytest.mark.slow]


@pytest.fixture(scope="module")
def display():
    if not shutil.which("Xvfb"):
        if os.environ.get("CI"):  # CI installs it: a missing X server there is a failure, not a skip
            pytest.fail("Xvfb is not installed (./dev test installs it)")
        pytest.skip("Xvfb is not installed (./dev test installs it)")
    num = 90 + os.getpid() % 9
    proc = subprocess.Popen(["Xvfb", f":{num}", "-screen", "0", "1280x720x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for _ in range(50):
        if os.path.exists(f"/tmp/.X11-unix/X{num}"):
            break
        time.sleep(0.1)
    yield f":{num}"
    proc.terminate()
    proc.wait(timeout=10)


SCRIPT = """
import json
import numpy as np
from tests.helpers import sphere, random_library
from runtime.playback import play_window
mesh = sphere(3)
lib = random_library(mesh, 4, seed=1)
shots = {}
def grab(i, window):
    if i == 0 or i % 4 == 3:
        shots["first" if i == 0 else "last"] = window.read_screen()
r = play_window(mesh, lib, lambda t: np.full(len(lib), 1.5 * np.sin(2.5 * t) ** 2), duration=1.0,
                loop_length=2.0, size=(320, 180), on_frame=grab)
first, last = shots["first"].astype(int), shots["last"].astype(int)
print(json.dumps({"frames": r.frames, "backend": r.backend, "shape": list(first.shape),
                  "centre": first[90, 160].tolist(), "corner": first[3, 3].tolist(),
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
    centre, corner = out["centre"], out["corner"]
    assert centre[1] > centre[0] and centre[1] > centre[2]  # the green character in the middle
    assert corner[2] > corner[1] > corner[0]  # the blue studio background at the edge
    assert out["changed"] > 0.01, out  # the face moved between the first and a later frame
