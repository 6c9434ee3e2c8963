"""The Frog's motions and expressions read at thumbnail size: rendered alone at 256 x 208 with the default
camera, each differs visibly from the rest frame, and the eight Hjortsjö expressions from one another."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from runtime.rig import load_rig

pytestmark = pytest.mark.gl

EIGHT = ("angry", "happy", "self_satisfied", "sad", "sceptic", "frightened", "condescending", "disgusted")
GAZE_LINES = ("gaze_h_l", "gaze_h_r", "gaze_v_l", "gaze_v_r")  # pupil-only motions: they turn the eyeball alone


@pytest.fixture(scope="module")
def shots(gl_ctx):
    """{label: (H, W, 3) float64} for the rest frame, every motion at weight 1 and the eight expressions
    as the mapping file (what the show plays) defines them."""
    from runtime.blend import Blender
    from runtime.render import Renderer

    rig = load_rig("frog")
    library = rig.library
    tables = tomllib.loads(rig.mapping_path.read_text(encoding="utf-8"))["expression"]
    expressions = {t["name"]: t["weights"] for t in tables if t["name"] in EIGHT}
    assert sorted(expressions) == sorted(EIGHT)
    blender = Blender(rig.mesh, library, backend="cpu", ctx=gl_ctx)
    r = Renderer(gl_ctx, rig.mesh, blender.vertex_buffer, size=(256, 208))
    out = {}
    try:
        def shot(weights):
            vec = np.zeros(len(library))
            for name, w in weights.items():
                k = library.index(name)
                vec[k] = library[k].clamp_weight(w)
            blender.update(vec)
            r.render()
            return r.read()[..., :3].astype(np.float64)

        out["rest"] = shot({})
        for m in library:
            out[m.name] = shot({m.name: 1.0})
        for name, weights in expressions.items():
            out[f"[{name}]"] = shot(weights)
    finally:
        r.release(), blender.release()
    return out, {m.name: m.meta.get("line") for m in library}


def test_every_pair_of_the_eight_expressions_reads_apart(shots):
    """Catches expressions a viewer cannot tell apart at thumbnail size (sad, sceptic and condescending
    looked alike; angry and disgusted differed by 3.9): every pair differs by a mean absolute pixel
    difference of at least 4.0 (0-255)."""
    img, _ = shots
    worst = min((np.abs(img[f"[{a}]"] - img[f"[{b}]"]).mean(), a, b)
                for i, a in enumerate(EIGHT) for b in EIGHT[i + 1:])
    assert worst[0] >= 4.0, f"{worst[1]} and {worst[2]} differ by only {worst[0]:.2f}"


def _faint(shots) -> dict[str, float]:
    img, lines = shots
    diff = {name: round(float(np.abs(img[name] - img["rest"]).mean()), 3) for name, line in lines.items()
            if line not in GAZE_LINES}
    return {k: v for k, v in diff.items() if v < 1.0}


def test_every_motion_alone_differs_from_rest(shots):
    """Catches Basic Motions too small to read (39 of the 77 were, nostril_flare 0.10 ... jawForward 0.996;
    the last were the nostril flares, 0.34 / 0.37, their ring under the eye's corner, and the brow downs,
    1.004 / 0.996, stopped by the lid check while they pushed the brow into the ball): rendered alone at
    256 x 208, each but the pupil-only gaze motions differs from the rest frame by a mean absolute pixel
    difference of at least 1.0."""
    faint = _faint(shots)
    assert not faint, f"{len(faint)} motions differ from rest by < 1.0: {faint}"


LAST_FAINT = ("nostril_flare_l", "nostril_flare_r", "browDownLeft", "browDownRight")


def test_the_last_faint_motions_read(shots):
    """Catches the nostril flares and brow downs falling back to the edge of reading (they were 0.34 / 0.37
    and 1.004 / 0.996: their material reached the other side, or the lid check stopped the brow as it
    pushed the lid's skin into the ball): each differs from rest by at least 1.1, a margin that another
    CPU's rounding cannot take away."""
    img, _ = shots
    diff = {name: round(float(np.abs(img[name] - img["rest"]).mean()), 3) for name in LAST_FAINT}
    assert min(diff.values()) >= 1.1, diff
