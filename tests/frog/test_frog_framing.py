"""The default camera fits the character: the Frog fills the demo's picture, nothing cropped."""

from __future__ import annotations

import math

import numpy as np
import pytest

from runtime.render import Camera


def _ndc(cam, points, aspect):
    """Normalised device x, y of `points`, projected here from the camera's eye and target (float64)."""
    eye = np.asarray(cam.eye, np.float64)
    fwd = np.asarray(cam.target, np.float64) - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    rel = np.asarray(points, np.float64) - eye
    depth = rel @ fwd
    t = math.tan(math.radians(cam.fov) / 2.0)
    return (rel @ right) / (depth * t * aspect), (rel @ up) / (depth * t), depth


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
