"""The default camera fits the character: the Frog fills the demo's picture, nothing cropped."""

from __future__ import annotations

import numpy as np
import pytest

from runtime.render import Camera
from tests.helpers import camera_ndc


def _ndc(cam, points, aspect):
    """Normalised device x, y of `points`, projected here from the camera's eye and target (float64)."""
    return camera_ndc(cam, points, aspect)


@pytest.mark.parametrize("aspect", [16 / 9, 1.0, 9 / 16])
def test_fitting_holds_every_point_and_touches_the_margin(aspect):
    """Catches a fit that crops a point, leaves the picture loose, or is off centre."""
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(500, 3)) * [0.6, 0.5, 0.4] + [0.3, -0.2, 0.1]
    cam = Camera.fitting(pts, aspect=aspect, margin=1.06)
    x, y, depth = _ndc(cam, pts, aspect)
    assert (depth > 0).all()
    edge = max(np.abs(x).max(), np.abs(y).max())
    assert edge == pytest.approx(1 / 1.06, abs=2e-3)  # the tighter axis touches the margin
    assert abs(x.min() + x.max()) < 0.01 and abs(y.min() + y.max()) < 0.01  # centred


@pytest.mark.gl
def test_the_frog_fills_the_demo_picture(gl_ctx):
    """Catches the Frog small in a wide frame (a camera framed on the bounding box, whose front face
    stands well ahead of the bust) or cropped: rendered with the default camera at 1280x720, its
    silhouette (alpha) spans at least 90 % of the height, centred, and touches no edge."""
    from runtime.blend import Blender
    from runtime.render import Renderer
    from runtime.rig import load_rig

    rig = load_rig("frog")
    blender = Blender(rig.mesh, rig.library, backend="cpu", ctx=gl_ctx)
    r = Renderer(gl_ctx, rig.mesh, blender.vertex_buffer, size=(1280, 720), transparent=True, samples=0,
                 supersample=1)
    try:
        r.render()
        alpha = r.read()[..., 3] > 0
    finally:
        r.release(), blender.release()
    rows, cols = np.flatnonzero(alpha.any(axis=1)), np.flatnonzero(alpha.any(axis=0))
    assert rows[0] > 0 and rows[-1] < 719 and cols[0] > 0 and cols[-1] < 1279  # nothing cropped
    assert (rows[-1] - rows[0] + 1) / 720 >= 0.9
    assert abs((rows[0] + rows[-1]) / 2 - 359.5) < 10 and abs((cols[0] + cols[-1]) / 2 - 639.5) < 10


@pytest.mark.gl
def test_the_demo_contact_sheet_is_a_face_close_up(tmp_path):
    """Catches a contact sheet of wide frames in which the face is small (issue 23): with the rig's
    close-up lines, each sheet tile is a 4:3 face close-up in which the Frog covers more of the tile,
    the eye whites take about twice the share they take in the whole frame, and the top of the head
    is not cut."""
    from PIL import Image

    from runtime.playback import render_timeline
    from runtime.rig import load_rig

    rig = load_rig("frog")
    points = rig.closeup_points()
    assert points is not None and len(points) > 20

    def sheet(name, closeup):
        render_timeline(rig.mesh, rig.library, lambda t: np.zeros(len(rig.library), np.float32), duration=0.0,
                        fps=1.0, outputs=["null://"], size=(480, 270), transparent=True, msaa=0, supersample=1,
                        contact_sheet=tmp_path / name, closeup=closeup)
        img = np.asarray(Image.open(tmp_path / name).convert("RGB")).astype(int)
        return img[:, :400]  # the one frame's tile (the sheet is four tiles of 400 px wide)

    wide, close = sheet("wide.png", None), sheet("close.png", points)
    assert wide.shape[1] / wide.shape[0] == pytest.approx(16 / 9, abs=0.01)
    assert close.shape[1] / close.shape[0] == pytest.approx(4 / 3, abs=0.01)
    frog = lambda img: img.max(axis=2) > 12  # noqa: E731 — the background is transparent: black on the sheet
    white = lambda img: (img.min(axis=2) > 200).mean()  # noqa: E731 — the eyeballs' sclera
    assert frog(close).mean() > 0.48 > 0.40 > frog(wide).mean()  # 0.53 and 0.36 when written
    assert white(close) > 1.7 * white(wide) > 0  # 2.0x: the face 1.4x as large
    rows = np.flatnonzero(frog(close).any(axis=1))
    assert rows[0] > 0  # the top of the head is inside the tile
