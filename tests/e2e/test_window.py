"""window:// under a real X server (Xvfb): frames are drawn and the loop ends on time."""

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
import numpy as np
from tests.helpers import sphere, random_library
from runtime.playback import play_window
mesh = sphere(3)
lib = random_library(mesh, 4, seed=1)
r = play_window(mesh, lib, lambda t: np.full(len(lib), np.sin(t) ** 2), duration=1.0, loop_length=2.0,
                size=(320, 180))
print("frames", r.frames, "backend", r.backend)
"""


def test_window_plays_and_closes(display):
    env = dict(os.environ, DISPLAY=display)
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=120,
                       cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__))))
    assert r.returncode == 0, r.stderr
    frames = int(r.stdout.split()[1])
    assert frames >= 3  # it drew a moving frog-to-be, not a single frame
    assert "backend" in r.stdout
