"""perform --monitor: the panel over the show window (a real X server), never in the frame outputs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.gl, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]

SCRIPT = r"""
import sys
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
show = Show(rig.mesh, rig.library, m, inputs=m.devices, outputs=["window://", f"png://{out}/frames/"], fps=20,
            size=(640, 360), monitor=True, live_line=False)

def present(fbo):  # the show's own present step, grabbing the window before the swap
    w = show.window
    k = show.stats.frames
    w.ctx.copy_framebuffer(w.ctx.screen, fbo)
    show.window_monitor.draw(show, tuple(w.size))
    if k in (20, 30):
        img = np.frombuffer(w.ctx.screen.read(components=3), np.uint8).reshape(360, 640, 3)[::-1]
        np.save(out / f"screen{k}.npy", img)
        np.save(out / f"output{k}.npy", show.renderer.read()[..., :3])
    if k == 24:
        show.window_monitor.visible = False  # what F1 does
    if k == 30:
        show.stop()  # frames, not seconds: a loaded machine drops some
    w.glfw.swap_buffers(w.window)

show.start()
show._present = present
show.run(120.0)
show.close()
"""


def test_monitor_panel_is_on_the_window_and_never_in_the_outputs(tmp_path, display):
    """Catches: the monitor's text burnt into the broadcast frames (png/video/key+fill), or a panel that
    F1 cannot hide."""
    script = tmp_path / "mon.py"
    script.write_text(SCRIPT)
    r = subprocess.run([sys.executable, str(script), str(tmp_path)], cwd=ROOT,
                       env=dict(os.environ, PYTHONPATH=str(ROOT), DISPLAY=display), capture_output=True, text=True,
                       timeout=240)
    assert r.returncode == 0, r.stderr
    import numpy as np

    corner = (slice(20, 120), slice(20, 300))  # where the panel sits (top left)
    for k, shown in ((20, True), (30, False)):
        screen, frame = np.load(tmp_path / f"screen{k}.npy"), np.load(tmp_path / f"output{k}.npy")
        diff = np.abs(screen[corner].astype(int) - frame[corner].astype(int)).mean()
        if shown:   # the dark panel with light text is on the window, not in the frame the outputs get
            assert diff > 20, diff
        else:       # hidden: the window shows exactly the output frame
            assert diff < 2, diff
    assert len(list((tmp_path / "frames").glob("*.png"))) >= 30
