"""The Frog's eye holds a close-up: no dark socket shows round the eyeball when a lid opens wide or a cheek
pulls at it, and the shut lid is matte skin, not streaks of highlight. Measured on 512 px renders of the
left eye, against outlines projected here from the mesh and the camera."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import binary_erosion

from runtime.rig import load_rig
from tests.helpers import camera_ndc, eyeballs

pytestmark = pytest.mark.gl

SIZE = 512


@pytest.fixture(scope="module")
def rig():
    return load_rig("frog")


def _camera(c):
    from runtime.render import Camera

    return Camera(target=np.asarray(c, np.float64).copy(), distance=1.3, yaw=6.0, pitch=6.0, fov=30.0, radius=1.0)


def _project(cam, points):
    """(px, py) pixel coordinates (top row first) of points (n, 3) seen by `cam` at SIZE x SIZE."""
    x, y, _ = camera_ndc(cam, points)
    return (x + 1.0) / 2.0 * SIZE, (1.0 - y) / 2.0 * SIZE


@pytest.fixture(scope="module")
def closeups(gl_ctx, rig):
    """{motion name or "rest": (SIZE, SIZE, 3) int} of the left eye, each motion alone at weight 1."""
    from runtime.blend import Blender
    from runtime.render import Renderer

    mesh, library = rig.mesh, rig.library
    cam = _camera(eyeballs(mesh)[0][0][0])
    blender = Blender(mesh, library, backend="cpu", ctx=gl_ctx)
    r = Renderer(gl_ctx, mesh, blender.vertex_buffer, size=(SIZE, SIZE))
    out = {}
    try:
        for name in ("rest", "eyeWideLeft", "cheek_puff_l", "eyeSquintLeft", "browDownLeft", "eyeBlinkLeft"):
            vec = np.zeros(len(library))
            if name != "rest":
                vec[library.index(name)] = 1.0
            blender.update(vec)
            r.render(cam)
            out[name] = r.read()[..., :3].astype(int)
    finally:
        r.release(), blender.release()
    return cam, out


@pytest.mark.parametrize("name", ["rest", "eyeWideLeft", "cheek_puff_l", "eyeSquintLeft", "browDownLeft"])
def test_no_dark_socket_shows_round_the_eyeball(rig, closeups, name):
    """Catches the socket behind the lids showing as a black ring round the eyeball (eyeWide opened the
    lids off a near-black socket: 8,819 such pixels; cheek_puff pulled the lower lid away from the ball
    and a black crescent opened at the eye's outer corner: 4,959; even at rest a thin black line): in
    the ring from 2 px outside the ball's projected outline to 1.3 times its radius, no pixel is
    near-black (every channel below 45 of 255), where the skin, lit or in shade, and the sky are not."""
    cam, shots = closeups
    c, radius, _ = eyeballs(rig.mesh)[0][0]
    dist = float(np.linalg.norm(np.asarray(cam.eye, np.float64) - c))
    r_px = math.tan(math.asin(radius / dist)) / math.tan(math.radians(cam.fov) / 2) * SIZE / 2
    cx, cy = (float(a[0]) for a in _project(cam, c[None]))
    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    rr = np.hypot(xx + 0.5 - cx, yy + 0.5 - cy)
    ring = (rr > r_px + 2) & (rr < 1.3 * r_px)
    assert ring.sum() > 10_000
    dark = (shots[name].max(axis=2) < 45) & ring
    assert not dark.any(), f"{name}: {int(dark.sum())} near-black pixels round the eyeball (the socket shows)"


def test_the_shut_lid_shows_no_streaks_of_highlight(rig, closeups):
    """Catches a glossy shut lid (its skin stretched over the ball in long thin triangles broke the hard
    specular into vertical streaks: 995 highlight pixels): inside the outline of the eye's opening at
    rest (3 px in), the lid at eyeBlinkLeft = 1 has no pixel as bright in red as a highlight on the green
    skin (red above 120: the lit skin's red is below 100, a highlight adds 71)."""
    from skimage.draw import polygon

    from evolution.lines import line_from_rig

    cam, shots = closeups
    rim = line_from_rig(rig, "eye_l")
    px, py = _project(cam, rig.mesh.vertices[rim.vertices])
    inside = np.zeros((SIZE, SIZE), bool)
    rr, cc = polygon(py, px, (SIZE, SIZE))
    inside[rr, cc] = True
    inside = binary_erosion(inside, iterations=3)
    assert inside.sum() > 0.05 * SIZE * SIZE
    shut = shots["eyeBlinkLeft"]
    green = (shut[..., 1] > shut[..., 0] + 30) & inside
    assert green.sum() > 0.8 * inside.sum()  # the lid covers the opening (the sclera test: test_frog_blink)
    bright = (shut[..., 0] > 120) & inside
    assert not bright.any(), f"{int(bright.sum())} highlight pixels on the shut lid"


def test_the_pupil_is_round_in_a_close_up(rig, closeups):
    """Catches a faceted pupil (painted per vertex on a geodesic eyeball of 2,562 vertices, its edge crossed
    the triangles anyhow and drew a polygon of ~4° steps: 3.1 px off a circle at 512 px): at rest, the
    outer edge of the dark pupil (every channel below 80) stays within 1.5 px of its median distance from
    the pupil's circle (`EyeDesign.pupil_deg` from the gaze on the ball, projected here), away from the
    highlight's side, where the renderer's specular lifts the pupil's dark."""
    from scipy.ndimage import binary_fill_holes, label
    from skimage.draw import polygon

    from rigs.frog.body import EYE

    cam, shots = closeups
    c, radius, _ = eyeballs(rig.mesh)[0][0]
    g, lat, up = EYE.frame
    phi = np.linspace(0.0, 2.0 * np.pi, 2880, endpoint=False)
    a = np.radians(EYE.pupil_deg)
    px, py = _project(cam, c + radius * (np.cos(a) * g + np.sin(a) * (np.cos(phi)[:, None] * lat
                                                                        + np.sin(phi)[:, None] * up)))
    circle = np.zeros((SIZE, SIZE), bool)
    rr, cc = polygon(py, px, (SIZE, SIZE))
    circle[rr, cc] = True
    dark, _ = label(shots["rest"].max(axis=2) < 80)
    pupil = binary_fill_holes(dark == dark[int(py.mean()), int(px.mean())])
    yy, xx = np.nonzero(pupil & ~binary_erosion(pupil))
    pts = np.stack([xx + 0.5, yy + 0.5], axis=1)
    curve = np.stack([px, py], axis=1)
    dist = np.sqrt(((pts[:, None, :] - curve[None]) ** 2).sum(axis=2)).min(axis=1)
    signed = np.where(circle[yy, xx], -dist, dist)
    outward = np.cross([0.0, 1.0, 0.0], g)
    outward /= np.linalg.norm(outward)
    lift = 0.6 * outward + 0.8 * np.cross(g, outward)
    h = np.radians(EYE.pupil_deg / 2)
    hx, hy = _project(cam, (c + radius * (np.cos(h) * g + np.sin(h) * lift / np.linalg.norm(lift)))[None])
    side = np.degrees(np.arctan2(pts[:, 1] - py.mean(), pts[:, 0] - px.mean())
                      - np.arctan2(hy[0] - py.mean(), hx[0] - px.mean()))
    keep = (np.abs((side + 180.0) % 360.0 - 180.0) > 50.0) & (np.abs(signed) < 15.0)
    assert keep.sum() > 150  # most of the edge is seen
    off = np.abs(signed[keep] - np.median(signed[keep])).max()
    assert off <= 1.5, f"the pupil's edge strays {off:.2f} px from a circle"

