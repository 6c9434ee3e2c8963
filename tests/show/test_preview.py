"""preview:// under a real X server (Xvfb): the program picture with the monitor over it, the program
outputs clean, and closing the preview ends only the preview."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.gl, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]

SCRIPT = r"""
import json, sys
import numpy as np
from pathlib import Path
from tests.show.rig_dirs import make_rig
from runtime.rig import load_rig
from runtime.show.cli import load_show_mapping
from runtime.show.loop import Show

out = Path(sys.argv[1])
mapping = '[devices]\nglove = "sim://glove?seed=1"\n[[motion]]\nname = "m0"\ninput = "glove.thumb"\n'
rig = load_rig(str(make_rig(out / "rig", mapping=mapping)))
m = load_show_mapping(rig, None, {})
show = Show(rig.mesh, rig.library, m, inputs=m.devices, outputs=["preview://", f"png://{out}/frames/"], fps=10,
            size=(640, 360), live_line=False)
show.start()
glfw = show.window.glfw
swap = glfw.swap_buffers
seen = {"swaps": 0}

def grab(window):  # the preview's back buffer, just before it is shown
    k = show._next_slot - 1
    if k == 5:
        img = np.frombuffer(show.window.ctx.screen.read(components=3), np.uint8).reshape(360, 640, 3)[::-1]
        np.save(out / "screen.npy", img)
    if k == 8:
        glfw.set_window_should_close(window, True)  # the operator closes the preview
    seen["swaps"] += 1
    swap(window)

glfw.swap_buffers = grab
stats = show.run(3.0)
show.close()
print(json.dumps({"slots": stats.slots, "frames": stats.frames, "swaps": seen["swaps"],
                  "hidden": show.preview.hidden, "warnings": stats.warnings}))
"""


def test_preview_shows_program_and_monitor_outputs_stay_clean_and_closing_it_ends_only_the_preview(
        tmp_path, display):
    """Catches: the monitor burnt into the program outputs, a preview that is not the program picture,
    or closing the preview ending the show (and the recording with it)."""
    import numpy as np
    from PIL import Image

    script = tmp_path / "preview.py"
    script.write_text(SCRIPT)
    r = subprocess.run([sys.executable, str(script), str(tmp_path)], cwd=ROOT,
                       env=dict(os.environ, PYTHONPATH=str(ROOT), DISPLAY=display), capture_output=True, text=True,
                       timeout=240)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["slots"] == 30 and got["hidden"], got  # the show ran its 3 s after the preview closed
    assert got["swaps"] <= 10, got                    # and the preview stopped drawing when it was closed
    frames = sorted((tmp_path / "frames").glob("frame_*.png"))
    assert len(frames) == 30                          # the program output went on to the end
    screen = np.load(tmp_path / "screen.npy").astype(int)
    program = np.asarray(Image.open(frames[5]))[..., :3].astype(int)
    panel, clear = (slice(20, 120), slice(20, 300)), (slice(260, 360), slice(0, 640))  # the panel is above
    assert np.abs(screen[clear] - program[clear]).max() <= 2      # the preview is the program picture
    assert np.abs(screen[panel] - program[panel]).mean() > 20     # with the monitor over it, on screen only
