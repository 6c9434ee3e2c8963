"""Lid and lip motions of the Frog never intersect: the lids stay outside the eyeball, the lips do not cross."""

from __future__ import annotations

import numpy as np
import pytest

from rigs.frog.looks import Looks, segments_hit_triangles, triangles_intersect
from runtime.rig import load_rig
from tests.helpers import eyeballs

WEIGHTS = np.linspace(0.0, 1.0, 33)


@pytest.fixture(scope="module")
def rig():
    return load_rig("frog")


@pytest.fixture(scope="module")
def looks(rig):
    from evolution.lines import line_from_rig

    return Looks(rig.mesh, line_from_rig(rig, "mouth"))


def lid_motions(library):
    return [m for m in library if m.meta["line"] in ("eye_l", "eye_r")]


def lip_motions(library):
    return [m for m in library if m.meta["line"] == "mouth"]


def test_every_lid_motion_stays_outside_the_eyeball_at_every_weight(rig):
    """Catches a lid that cuts into the eyeball anywhere along its path (the old linear blink went
    through the ball halfway): every head vertex a lid motion moves keeps outside both eyeballs'
    spheres at 33 weights in [0, 1], and no lid motion moves an eyeball vertex."""
    mesh, library = rig.mesh, rig.library
    balls, head = eyeballs(mesh)
    lids = lid_motions(library)
    assert {m.name for m in lids} == {f"eye{k}{s}" for k in ("Blink", "Squint", "Wide") for s in ("Left", "Right")}
    rest = mesh.vertices.astype(np.float64)
    worst = np.inf
    for m in lids:
        assert head[m.indices].all(), m.name
        for w in WEIGHTS:
            pos = rest[m.indices] + m.evaluate(w)
            for c, r, _ in balls:
                gap = float(np.linalg.norm(pos - c, axis=1).min() - r)
                worst = min(worst, gap)
                assert gap > 0.0, (m.name, w, gap)
    print(f"closest a lid comes to an eyeball: {worst:.4f} mesh units")


def test_no_face_motion_pushes_the_skin_into_an_eyeball(rig):
    """Catches a brow, cheek or sneer grown so large that it drags the skin of the socket into the
    eyeball (a sneer whose socket skin came 0.014 inside the ball; the grown brows and cheek squint went
    0.02-0.1 inside before the animator judged them by the lid check): for every motion but the head's
    (it carries the eyeballs) and the gaze (it turns a ball alone), no point of a head edge it moves
    comes inside either eyeball's sphere at 9 weights in [0, 1]."""
    mesh, library = rig.mesh, rig.library
    balls, head = eyeballs(mesh)
    rest = mesh.vertices.astype(np.float64)
    edges = mesh.edges
    edges = edges[head[edges[:, 0]] & head[edges[:, 1]]]
    checked = 0
    for m in library:
        if m.meta["line"] == "head" or m.meta["line"].startswith("gaze"):
            continue
        moved = np.zeros(mesh.n_vertices, bool)
        moved[m.indices] = True
        e = edges[moved[edges[:, 0]] | moved[edges[:, 1]]]
        if not len(e):
            assert m.meta["line"].startswith(("arm_", "hand_")), m.name  # a gesture moves its arm alone
            continue
        for w in np.linspace(0.0, 1.0, 9)[1:]:
            pos = rest.copy()
            pos[m.indices] += m.evaluate(w)
            a, d = pos[e[:, 0]], pos[e[:, 1]] - pos[e[:, 0]]
            for c, r, _ in balls:
                t = np.clip(np.einsum("ij,ij->i", c - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-30), 0.0, 1.0)
                gap = float(np.linalg.norm(a + t[:, None] * d - c, axis=1).min() - r)
                assert gap > 0.0, f"{m.name} at weight {w:.3f}: its skin comes {-gap:.4f} inside an eyeball"
        checked += 1
    assert checked >= 50


def _front_coverage(mesh, positions, center, radius) -> float:
    """The first face hit (-1: none) by each ray along -z over a grid on the eyeball's front disc:
    an orthographic z-buffer of the mesh."""
    from scipy.spatial import cKDTree

    xs = np.linspace(center[0] - 0.7 * radius, center[0] + 0.7 * radius, 29)
    ys = np.linspace(center[1] - 0.7 * radius, center[1] + 0.7 * radius, 29)
    P = np.array([(x, y) for x in xs for y in ys])
    P = P[np.linalg.norm(P - center[:2], axis=1) < 0.7 * radius]
    tri = positions[mesh.faces]
    front = tri[:, :, 2].max(axis=1) > center[2] - 0.02
    tri_ids = np.flatnonzero(front)
    t2 = tri[tri_ids][:, :, :2]
    cen = t2.mean(axis=1)
    reach = np.linalg.norm(t2 - cen[:, None], axis=2).max()
    tree = cKDTree(cen)
    hits = []
    for p in P:
        cand = np.asarray(tree.query_ball_point(p, reach), np.int64)
        a, b, c = t2[cand, 0], t2[cand, 1], t2[cand, 2]
        v0, v1, v2 = b - a, c - a, p - a
        den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
        ok = np.abs(den) > 1e-14
        u = np.where(ok, (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / np.where(ok, den, 1), -1)
        v = np.where(ok, (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / np.where(ok, den, 1), -1)
        inside = ok & (u >= 0) & (v >= 0) & (u + v <= 1)
        if not inside.any():
            hits.append(-1)
            continue
        z = (1 - u - v) * tri[tri_ids[cand], 0, 2] + u * tri[tri_ids[cand], 1, 2] + v * tri[tri_ids[cand], 2, 2]
        z = np.where(inside, z, -np.inf)
        hits.append(int(tri_ids[cand[np.argmax(z)]]))
    return np.asarray(hits)


def test_the_blink_closes_the_eye_and_wide_opens_it(rig):
    """Catches a blink that leaves the eye open (lids that stop short or gape at the corners) or a wide
    that covers more of it: seen from the front, the share of the eyeball's face that is visible."""
    mesh, library = rig.mesh, rig.library
    balls, head = eyeballs(mesh)
    ball_face = ~head[mesh.faces[:, 0]]
    rest = mesh.vertices.astype(np.float64)

    def visible(name, w, eye):
        pos = rest.copy()
        if name:
            m = library[name]
            pos[m.indices] += m.evaluate(w)
        c, r, _ = eye
        hits = _front_coverage(mesh, pos, c, r)
        return float(np.mean([h >= 0 and ball_face[h] for h in hits]))

    left = max(balls, key=lambda b: b[0][0])
    open_ = visible(None, 0, left)
    closed = visible("eyeBlinkLeft", 1.0, left)
    half = visible("eyeBlinkLeft", 0.5, left)
    wide = visible("eyeWideLeft", 1.0, left)
    squint = visible("eyeSquintLeft", 1.0, left)
    print(f"eyeball visible from the front: rest {open_:.2f}, half blink {half:.2f}, blink {closed:.2f}, "
          f"squint {squint:.2f}, wide {wide:.2f}")
    assert open_ > 0.5
    assert closed < 0.08 and closed < half < open_
    assert squint < open_ and wide >= open_


def test_no_lip_motion_crosses_the_lips_at_any_weight(rig, looks):
    """Catches a mouth motion whose upper lip passes through the lower one (a press or a roll pushed
    too far, a jaw that slides the lower lip into the upper): exact triangle tests between the lips
    at 33 weights in [0, 1], for every motion of the mouth line."""
    library = rig.library
    motions = lip_motions(library)
    assert len(motions) >= 25 and "jawOpen" in {m.name for m in motions}
    assert not triangles_intersect(looks.rest, looks.upper_faces, looks.lower_faces)  # the rest pose
    for m in motions:
        for w in WEIGHTS:
            pos = looks.positions(m, w)
            assert not triangles_intersect(pos, looks.upper_faces, looks.lower_faces), (m.name, w)


def test_the_lip_check_sees_lips_that_cross(rig, looks):
    """Catches a check that cannot fail: pushing the lower lip up through the upper one by 0.08 (a lip
    is ~0.06 thick) must be reported, and so must a lower lip pushed only part of the way in."""
    v = looks.rest.copy()
    lower = np.unique(looks.lower_faces)
    assert not triangles_intersect(v, looks.upper_faces, looks.lower_faces)
    v[lower, 1] += 0.08
    assert triangles_intersect(v, looks.upper_faces, looks.lower_faces)
    v = looks.rest.copy()
    v[lower, 1] += 0.03
    v[lower, 2] += 0.01
    assert triangles_intersect(v, looks.upper_faces, looks.lower_faces)


def test_segment_triangle_hits_by_hand():
    """Catches sign or bound errors in the exact test (fixtures worked out by hand)."""
    a, b, c = np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]])
    seg = lambda p, q: segments_hit_triangles(np.array([p], float), np.array([q], float), a, b, c)[0]  # noqa: E731
    assert seg((0.2, 0.2, -1), (0.2, 0.2, 1))          # through the inside
    assert not seg((0.2, 0.2, 0.1), (0.2, 0.2, 1))     # stops above it
    assert not seg((0.8, 0.8, -1), (0.8, 0.8, 1))      # outside the hypotenuse (u + v = 1.6)
    assert seg((0.5, 0.5, -1), (0.5, 0.5, 1))          # on the hypotenuse: counts
    assert not seg((0.2, 0.2, 0.0), (0.6, 0.2, 0.0))   # lying in the plane: parallel, not a crossing


def test_lid_clearance_measure_by_hand():
    """Catches a clearance that measures from the wrong centre or radius, or only at the vertices (a
    stretched lid triangle cuts the ball between vertices that stay clear): a hand-made sphere and a
    point pushed inside it by a motion; the clearance is that of the pushed point's edges, by hand."""
    from runtime.mesh import Mesh
    from runtime.motion import BasicMotion
    from evolution.synthetic import geodesic_sphere

    s = geodesic_sphere(3)
    ball = s.vertices.astype(np.float64) * 0.5 + np.array([3.0, 0, 0])
    head = s.vertices.astype(np.float64) * 2.0
    mesh = Mesh(np.concatenate([head, ball]), np.concatenate([s.faces, s.faces + len(head)]))
    lk = Looks(mesh)
    (eye,) = lk.eyes
    assert np.allclose(eye.center, [3, 0, 0]) and abs(eye.radius - 0.5) < 1e-6
    top = int(np.argmax(head[:, 0]))  # the head vertex nearest the ball
    p = mesh.vertices[top].astype(np.float64)
    m = BasicMotion("push", [top], np.array([[[0.75, 0, 0]]] * 4) * np.arange(1, 5)[:, None, None] / 4)
    nbrs = np.unique(s.faces[(s.faces == top).any(axis=1)])
    nbrs = nbrs[nbrs != top]
    c = np.array([3.0, 0, 0])

    def by_hand(shift):  # the closest point to c on each segment from the pushed point to a neighbour
        a = p + [shift, 0, 0]
        best = np.inf
        for q in mesh.vertices[nbrs].astype(np.float64):
            d = q - a
            t = np.clip((c - a) @ d / (d @ d), 0.0, 1.0)
            best = min(best, np.linalg.norm(a + t * d - c))
        return best - 0.5

    inside = by_hand(0.75)  # at w = 1
    assert inside < np.linalg.norm(p + [0.75, 0, 0] - c) - 0.5 < 0  # deeper than the vertex itself
    assert abs(lk.lid_clear(m, eye, n=4) - inside) < 1e-5
    halfway = by_hand(0.375)
    assert abs(lk.lid_clear(m, eye, n=2) - min(halfway, inside)) < 1e-5