"""The Frog's blink holds a close-up: the lids slide over the eyeball on curved paths, shut with no gap,
and never cut the ball. Everything is measured here from the mesh, the motions and the rendered pixels."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import binary_erosion

from runtime.rig import load_rig
from tests.helpers import eyeballs

WEIGHTS = np.linspace(0.0, 1.0, 9)


@pytest.fixture(scope="module")
def rig():
    return load_rig("frog")


def _rim(rig, side="l"):
    from evolution.lines import line_from_rig

    return line_from_rig(rig, f"eye_{side}")


def _positions(mesh, motion, w):
    pos = mesh.vertices.astype(np.float64).copy()
    pos[motion.indices] += motion.evaluate(w)
    return pos


@pytest.mark.parametrize("name", ["eyeBlinkLeft", "eyeBlinkRight"])
def test_the_lid_never_crosses_the_eyeball(rig, name):
    """Catches a lid that dips into the eyeball on its way down (a path cutting the ball): at 9 weights
    no moved head vertex, and no point of a moved head edge, comes inside the ball's sphere."""
    mesh, motion = rig.mesh, rig.library[name]
    balls, head = eyeballs(mesh)
    c, r, _ = balls[0 if name.endswith("Left") else 1]
    e = mesh.edges
    moved = np.zeros(mesh.n_vertices, bool)
    moved[motion.indices] = True
    e = e[(moved[e[:, 0]] | moved[e[:, 1]]) & head[e[:, 0]]]
    for w in WEIGHTS:
        p = _positions(mesh, motion, w)
        a, b = p[e[:, 0]], p[e[:, 1]]
        d = b - a
        t = np.clip(np.einsum("ij,ij->i", c - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-30), 0.0, 1.0)
        closest = np.linalg.norm(a + t[:, None] * d - c, axis=1).min()
        assert closest > r, f"{name} at weight {w:.3f}: a lid edge comes {r - closest:.4f} inside the eyeball"


def test_the_lid_slides_on_a_curved_path(rig):
    """Catches lid paths that run straight from open to shut (through the eyeball's bulge instead of over
    it; 0.1 % with the rim's twist about its own normal, 6.9 % when the animator imagined the rim staying
    on its sphere): the top of the rim leaves the chord between its rest and shut positions by at least
    10 % of the eye's height (the rim's vertical extent)."""
    mesh, motion = rig.mesh, rig.library["eyeBlinkLeft"]
    rim = _rim(rig)
    top = int(rim.vertices[np.argmax(mesh.vertices[rim.vertices, 1])])
    height = float(np.ptp(mesh.vertices[rim.vertices, 1]))
    path = np.array([_positions(mesh, motion, w)[top] for w in np.linspace(0.0, 1.0, 33)])
    chord = path[-1] - path[0]
    u = chord / np.linalg.norm(chord)
    rel = path - path[0]
    off = np.linalg.norm(rel - np.outer(rel @ u, u), axis=1).max()
    assert np.linalg.norm(chord) > 0.5 * height  # it does travel down over the eye
    assert off >= 0.1 * height, f"the lid's path leaves its chord by {off / height:.1%} of the eye's height"


def test_the_imagined_blink_rides_out_over_the_ball_and_shuts_on_it(rig):
    """Catches a blink target whose lid ends off the ball (a shut lid standing proud of the eye) or never
    rides out over it (the animator then grows a lid path down the chord): each rim vertex's imagined
    samples, measured from the eye's centre, keep its rest distance at the end and exceed it halfway
    by at most the lift (0.03), by the whole lift where the rim turns most."""
    from rigs.frog import body
    from rigs.frog.targets import SPECS, target_samples

    spec = next(s for s in SPECS if s.name == "eyeBlinkLeft")
    rim = _rim(rig)
    rest = rig.mesh.vertices[rim.vertices].astype(np.float64)
    samples = target_samples(spec, rim, rig.mesh, 4)
    centre = np.asarray(body.EYE.center, np.float64)
    r0 = np.linalg.norm(rest - centre, axis=1)
    r = np.linalg.norm(rest[:, None] + samples - centre, axis=2)
    np.testing.assert_allclose(r[:, -1], r0, atol=1e-9)
    out = r[:, 1] - r0  # halfway, t = 1/2: sin(pi t) = 1
    assert out.min() >= -1e-9 and abs(out.max() - 0.03) < 1e-9
    assert (np.linalg.norm(samples[:, -1], axis=1) > 0.1).sum() > 10  # the upper lid does travel


def _look_at(eye, target):
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, [0.0, 1.0, 0.0])
    s /= np.linalg.norm(s)
    return f, s, np.cross(s, f)


@pytest.mark.gl
def test_the_shut_eye_shows_no_sclera_inside_the_lids_outline(gl_ctx, rig):
    """Catches a blink that leaves a gap (white eye showing through a faceted seam between the lids): a
    512 x 512 close-up of the left eye at eyeBlinkLeft = 1 has no pixel of the sclera's colour inside
    the outline of the eye's opening at rest (the rim projected, 3 px in from its edge); at rest
    that outline is mostly sclera (the test sees the white when it is there)."""
    from skimage.draw import polygon

    from runtime.blend import Blender
    from runtime.render import Camera, Renderer

    mesh, library = rig.mesh, rig.library
    balls, _ = eyeballs(mesh)
    c = balls[0][0]
    rim = _rim(rig)
    cam = Camera(target=c.copy(), distance=1.3, yaw=6.0, pitch=6.0, fov=30.0, radius=1.0)
    size = 512
    eye = np.asarray(cam.eye, np.float64)
    f, s, u = _look_at(eye, c)
    rel = mesh.vertices[rim.vertices].astype(np.float64) - eye
    depth = rel @ f
    t = math.tan(math.radians(cam.fov) / 2)
    px = ((rel @ s) / (depth * t) + 1.0) / 2.0 * size
    py = (1.0 - (rel @ u) / (depth * t)) / 2.0 * size
    inside = np.zeros((size, size), bool)
    rr, cc = polygon(py, px, (size, size))
    inside[rr, cc] = True
    inside = binary_erosion(inside, iterations=3)
    assert inside.sum() > 0.05 * size * size  # the eye fills the close-up
    blender = Blender(mesh, library, backend="cpu", ctx=gl_ctx)
    r = Renderer(gl_ctx, mesh, blender.vertex_buffer, size=(size, size))
    try:
        shots = {}
        for w in (0.0, 1.0):
            vec = np.zeros(len(library))
            vec[library.index("eyeBlinkLeft")] = w
            blender.update(vec)
            r.render(cam)
            shots[w] = r.read()[..., :3].astype(int)
    finally:
        r.release(), blender.release()

    def sclera(img):  # the eyeball's white as lit (a grey-white: not the lid's green, not the pupil)
        R, G, B = img[..., 0], img[..., 1], img[..., 2]
        return (R > 120) & (B > 110) & (np.abs(R - G) < 30) & (np.abs(G - B) < 40)

    assert sclera(shots[0.0])[inside].mean() > 0.4
    white = sclera(shots[1.0]) & inside
    assert not white.any(), f"{int(white.sum())} sclera pixels inside the shut lid's outline"


def test_the_twist_of_an_eye_rim_rolls_it_over_the_ball(rig):
    """Catches the random twist prior turning an eye's rim about its own normal (the rim spins in place
    and the lids evolve straight paths): a twist of eye_l turns about an axis in the rim's plane through
    the eyeball's centre, so every rim vertex keeps its distance from the centre along the whole path;
    lines that are nearly flat (gaze circles, the head ring, the lips) still turn about their normal."""
    from evolution.lines import line_from_rig
    from evolution.operators import LineFrame, random_genome, rim_frame

    mesh = rig.mesh
    balls, _ = eyeballs(mesh)
    centre = mesh.vertices[balls[0][2]].astype(np.float64).mean(axis=0)
    line = line_from_rig(rig, "eye_l")
    frame = LineFrame.of(mesh, line, 4, rig.symmetry)
    axis, pivot, span = rim_frame(frame)
    np.testing.assert_allclose(pivot, centre, atol=1e-9)
    rest = mesh.vertices[line.vertices].astype(np.float64)
    normal = np.linalg.svd(rest - rest.mean(axis=0))[2][-1]
    assert abs(axis @ normal) < 0.05  # in the rim's plane, not along its normal
    assert 0.8 < span < 1.6  # the opening's height seen from the centre: ~70 degrees
    rng = np.random.default_rng(3)
    for _ in range(5):
        g, params = random_genome(frame, rng, "twist")
        samples = frame.geometry.line_samples(g)  # (n, S, 3) displacements
        r0 = np.linalg.norm(rest - centre, axis=1)
        r = np.linalg.norm(rest[:, None] + samples - centre, axis=2)
        np.testing.assert_allclose(r, np.repeat(r0[:, None], samples.shape[1], axis=1), atol=1e-9)
        assert np.abs(samples[:, -1]).max() > 0.01  # it does move
    for name in ("gaze_h_l", "gaze_v_l", "head", "mouth", "throat", "nose_l"):
        assert rim_frame(LineFrame.of(mesh, line_from_rig(rig, name), 4, rig.symmetry)) is None, name
