"""The Frog's Active Lines: landmark polylines on the body model, snapped to mesh vertices.

Each line is declared in rig.toml by anchors (vertex ids, in order); the evolution core
traces the shortest edge path through them. Anchors are the vertices nearest to
landmark points: points cast onto the surface from outside (`cast`), points on the
eyeball sphere, or the rim of the eye socket found on the mesh itself. Lines on the
frog's left are built once and mirrored (the mesh is symmetric vertex for vertex, so a
mirrored anchor is a vertex); lines across the middle are built symmetric.

Lines and what grows on them (rigs/frog/README.md has the full table):

========== ====== ===============================================================
line       kind   landmarks
========== ====== ===============================================================
mouth      closed both lip crests, from the middle of the upper lip (main points: upper
                  middle, left corner side, lower middle, right corner side)
chin       open   under the lower lip, corner to corner round the chin
muzzle     open   above the upper lip, cheek to cheek under the nostrils
brows      open   left brow, over the forehead between the eyes, right brow
brow_l/r   open   one brow ridge crest, inner end to outer end
eye_l/r    closed the rim of the eye opening (upper and lower lid margins), from its top
gaze_h_l/r closed the eyeball's horizontal great circle through the pupil, from the pupil
gaze_v_l/r closed its vertical great circle through the pupil, from the pupil
cheek_l/r  open   below the eye's outer corner to above the mouth corner
nose_l/r   closed round the nostril
throat     closed round the front of the vocal sac
head       closed round the head above the mouth (snout, cheeks, back of the head)
shoulder_l open   over the shoulder, front to back
arm_l      open   along the arm (its own piece): from where it leaves the shoulder, down the
                  outside of the upper arm, over the elbow and the forearm, the back of the hand,
                  to the middle finger's pad
hand_l     open   across the hand: the front finger's pad, over the knuckles, to the thumb's pad
========== ====== ===============================================================
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from . import body as B

__all__ = ["LINE_NAMES", "line_anchors", "cast", "mirror_line"]

FLIP = np.array([-1.0, 1.0, 1.0])
LINE_NAMES = [
    "mouth", "chin", "muzzle", "brows", "throat", "head",
    "brow_l", "brow_r", "eye_l", "eye_r", "gaze_h_l", "gaze_h_r", "gaze_v_l", "gaze_v_r", "cheek_l", "cheek_r",
    "nose_l", "nose_r", "shoulder_l", "shoulder_r", "arm_l", "arm_r", "hand_l", "hand_r",
]


def cast(sdf, starts: np.ndarray, ends: np.ndarray, step: float = 0.003) -> np.ndarray:
    """Where segments from `starts` (outside the solid) toward `ends` first enter it: (n, 3)."""
    starts, ends = (np.array(a, np.float64) for a in np.broadcast_arrays(starts, ends))
    d = ends - starts
    length = np.linalg.norm(d, axis=1)
    d = d / length[:, None]
    t = np.zeros(len(d))
    found = np.zeros(len(d), bool)
    for _ in range(int(np.ceil(length.max() / step)) + 1):
        nxt = np.minimum(t + step, length)
        hit = sdf(starts + nxt[:, None] * d) < 0
        t = np.where(found | hit, t, nxt)
        found |= hit
        if found.all():
            break
    if not found.all():
        raise RuntimeError("frog lines: a landmark ray missed the body")
    lo, hi = t, t + step
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        ins = sdf(starts + mid[:, None] * d) < 0
        hi = np.where(ins, mid, hi)
        lo = np.where(ins, lo, mid)
    return starts + (0.5 * (lo + hi))[:, None] * d


def _outward(sdf, pts: np.ndarray, toward: np.ndarray, reach: float = 0.12) -> np.ndarray:
    """`pts` snapped onto the surface along the rays from `toward` (inside) through them."""
    d = pts - toward
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return cast(sdf, pts + d * reach, toward)


def _eye_frame():
    e = B.EYE
    g = e.gaze_dir
    lateral = B._unit(np.cross(g, [0.0, 1.0, 0.0]))  # toward the nose for the left eye
    up = B._unit(np.cross(lateral, g))
    return np.asarray(e.center, np.float64), g, lateral, up


def _rim_loop(body: B.FrogBody) -> np.ndarray:
    """Vertex ids round the left eye's opening, in order: the head vertices just outside the
    socket (its wall is the head within EYE.socket + 0.012 of the eye centre), next to it."""
    v = body.vertices.astype(np.float64)
    head = ~body.parts["on_ball"]
    c = np.asarray(B.EYE.center)
    r = np.linalg.norm(v - c, axis=1)
    wall = head & (r < B.EYE.socket + 0.012) & (v[:, 0] > 0)
    f = body.faces
    # rim vertices: outside the wall, sharing a face with it
    touch = wall[f].any(axis=1) & ~wall[f].all(axis=1)
    rim = np.unique(f[touch][~wall[f[touch]]])
    rim = rim[head[rim]]
    # order them by angle round the gaze axis (the opening is star-shaped seen along the gaze)
    _, g, lat, up = _eye_frame()
    q = v[rim] - c
    ang = np.arctan2(q @ up, q @ lat)
    return rim[np.argsort(ang, kind="stable")]


def _ordered_unique(ids) -> list[int]:
    out: list[int] = []
    for k in ids:
        k = int(k)
        if k not in out:
            out.append(k)
    return out


def _left_points(body: B.FrogBody) -> dict[str, np.ndarray]:
    """Landmark points of the left and the middle lines (mesh units, in line order)."""
    model = body.model
    sdf = model.sdf
    e = B.EYE
    c, g, lat, up = _eye_frame()
    pts: dict[str, np.ndarray] = {}

    # lips: the crest of each lip roll, corner to corner (right corner first: t = -1 is x < 0)
    t_all = model.mouth_t
    idx = np.searchsorted(t_all, np.linspace(-0.96, 0.96, 17))
    mp, mo, mt = model.mouth_pts[idx], model.mouth_out[idx], np.abs(t_all[idx])
    taper = 1.0 - 0.55 * mt ** 3
    zero = np.zeros_like(mt)
    upper = mp + np.stack([zero, B.LIP_OFFSET[0] * taper, zero], 1) + mo * 0.02
    lower = mp + np.stack([zero, -B.LIP_OFFSET[1] * taper, zero], 1) + mo * 0.02
    upper = cast(sdf, upper + mo * 0.1, upper - mo * 0.1)
    lower = cast(sdf, lower + mo * 0.1, lower - mo * 0.1)
    ends = model.mouth_pts[[0, -1]] + model.mouth_tan[[0, -1]] * np.array([[-1.0], [1.0]]) * 0.018
    corners = cast(sdf, ends + model.mouth_out[[0, -1]] * 0.1, ends - model.mouth_out[[0, -1]] * 0.1)
    mid = len(upper) // 2
    # closed ring from the upper middle toward +x (the frog's left), round the lower lip, back
    pts["mouth"] = np.concatenate([upper[mid:], corners[1:], lower[::-1], corners[:1], upper[:mid]])

    # chin: under the lower lip, corner to corner; muzzle: above the upper lip, cheek to cheek
    s = np.linspace(-1.0, 1.0, 13)
    ang = s * np.radians(70.0)
    ring = lambda y, rz: np.stack([np.sin(ang) * 0.6, np.full_like(ang, y), np.cos(ang) * 0.6], 1)  # noqa: E731
    chin = ring(-0.17 + 0.06 * s ** 2, 0.6)
    pts["chin"] = cast(sdf, chin, np.stack([zero[:1].repeat(len(s)), chin[:, 1], np.full(len(s), 0.0)], 1))
    muz = ring(0.075 + 0.02 * s ** 2, 0.6)
    pts["muzzle"] = cast(sdf, muz, np.stack([np.zeros(len(s)), muz[:, 1], np.full(len(s), -0.05)], 1))

    # brow ridge crest: from the eye centre out through the ridge (inner end first)
    bp = model.brow_pts[np.linspace(0, len(model.brow_pts) - 1, 9).round().astype(int)]
    brow = cast(sdf, c + (bp - c) * 2.0, c)
    pts["brow_l"] = brow
    # both brows across the forehead: right brow outer to inner, the forehead, left inner to outer
    top = cast(sdf, np.array([[0.0, 0.75, 0.1]]), np.array([[0.0, 0.0, 0.1]]))
    pts["brows"] = np.concatenate([(brow * FLIP)[::-1], top, brow])

    # the eyeball's great circles through the pupil: horizontal (gaze_h) and vertical (gaze_v),
    # from the pupil's centre; each turns the ball about its own normal through the centre
    a = np.radians(np.arange(0.0, 360.0, 30.0))[:, None]
    pts["gaze_h_l"] = c + e.radius * (np.cos(a) * g + np.sin(a) * lat)
    pts["gaze_v_l"] = c + e.radius * (np.cos(a) * g + np.sin(a) * up)

    # cheek: over the cheek from below the eye's outer corner to above the mouth corner
    corner = model.mouth_pts[-1]
    a0 = c + np.array([0.1, -0.18, 0.12])
    b0 = corner + np.array([-0.02, 0.07, 0.0])
    s7 = np.linspace(0.0, 1.0, 7)[:, None]
    targets = a0 * (1 - s7) + b0 * s7
    inner = np.array([0.15, 0.0, 0.0])
    pts["cheek_l"] = cast(sdf, inner + (targets - inner) * 2.0, inner)

    # nostril: a ring round the dimple on the snout
    n0 = model.nostril
    nrm = B._unit(n0 - np.array([0.0, 0.0, -0.1]))
    t1 = B._unit(np.cross(nrm, [0.0, 0.0, 1.0]) if abs(nrm[2]) < 0.9 else np.cross(nrm, [1.0, 0.0, 0.0]))
    t2 = np.cross(nrm, t1)
    a = np.radians(np.arange(0.0, 360.0, 45.0))
    ringp = n0 + 0.036 * (np.cos(a)[:, None] * t1 + np.sin(a)[:, None] * t2)
    pts["nose_l"] = _outward(sdf, ringp, n0 - 0.25 * nrm)

    # throat: round the front of the vocal sac
    sc, sr = np.asarray(B.SAC[0]), np.asarray(B.SAC[1])
    a = np.radians(np.arange(0.0, 360.0, 30.0))  # from the top (on the mirror plane), toward +x first
    front = sc + np.array([0.0, -0.02, 0.0])
    ringp = front + np.stack([np.sin(a) * sr[0] * 0.62, np.cos(a) * sr[1] * 0.55, np.full_like(a, sr[2] * 1.2)], 1)
    pts["throat"] = _outward(sdf, ringp, front + np.array([0.0, 0.0, -0.1]))

    # head: round the head at y = 0.13 (over the snout, the cheeks, the back), from the front
    a = np.radians(np.arange(0.0, 360.0, 20.0))
    y = 0.13
    ringp = np.stack([np.sin(a) * 0.8, np.full_like(a, y), np.cos(a) * 0.8 + 0.03], 1)
    pts["head"] = cast(sdf, ringp, np.array([[0.0, y, 0.03]]))

    # shoulder: over the left shoulder, front to back
    sh = np.asarray(B.SHOULDER[0])
    a = np.radians(np.linspace(-60.0, 60.0, 7))
    ringp = sh + np.stack([np.zeros_like(a) + 0.02, np.cos(a) * 0.5, np.sin(a) * 0.5], 1)
    pts["shoulder_l"] = cast(sdf, ringp, sh + np.array([0.02, 0.0, 0.0]))
    return pts


def _arm_points() -> dict[str, np.ndarray]:
    """Landmark points of the left arm's lines, cast onto the arm's own surface from outside."""
    a = B.ARM
    sh, el, wr = (np.asarray(x, np.float64) for x in (a.shoulder, a.elbow, a.wrist))
    c, along, normal, side = B.hand_frame()
    tips, thumb = B.finger_tips()
    s = np.linspace(0.0, 1.0, 5)[:, None]
    upper = el * s + sh * (1 - s)
    upper = upper[2:]  # from below the shoulder's skin
    fore = wr * s[1:] + el * (1 - s[1:])
    hand = np.stack([c, c + along * a.palm[0] * 0.7])
    skeleton = np.concatenate([upper, fore, hand, tips[1:2]])
    out = np.concatenate([np.tile(B._unit([1.0, 0.15, 0.3]), (len(upper), 1)),
                          np.tile(B._unit([0.25, 1.0, 0.0]), (len(fore), 1)),
                          np.tile(normal, (len(hand) + 1, 1))])
    arm = cast(B.arm_sdf, skeleton + out * 0.2, skeleton)
    across = np.stack([tips[2], c + side * a.palm[2] * 0.5, c, c - side * a.palm[2] * 0.4, thumb])
    hand_line = cast(B.arm_sdf, across + normal * 0.15, across - normal * 0.02)
    return {"arm": arm, "hand": hand_line}


def mirror_line(body: B.FrogBody, anchors: list[int]) -> list[int]:
    """The anchors of the mirror image of a line (the mesh's vertex twins)."""
    v = body.vertices
    _, twin = cKDTree(v).query(v[anchors] * FLIP.astype(np.float32), workers=1)
    return [int(i) for i in twin]


def line_anchors(body: B.FrogBody) -> dict[str, tuple[list[int], bool]]:
    """Active Lines as (anchor vertex ids, closed), in LINE_NAMES order."""
    v = body.vertices.astype(np.float64)
    ball = body.parts["on_ball"]
    arm = body.parts.get("on_arm", np.zeros(len(v), bool))
    head_tree = cKDTree(np.where((ball | arm)[:, None], 1e6, v))
    ball_tree = cKDTree(np.where(ball[:, None], v, 1e6))
    pts = _left_points(body)

    def ids(p: np.ndarray, tree=head_tree) -> list[int]:
        return _ordered_unique(tree.query(p, workers=1)[1])

    lines: dict[str, tuple[list[int], bool]] = {}
    for name in ("mouth", "throat", "head"):
        lines[name] = (ids(pts[name]), True)
    for name in ("chin", "muzzle", "brows"):
        lines[name] = (ids(pts[name]), False)
    for name, closed in (("brow", False), ("cheek", False), ("nose", True), ("shoulder", False)):
        left = ids(pts[f"{name}_l"])
        lines[f"{name}_l"] = (left, closed)
        lines[f"{name}_r"] = (mirror_line(body, left), closed)
    arm_tree = cKDTree(np.where((arm & (v[:, 0] > 0))[:, None], v, 1e6))
    for name, pts_l in _arm_points().items():
        left = ids(pts_l, arm_tree)
        lines[f"{name}_l"], lines[f"{name}_r"] = (left, False), (mirror_line(body, left), False)
    for name in ("gaze_h", "gaze_v"):
        left = ids(pts[f"{name}_l"], ball_tree)
        lines[f"{name}_l"], lines[f"{name}_r"] = (left, True), (mirror_line(body, left), True)
    # the eye rim: every 4th vertex of the loop round the opening, from the top of the upper rim
    loop = _rim_loop(body)
    c, g, lat, up = _eye_frame()
    q = v[loop] - c
    start = int(np.argmax(q @ up - 0.5 * np.abs(q @ lat)))
    loop = np.roll(loop, -start)
    if (v[loop[1]] - v[loop[0]]) @ lat < 0:  # toward the nose first, like the ball ring
        loop = np.concatenate([loop[:1], loop[1:][::-1]])
    left = [int(i) for i in loop[::4]]
    lines["eye_l"], lines["eye_r"] = (left, True), (mirror_line(body, left), True)
    return {k: lines[k] for k in LINE_NAMES}
