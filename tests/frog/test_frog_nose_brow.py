"""The Frog's nose and brow motions hold a close-up: a nostril flare widens the opening (not a block raised
on the snout), a sneer raises the skin beside the nose (not the nostril alone, like a trunk), a raised
brow is an arch over the eye inside the head's proportions (not a horn cut off at the top of its tile).
Measured on the mesh and the library alone, against the nostril's ring and the eyeball found on the mesh."""

from __future__ import annotations

import numpy as np
import pytest

from runtime.rig import load_rig
from tests.helpers import camera_ndc, eyeballs


@pytest.fixture(scope="module")
def rig():
    return load_rig("frog")


def _ring(rig, side: str):
    """(rest ring positions (n, 3) float64, its centre, its mean radius, its vertex ids) of nose_<side>."""
    from evolution.lines import line_from_rig

    line = line_from_rig(rig, f"nose_{side}")
    P = rig.mesh.vertices[line.vertices].astype(np.float64)
    c = P.mean(axis=0)
    return P, c, float(np.linalg.norm(P - c, axis=1).mean()), line.vertices


def _face_normals(p, f):
    n = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)


def _turned(mesh, d, deg: float = 60.0) -> int:
    """How many faces the displacement d (V, 3) turns by more than `deg` (the walls of a raised block)."""
    rest = mesh.vertices.astype(np.float64)
    f = mesh.faces
    cos = np.einsum("ij,ij->i", _face_normals(rest, f), _face_normals(rest + d, f))
    return int((cos < np.cos(np.radians(deg))).sum())


@pytest.mark.parametrize("side", ["l", "r"])
def test_the_nostril_flare_widens_the_opening_not_a_block(rig, side):
    """Catches a flare that raises a box-like lump on the snout (its ring pushed out to 4.1 times its radius,
    466 faces turned on end, the walls of a block): at weight 1 the nostril's ring widens to between 1.5
    and 3 times its rest radius, the ring's centre stays within one radius of where it was, and fewer than
    60 faces turn by more than 60 degrees."""
    mesh, library = rig.mesh, rig.library
    P, c, r0, ids = _ring(rig, side)
    d = library[f"nostril_flare_{side}"].dense(mesh.n_vertices, 1.0).astype(np.float64)
    Q = P + d[ids]
    r1 = float(np.linalg.norm(Q - Q.mean(axis=0), axis=1).mean())
    assert 1.5 * r0 <= r1 <= 3.0 * r0, f"the nostril's ring widens {r1 / r0:.2f} times"
    assert np.linalg.norm(Q.mean(axis=0) - c) <= r0
    turned = _turned(mesh, d)
    assert turned < 60, f"{turned} faces turned on end (a block's walls)"


@pytest.mark.parametrize("side", ["Left", "Right"])
def test_the_sneer_raises_the_skin_beside_the_nose_not_a_trunk(rig, side):
    """Catches a sneer that extrudes the nostril like a trunk (the ring lifted 0.15 on a narrow material: the
    skin three ring radii away moved 2 % of the ring's rise, 188 faces turned on end): at weight 1 the skin
    three ring radii from the nostril's centre moves by at least a quarter of the motion's largest step,
    fewer than 80 faces turn by more than 60 degrees, the ring rises, and the snout's tip (its most forward
    vertex on the middle plane) stays (under 5 % of the largest step)."""
    mesh, library = rig.mesh, rig.library
    P, c, r0, ids = _ring(rig, side[0].lower())
    rest = mesh.vertices.astype(np.float64)
    d = library[f"noseSneer{side}"].dense(mesh.n_vertices, 1.0).astype(np.float64)
    size = np.linalg.norm(d, axis=1)
    far = np.linalg.norm(rest - c, axis=1) > 3.0 * r0
    assert size[far].max() >= 0.25 * size.max(), f"{size[far].max() / size.max():.3f}: the nostril rises alone"
    turned = _turned(mesh, d)
    assert turned < 80, f"{turned} faces turned on end (a trunk's walls)"
    assert (P + d[ids]).mean(axis=0)[1] - c[1] > r0  # it does raise the nose's skin
    _, head = eyeballs(mesh)
    mid = head & (rest[:, 0] == 0.0) & (rest[:, 1] > 0.0) & (rest[:, 1] < 0.3)
    tip = np.flatnonzero(mid)[np.argmax(rest[mid, 2])]
    assert size[tip] < 0.05 * size.max(), f"the snout's tip moves {size[tip]:.4f}"


@pytest.mark.parametrize("side", ["l", "r"])
def test_the_raised_brow_is_an_arch_inside_the_heads_proportions(rig, side):
    """Catches a raised brow that stands up as a horn (the head's top rose 0.14, 0.89 of the eyeball's
    radius, and at the top of its weight range it left the rig sheet's tile): at weight 1 the head's top
    rises by at most 0.6 of the eyeball's radius, by at least 0.25 of it (the arch shows), and at the top
    of its clamp every head vertex stays inside the rig sheet's frame (the camera of `mimesys rig sheet`,
    256 x 208 tiles), below 0.95 of its half height."""
    from runtime.render import Camera
    from runtime.rigsheet import _face_bounds

    mesh, library = rig.mesh, rig.library
    motion = library[f"brow_raise_{side}"]
    balls, head = eyeballs(mesh)
    radius = balls[0][1]
    rest = mesh.vertices.astype(np.float64)
    rise = float((rest + motion.dense(mesh.n_vertices, 1.0))[head, 1].max() - rest[head, 1].max())
    assert 0.25 * radius <= rise <= 0.6 * radius, f"the head's top rises {rise / radius:.2f} of the eyeball's radius"
    aspect = 256 / 208
    cam = Camera.framing(_face_bounds(mesh), aspect=aspect)
    top = rest + motion.dense(mesh.n_vertices, float(motion.clamp[1]))
    _, y, _ = camera_ndc(cam, top[head], aspect=aspect)
    assert y.max() < 0.95, f"the brow reaches {y.max():.3f} of the tile's half height"
