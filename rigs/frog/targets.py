"""What the animator wants of each of the Frog's Basic Motions: the imagined motion of its line.

The scripted animator (`studio`) evolves each motion towards one of these, the way the
paper's animator worked towards an idea: it sees how far the line of each individual is,
at every sample of the path, from where it imagines it, and chooses accordingly. A target
is the path of every line vertex, (n, S, 3) samples p(j/S) in mesh units, written here
as a few lines of geometry (a lift, a turn about an axis, a profile along the line). It
is never put into the mesh: only the genomes the operators make are.

`SPECS` lists the motions in build order: ARKit's names where one fits (so a phone's face
tracker drives them with no mapping), cartoon extras in snake_case. A spec with
``mirror`` also yields its mirror image under that name (a Left → Right pair; the right
one is the reflected genome on the mirror line, not evolved again).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import body as B

__all__ = ["Spec", "SPECS", "TargetContext", "target_samples"]


@dataclass(frozen=True)
class Spec:
    """One motion to grow.

    line      : the Active Line it grows on
    target    : (ctx) -> (n, S, 3) target samples of the line vertices
    shape     : the random shape prior the animator asks for first (None: any)
    link      : mutation link the animator uses for this motion (None | linked | mirrored)
    material  : (e, mu, inner) of its session
    clamp     : weight range
    mirror    : name of its mirror image (None: no pair)
    check     : "lid" | "lip" | None — the individual must pass this look check to be chosen
    budget    : most individuals the animator makes
    goal      : it stops at this error (relative RMS over the line's samples)
    """

    name: str
    line: str
    target: object
    shape: str | None = None
    link: str | None = None
    material: tuple = (0.06, 2.0, 0.3)
    clamp: tuple = (0.0, 1.0)
    mirror: str | None = None
    check: str | None = None
    budget: int = 160
    goal: float = 0.04
    session: str = ""

    @property
    def session_name(self) -> str:
        return self.session or self.name


@dataclass
class TargetContext:
    """A line's rest geometry: P (n, 3) float64 positions, s (n,) arc fraction from its first vertex."""

    P: np.ndarray
    s: np.ndarray
    S: int = 4
    geometry: object = None  # evolution.genome.LineGeometry of the line
    extra: dict = field(default_factory=dict)

    def at_main(self, d) -> np.ndarray:
        """Straight paths: the line's main points move by d (k, 3), the line between them eases
        from one to the next as a line does (the shape-preserving interpolation of the genome)."""
        return self.moves(self.geometry.interpolate(np.asarray(d, np.float64)))

    def moves(self, d: np.ndarray) -> np.ndarray:
        """Straight paths to the end displacements d (n, 3)."""
        t = (np.arange(1, self.S + 1) / self.S)[None, :, None]
        return t * np.asarray(d, np.float64)[:, None, :]

    def turns(self, axis, pivot, angle: np.ndarray, shift: np.ndarray | None = None) -> np.ndarray:
        """Each vertex turned about the line (pivot, unit axis) by its angle (radians), plus a shift."""
        from evolution.genome import rotate

        axis = np.asarray(axis, np.float64) / np.linalg.norm(axis)
        self.extra["turn"] = (axis, np.asarray(pivot, np.float64), np.asarray(angle, np.float64), shift)
        rel = self.P - np.asarray(pivot, np.float64)
        out = np.empty((len(self.P), self.S, 3))
        for j in range(1, self.S + 1):
            out[:, j - 1] = rotate((np.asarray(angle) * j / self.S)[:, None] * axis[None], rel) - rel
            if shift is not None:
                out[:, j - 1] += np.asarray(shift) * j / self.S
        return out


def target_context(line, mesh, S: int = 4) -> TargetContext:
    from evolution.genome import LineGeometry

    P = mesh.vertices[line.vertices].astype(np.float64)
    return TargetContext(P, line.arc / max(line.length, 1e-12), S, LineGeometry.of(mesh, line))


def target_samples(spec: Spec, line, mesh, S: int = 4) -> np.ndarray:
    return np.asarray(spec.target(target_context(line, mesh, S)), np.float64)


# ----------------------------------------------------------------------------- helpers


def ss(e0: float, e1: float, x) -> np.ndarray:
    return B.smoothstep(e0, e1, x)


def bump(x, center: float, width: float) -> np.ndarray:
    """A smooth bump: 1 at `center`, 0 from `width` away."""
    return ss(width, 0.0, np.abs(np.asarray(x) - center))


def eye():
    e = B.EYE
    c = np.asarray(e.center, np.float64)
    g = e.gaze_dir
    lat = B._unit(np.cross(g, [0.0, 1.0, 0.0]))  # toward the nose (-x) for the left eye
    up = B._unit(np.cross(lat, g))
    return c, g, lat, up


UP, DOWN, FWD, BACK, OUT = (np.array(v, np.float64) for v in ([0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [1, 0, 0]))


def _vec(*xyz) -> np.ndarray:
    return np.array(xyz, np.float64)


# ----------------------------------------------------------------------------- eyes


def _rim(ctx):
    """For the rim ring: the eye centre, its lateral axis, each vertex's elevation (degrees, in the
    plane of gaze and up: turning about the lateral axis adds to it exactly) and a weight that is 1
    in front of the eye and fades to 0 behind it."""
    c, g, lat, up = eye()
    q = ctx.P - c
    elev = np.degrees(np.arctan2(q @ up, q @ g))
    front = ss(-0.03, 0.06, q @ g)
    return c, lat, elev, front


def lids(k_up: float, k_low: float, meet: float = -6.0):
    """Each rim vertex turns about the eye's lateral axis through its centre toward the elevation
    `meet` (degrees): the upper rim (above it) by k_up of the way, the lower by k_low (negative
    k: away from it). k = 1 for both closes the eye; corners, already at `meet`, stay."""

    def f(ctx):
        c, lat, elev, front = _rim(ctx)
        k = np.where(elev > meet, k_up, k_low)
        # turning about `lat` (toward the nose) by +a raises the elevation by a
        ang = np.radians(k * (meet - elev)) * front
        return ctx.turns(lat, c, ang)

    return f


def lids_main(k_up: float, k_low: float, meet: float = -6.0):
    """As `lids`, but the animator imagines the turn at the rim's main points (top, corners, bottom)
    and the rim between them easing as a line does: every vertex turns about the lateral axis through
    the eye's centre, on an arc over the eyeball."""

    def f(ctx):
        c, lat, elev, front = _rim(ctx)
        main = ctx.geometry.line.main
        k = np.where(elev[main] > meet, k_up, k_low)
        ang_main = np.radians(k * (meet - elev[main])) * front[main]
        ang = ctx.geometry.interpolate(ang_main[:, None])[:, 0]
        return ctx.turns(lat, c, ang)

    return f


def rolled_out(turned: np.ndarray, ctx, lift: float) -> np.ndarray:
    """Turned rim samples (n, S, 3) ridden out over the ball: each vertex rises off the eye's centre by
    `lift` (mesh units) times sin(pi t) at path time t, times its share of the largest turn (the
    corners, which stay, do not rise). The lid is skin of some thickness rolling over a bulge: the
    material carries the skin behind the rim along each sample's chord, so a rim that stayed on
    its sphere would pull that skin into the ball halfway down; riding out, the path bows over
    the ball's front as a lid's does (the ends, open and shut, stay where the turn puts them)."""
    axis, pivot, angle, _ = ctx.extra["turn"]
    S = turned.shape[1]
    share = np.abs(angle) / max(float(np.abs(angle).max()), 1e-12)
    out = turned.copy()
    for j in range(S):
        radial = ctx.P + turned[:, j] - pivot
        radial /= np.linalg.norm(radial, axis=1, keepdims=True)
        out[:, j] += lift * np.sin(np.pi * (j + 1) / S) * share[:, None] * radial
    return out


def blink(meet: float = -22.0, overshoot: float = 8.0, lift: float = 0.03):
    """The eye shuts as a lid does: every rim vertex turns about the eye's lateral axis through its
    centre (on an arc over the eyeball) to a closed line that runs from corner to corner, `meet`
    degrees of elevation at its middle (the upper lid travels most of the way, the lower rises a
    little). The upper rim ends `overshoot` degrees below the lower (the lids overlap, so no gap
    can open between them), tapering to nothing at the corners, which stay. On the way the rim
    rides out over the ball by up to `lift` (`rolled_out`): the animator imagines the lid rolling
    over the bulge, not sliding down its chord."""

    def f(ctx):
        c, lat, elev, front = _rim(ctx)
        _, g, _, _ = eye()
        q = ctx.P - c
        az = np.degrees(np.arctan2(q @ lat, q @ g))
        line = ctx.geometry.line
        main = line.main  # top, outer corner, bottom, inner corner
        a0, a1 = az[main[1]], az[main[3]]
        e0, e1 = elev[main[1]], elev[main[3]]
        s = np.clip((az - 0.5 * (a0 + a1)) / (0.5 * (a1 - a0)), -1.0, 1.0)  # -1 outer corner, +1 inner
        corner = np.where(s < 0, e0, e1)
        closed = corner * s ** 2 + meet * (1.0 - s ** 2)
        n = len(ctx.P)
        idx = np.arange(n)
        lower = (idx > main[1]) & (idx < main[3])
        end = np.where(lower, closed, closed - overshoot * (1.0 - s ** 4))
        ang = np.radians(end - elev) * front
        return rolled_out(ctx.turns(lat, c, ang), ctx, lift)

    return f


def look(yaw_deg: float, pitch_deg: float):
    """The eyeball ring turns: yaw about the vertical (+: toward +x), pitch about the lateral axis (+: up)."""

    def f(ctx):
        c, g, lat, up = eye()
        if yaw_deg:
            return ctx.turns(UP, c, np.full(len(ctx.P), np.radians(yaw_deg)))
        return ctx.turns(lat, c, np.full(len(ctx.P), np.radians(pitch_deg)))

    return f


# ----------------------------------------------------------------------------- brows, cheeks, nose


def uniform(d):
    def f(ctx):
        return ctx.moves(np.broadcast_to(np.asarray(d, np.float64), ctx.P.shape))

    return f


def puff(d, reach: float = 0.8):
    """The cheek line moves by d, least at its end under the eye's outer corner (s = 0), fully from
    `reach` of the way down: moved whole, it pulled the lower lid off the ball (a dark crescent)."""

    def f(ctx):
        w = ss(0.0, reach, ctx.s)
        return ctx.moves(w[:, None] * np.asarray(d, np.float64)[None])

    return f


def main_moves(*d):
    """Main points move by d[0..k-1] (3-vectors); see `TargetContext.at_main`."""

    def f(ctx):
        return ctx.at_main(np.array(d, np.float64))

    return f


def sym4(top, side_left, bottom):
    """Mouth ring (upper middle, left corner, lower middle, right corner): the right corner mirrors the left."""
    side_left = np.asarray(side_left, np.float64)
    return main_moves(top, side_left, bottom, side_left * np.array([-1.0, 1.0, 1.0]))


def sym3(left_end, middle):
    """An open line across the middle (right end, middle, left end): the right end mirrors the left."""
    left_end = np.asarray(left_end, np.float64)
    return main_moves(left_end * np.array([-1.0, 1.0, 1.0]), middle, left_end)


def jaw(angle_deg: float, corner_share: float = 0.25):
    """The lower lip turns down about the hinge behind the mouth corners, most in the middle
    (the corners by `corner_share` of it); the upper lip stays."""
    hinge = _vec(0.0, 0.05, -0.05)

    def f(ctx):
        a = np.radians(angle_deg)
        ang = ctx.geometry.interpolate(np.array([[0.0], [corner_share * a], [a], [corner_share * a]]))[:, 0]
        return ctx.turns(OUT, hinge, ang)

    return f


Z = (0.0, 0.0, 0.0)


# ----------------------------------------------------------------------------- head and body


def head_turn(axis, pivot, deg: float, straight: bool = False):
    """The head line turns about (pivot, axis); straight: each vertex goes straight to where the
    turn takes it (a nod or a tilt of a few degrees, grown as translations of the ring's parts)."""

    def f(ctx):
        turned = ctx.turns(axis, pivot, np.full(len(ctx.P), np.radians(deg)))
        if straight:
            ctx.extra.pop("turn")
            return ctx.moves(turned[:, -1])
        return turned

    return f


def radial_main(amount: float, along=None):
    """A closed ring's main points move away from their centre by `amount` (plus a shift); between
    them the ring eases as a line does."""

    def f(ctx):
        m = ctx.P[ctx.geometry.line.main]
        r = m - m.mean(axis=0)
        r /= np.linalg.norm(r, axis=1, keepdims=True)
        return ctx.at_main(amount * r + (0.0 if along is None else np.asarray(along)[None]))

    return f


def brow_arch(slide, rise):
    """The brow ridge slides up over the eye's dome as skin does, in an arch: each main point moves
    `slide[k]` along the dome (up, square to the line from the eye's centre) and `rise[k]` off it;
    lifted straight up on top of the eye the ridge stood up as a horn past the head's outline."""

    def f(ctx):
        c, _, _, _ = eye()
        m = ctx.P[ctx.geometry.line.main]
        radial = m - c
        radial /= np.linalg.norm(radial, axis=1, keepdims=True)
        tangent = UP[None] - (radial @ UP)[:, None] * radial
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        d = np.asarray(slide, np.float64)[:, None] * tangent + np.asarray(rise, np.float64)[:, None] * radial
        return ctx.at_main(d)

    return f


def sneer(d, inner: float = 0.1):
    """A sneer raises the skin beside the nose: the nostril's ring moves by d, its outer side (away from
    the middle, toward the cheek) fully, its side toward the middle by `inner` of it, easing between (at
    the ring's main points; the ring between them eases as a line does). The middle of the snout stays,
    so the material can be wide enough to lift the cheek's skin and the upper lip's side without the
    nostril rising alone like a trunk."""

    def f(ctx):
        m = ctx.P[ctx.geometry.line.main]
        x = np.abs(m[:, 0])
        w = inner + (1.0 - inner) * ss(x.min(), x.max(), x)
        return ctx.at_main(w[:, None] * np.asarray(d, np.float64)[None])

    return f


def flare(amount: float, lift: float, inner: float = 1.0):
    """A nostril's ring widens: its main points move away from the ring's centre in the ring's plane by
    `amount` and out of the snout (along the plane's normal, away from the head) by `lift`; between them
    the ring eases as a line does. The rim of the opening flares, the dark inside widens with it."""

    def f(ctx):
        m = ctx.P[ctx.geometry.line.main]
        c = ctx.P.mean(axis=0)
        normal = np.linalg.svd(ctx.P - c)[2][-1]
        if normal @ c < 0:  # away from the head's middle
            normal = -normal
        r = m - m.mean(axis=0)
        r -= (r @ normal)[:, None] * normal[None]
        r /= np.linalg.norm(r, axis=1, keepdims=True)
        x = np.abs(m[:, 0])
        w = inner + (1.0 - inner) * ss(x.min(), x.max(), x)
        return ctx.at_main(w[:, None] * (amount * r + lift * normal[None]))

    return f


NECK = _vec(0.0, -0.25, -0.05)
HEAD_C = _vec(0.0, 0.05, -0.02)

EYE_M = (0.04, 4.0, 0.1)       # lids: a thin band moves, so nothing behind the rim dips toward the ball
BALL_M = (0.12, 2.0, 2.0)      # the eyeball turns as a whole (its back fades)
BROW_M = (0.14, 2.0, 0.4)      # the skin round a brow follows far enough to read at thumbnail size
MOUTH_M = (0.09, 2.0, 0.4)
LIPS_M = (0.135, 2.0, 0.4)     # a small lip motion takes more of the skin round the mouth along, so it reads
JAW_M = (0.16, 2.0, 1.2)       # the chin and the sac go with the lower lip
HEAD_M = (0.3, 2.0, 4.0)       # everything above the neck moves as one
BODY_M = (0.45, 2.0, 3.0)      # the chest follows, the base stays

L = "Left"
R = "Right"

SPECS: list[Spec] = [
    # eyes: lids on the rim ring, S = 4 turns about the eye centre (they slide over the ball)
    Spec("eyeBlinkLeft", "eye_l", blink(), "twist", None, EYE_M, (0.0, 1.0), "eyeBlinkRight", "lid", 1000, 0.06),
    Spec("eyeSquintLeft", "eye_l", lids(0.44, 1.0, -10.0), "twist", None, EYE_M, (0.0, 1.0), "eyeSquintRight", "lid", 500,
         0.08),
    # wide: the lids open further (the matte lid's highlight no longer helps it read), on a band thin enough
    # that the skin on the middle plane, 0.07 from the inner corner, stays put (at 0.04 it moved by 2e-5)
    Spec("eyeWideLeft", "eye_l", lids(-2.0, -1.5), "twist", None, (0.035, 2.0, 0.3), (0.0, 1.0), "eyeWideRight", "lid",
         500, 0.08),
    # gaze: the eyeball ring turns; ARKit's In is toward the nose (-x for the left eye)
    Spec("eyeLookInLeft", "gaze_h_l", look(-24.0, 0.0), "twist", "linked", BALL_M, (0.0, 1.0), "eyeLookInRight", None, 200),
    Spec("eyeLookOutLeft", "gaze_h_l", look(24.0, 0.0), "twist", "linked", BALL_M, (0.0, 1.0), "eyeLookOutRight", None, 200),
    Spec("eyeLookUpLeft", "gaze_v_l", look(0.0, 18.0), "twist", "linked", BALL_M, (0.0, 1.0), "eyeLookUpRight", None, 200),
    Spec("eyeLookDownLeft", "gaze_v_l", look(0.0, -20.0), "twist", "linked", BALL_M, (0.0, 1.0), "eyeLookDownRight", None,
         200),
    # brows (brow_l: inner end, middle, outer end; brows: right outer end, forehead, left outer end)
    # browDown folds the brow forward over the lid (z twice its share of the drop): pushed straight down,
    # the upper lid's skin went into the eyeball and the lid check stopped it short of reading
    Spec("browDownLeft", "brow_l", main_moves((-0.12, -0.14, 0.2), (-0.07, -0.12, 0.2), (-0.02, -0.06, 0.12)),
         "lift", None, (0.11, 8.0, 0.4), (0.0, 1.2), "browDownRight", "lid", 800),
    Spec("browOuterUpLeft", "brow_l", main_moves((0.0, 0.03, 0.0), (0.02, 0.14, 0.015), (0.05, 0.25, 0.025)),
         "pull", None, (0.085, 2.0, 0.4), (0.0, 1.3), "browOuterUpRight", "lid"),
    # an arch over the eye, most in the middle, the ends a little; its material (inner 2: the skin near the
    # ridge goes all the way) takes the upper lid along, so the eye opens under it. Lifted 0.155 (the head's
    # top rose 0.14, 0.9 of the eyeball's radius) it stood up as a horn, cut off at the top of its tile
    Spec("brow_raise_l", "brow_l", main_moves((0.0, 0.04, 0.01), (0.0, 0.085, 0.035), (0.0, 0.04, 0.01)), "lift", None,
         (0.1, 2.0, 2.0), (-0.5, 1.5), "brow_raise_r", "lid"),
    Spec("browInnerUp", "brows", sym3(Z, (0.0, 0.068, 0.015)), "mirror", "mirrored", BROW_M, (0.0, 1.3), None, "lid"),
    Spec("brow_knit", "brows", sym3(Z, (0.0, -0.09, 0.0375)), "mirror", "mirrored", BROW_M, (0.0, 1.2), None, "lid"),
    # cheeks and nose (muzzle: right end, middle, left end)
    Spec("cheekSquintLeft", "cheek_l", uniform(_vec(0.0, 0.1, 0.08)), "lift", "linked", (0.18, 2.0, 0.4), (0.0, 1.2),
         "cheekSquintRight", "lid"),
    Spec("cheek_puff_l", "cheek_l", puff(_vec(0.14, 0.0, 0.12)), "lift", None, (0.12, 2.0, 0.6), (0.0, 1.5),
         "cheek_puff_r", "lid"),
    Spec("cheekPuff", "muzzle", sym3((0.04, 0.0, 0.025), (0.0, 0.0, 0.02)), "mirror", "mirrored", (0.1, 2.0, 0.6),
         (0.0, 1.5)),
    Spec("cheek_suck", "muzzle", sym3((-0.12, 0.0, -0.04), Z), "mirror", "mirrored", (0.135, 2.0, 0.6), (0.0, 1.2)),
    # the nostrils sit on the snout (body.NOSTRIL_AIM), clear of the eye and 0.08 off the middle: a material
    # wide enough to read stays on its side
    # the sneer raises the skin beside the nose (the ring's outer side most, on a material wide enough to
    # take the cheek's skin along): lifted 0.15 whole on a narrow one, the nostril stood up like a trunk
    Spec("noseSneerLeft", "nose_l", sneer(_vec(0.05, 0.125, -0.03)), "lift", None, (0.13, 2.0, 0.35), (0.0, 1.2),
         "noseSneerRight", "lid"),
    # the flare widens the opening: the ring on the dark dimple's edge moves out (least on the side toward
    # the middle) and a little off the snout, so the dark inside stretches and the rim rises softly round
    # it; the ring pushed 0.17 out (3.6 times its radius) raised a box-like block on the snout
    Spec("nostril_flare_l", "nose_l", flare(0.075, 0.035, 0.45), "bulge", None, (0.17, 2.0, 0.6), (0.0, 1.3),
         "nostril_flare_r", "lid", 260),
    # jaw and mouth on the mouth ring (upper middle, left corner, lower middle, right corner); the jaw's
    # material carries the chin and the sac with the lower lip
    Spec("jawOpen", "mouth", jaw(17.0), "pull", None, JAW_M, (-0.1, 1.25), None, "lip", 260),
    Spec("jawForward", "mouth", sym4(Z, (0.0, 0.0, 0.018), (0.0, -0.006, 0.0675)), "mirror", "mirrored", JAW_M,
         (0.0, 1.0), None, "lip"),
    Spec("jawLeft", "mouth", main_moves(Z, (0.036, 0.0, -0.008), (0.1, 0.0, 0.0), (0.036, 0.0, 0.008)), "pull", None,
         JAW_M, (0.0, 1.0), "jawRight", "lip", 260),
    Spec("mouthClose", "mouth", sym4((0.0, -0.018, 0.012), Z, (0.0, 0.024, 0.012)), "mirror", "mirrored", LIPS_M,
         (0.0, 1.0), None, "lip", 260),
    Spec("mouthFunnel", "mouth", sym4((0.0, 0.025, 0.04), (-0.1, 0.0, 0.015), (0.0, -0.03, 0.04)), "mirror",
         "mirrored", MOUTH_M, (0.0, 1.2), None, "lip", 260),
    Spec("mouthPucker", "mouth", sym4((0.0, 0.0, 0.05), (-0.15, 0.005, 0.02), (0.0, 0.0, 0.05)), "mirror", "mirrored",
         MOUTH_M, (-0.3, 1.2), None, "lip", 260),
    Spec("mouthLeft", "mouth", uniform(_vec(0.045, 0.0, -0.005)), "lift", "linked", MOUTH_M, (0.0, 1.0), "mouthRight",
         "lip"),
    Spec("mouthSmileLeft", "mouth", main_moves((0.008, 0.016, 0.0), (0.03, 0.14, -0.06), (0.008, 0.008, 0.0), Z),
         "pull", None, MOUTH_M, (-0.25, 1.3), "mouthSmileRight", "lip"),
    Spec("mouthFrownLeft", "mouth", main_moves(Z, (-0.02, -0.12, 0.02), (0.0, -0.016, 0.0), Z), "pull", None, MOUTH_M,
         (0.0, 1.2), "mouthFrownRight", "lip"),
    Spec("mouthDimpleLeft", "mouth", main_moves(Z, (0.02, 0.04, -0.18), Z, Z), "pull", None, (0.225, 2.0, 0.4),
         (0.0, 1.2), "mouthDimpleRight", "lip"),
    Spec("mouthStretchLeft", "mouth", main_moves((0.012, 0.0, 0.0), (0.09, -0.05, -0.02), (0.012, -0.012, 0.0), Z),
         "pull", None, LIPS_M, (0.0, 1.2), "mouthStretchRight", "lip"),
    Spec("mouthPressLeft", "mouth", main_moves((0.0, -0.012, 0.0), (-0.048, 0.0, -0.048), (0.0, 0.016, 0.0), Z),
         "pull", None, (0.18, 2.0, 0.4), (0.0, 1.0), "mouthPressRight", "lip"),
    Spec("mouthLowerDownLeft", "mouth", main_moves(Z, (0.0, -0.012, 0.0), (0.008, -0.032, 0.004), Z), "pull", None,
         MOUTH_M, (0.0, 1.2), "mouthLowerDownRight", "lip"),
    Spec("mouthUpperUpLeft", "mouth", main_moves((0.016, 0.056, 0.008), (0.0, 0.024, 0.0), Z, Z), "pull", None, MOUTH_M,
         (0.0, 1.2), "mouthUpperUpRight", "lip"),
    Spec("mouthRollLower", "mouth", sym4(Z, Z, (0.0, 0.018, -0.09)), "mirror", "mirrored", LIPS_M, (0.0, 1.0), None,
         "lip"),
    Spec("mouthRollUpper", "mouth", sym4((0.0, -0.015, -0.09), Z, Z), "mirror", "mirrored", (0.225, 2.0, 0.4),
         (0.0, 1.0), None, "lip"),
    Spec("mouthShrugLower", "mouth", sym4(Z, Z, (0.0, 0.036, 0.066)), "mirror", "mirrored", LIPS_M, (0.0, 1.0), None,
         "lip"),
    Spec("mouthShrugUpper", "mouth", sym4((0.0, 0.055, 0.045), Z, Z), "mirror", "mirrored", LIPS_M, (0.0, 1.0), None,
         "lip"),
    Spec("mouth_grin", "mouth", sym4((0.0, 0.01, 0.0), (0.04, 0.08, -0.035), (0.0, -0.015, 0.0)), "mirror", "mirrored",
         MOUTH_M, (0.0, 1.3), None, "lip", 220),
    # the throat sac
    Spec("croak", "throat", uniform(_vec(0.0, -0.03, 0.085)), "lift", "linked", (0.13, 2.0, 1.2), (0.0, 1.5)),
    Spec("throat_pulse", "throat", radial_main(0.03, along=_vec(0.0, -0.01, 0.03)), "mirror", "mirrored", (0.1, 2.0, 1.0),
         (0.0, 1.5)),
    Spec("gulp", "throat", uniform(_vec(0.0, 0.025, -0.04)), "lift", "linked", (0.12, 2.0, 1.0), (0.0, 1.2)),
    # gestures: the head ring carries everything above the neck
    Spec("head_turn_l", "head", head_turn(UP, HEAD_C, 16.0), "twist", "linked", HEAD_M, (-1.0, 1.0), "head_turn_r",
         None, 200),
    Spec("head_nod", "head", head_turn(OUT, NECK, 11.0, straight=True), "mirror", "mirrored", HEAD_M, (-0.5, 1.0), None,
         None, 200),
    Spec("head_up", "head", head_turn(OUT, NECK, -9.0, straight=True), "mirror", "mirrored", HEAD_M, (0.0, 1.0), None,
         None, 200),
    Spec("head_tilt_l", "head", head_turn(FWD, NECK, -10.0, straight=True), "free", None, HEAD_M, (-1.0, 1.0),
         "head_tilt_r", None, 200),
    Spec("body_lean_l", "head", uniform(_vec(0.08, -0.01, 0.0)), "lift", "linked", BODY_M, (-1.0, 1.0), "body_lean_r"),
    Spec("body_lean_forward", "head", uniform(_vec(0.0, -0.025, 0.07)), "lift", "linked", BODY_M, (-0.5, 1.0)),
    Spec("body_lean_back", "head", uniform(_vec(0.0, 0.0, -0.06)), "lift", "linked", BODY_M, (0.0, 1.0)),
    Spec("bounce", "head", uniform(_vec(0.0, 0.06, 0.0)), "lift", "linked", BODY_M, (-0.5, 1.5)),
    Spec("squash", "head", uniform(_vec(0.0, -0.05, 0.005)), "lift", "linked", BODY_M, (0.0, 1.2)),
    Spec("shrug_l", "shoulder_l", uniform(_vec(0.0, 0.17, 0.0)), "lift", "linked", (0.17, 2.0, 1.5), (0.0, 1.2), "shrug_r"),
]


def mirror_name(name: str) -> str | None:
    for spec in SPECS:
        if spec.name == name:
            return spec.mirror
    return None


def all_motion_names() -> list[str]:
    out = []
    for spec in SPECS:
        out.append(spec.name)
        if spec.mirror:
            out.append(spec.mirror)
    return out


# ----------------------------------------------------------------------------- arms and hands
# The gestures grow on the arm's own lines (arm_l: shoulder to the middle finger's pad; hand_l:
# across the hand, front finger to thumb). The animator imagines each as a pose of a two-joint arm:
# the upper arm turns about the shoulder, the forearm and hand about the elbow, the hand about the
# wrist, each part of the line by its share (it eases over a joint, as skin does), on arcs (every
# sample is the pose turned that far). The line's start, just below the shoulder's skin, stays.


def _joint_share(ctx, joint, width: float) -> np.ndarray:
    """Each line vertex's share of a turn at `joint` (0 before it along the line, 1 after it, easing
    over `width` mesh units of arc either side of the vertex nearest to it)."""
    arc = ctx.s * float(ctx.extra.get("length", 1.0))
    k = int(np.argmin(np.linalg.norm(ctx.P - np.asarray(joint), axis=1)))
    return ss(arc[k] - width, arc[k] + width, arc)


def arm_pose(shoulder=None, elbow=None, wrist=None, lift=None):
    """The arm line posed: `shoulder`, `elbow`, `wrist` are rotation vectors (axis × radians) of the
    upper arm about the shoulder joint, the forearm about the elbow, the hand about the wrist; each
    line vertex turns by its share of the joints it lies beyond; `lift` (3,) shifts the hand (its
    share of the wrist) as well. Paths are arcs: sample j/S is the pose with every angle j/S."""
    a = B.ARM
    S_, E_, W_ = (np.asarray(x, np.float64) for x in (a.shoulder, a.elbow, a.wrist))
    zero = np.zeros(3)
    rs, re, rw = (zero if r is None else np.asarray(r, np.float64) for r in (shoulder, elbow, wrist))

    def f(ctx):
        from evolution.genome import rotate

        ctx.extra["length"] = float(ctx.geometry.line.length)
        we = _joint_share(ctx, E_, 0.05)[:, None]
        ww = _joint_share(ctx, W_, 0.04)[:, None]
        out = np.empty((len(ctx.P), ctx.S, 3))
        for j in range(1, ctx.S + 1):
            t = j / ctx.S
            p = ctx.P.copy()
            p = W_ + rotate(ww * t * rw, p - W_) if rw.any() else p  # innermost joint first, at rest
            p = E_ + rotate(we * t * re, p - E_)
            if lift is not None:
                p = p + ww * t * np.asarray(lift, np.float64)
            p = S_ + rotate(np.broadcast_to(t * rs, p.shape), p - S_)
            out[:, j - 1] = p - ctx.P
        return out

    return f


def _turn_to(src, dst, share: float = 1.0) -> np.ndarray:
    """The rotation vector that turns direction `src` onto `dst` (times `share`)."""
    src, dst = B._unit(src), B._unit(dst)
    ax = np.cross(src, dst)
    ang = np.arctan2(np.linalg.norm(ax), float(src @ dst))
    return B._unit(ax) * ang * share


def hand_roll(deg: float, lift=None):
    """The hand line turns about the hand's axis through the wrist by `deg` (-: the back of the left
    hand, facing forward at rest, turns down, the palm up), plus a shift `lift` of the hand."""
    a = B.ARM
    E_, W_ = np.asarray(a.elbow, np.float64), np.asarray(a.wrist, np.float64)

    def f(ctx):
        from evolution.genome import rotate

        c, along, normal, side = B.hand_frame()
        axis = along
        out = np.empty((len(ctx.P), ctx.S, 3))
        for j in range(1, ctx.S + 1):
            t = j / ctx.S
            p = W_ + rotate(np.broadcast_to(axis * np.radians(deg) * t, ctx.P.shape), ctx.P - W_)
            if lift is not None:
                p = p + t * np.asarray(lift, np.float64)
            out[:, j - 1] = p - ctx.P
        return out

    return f


def _arm_dirs():
    a = B.ARM
    S_, E_, W_ = (np.asarray(x, np.float64) for x in (a.shoulder, a.elbow, a.wrist))
    return B._unit(E_ - S_), B._unit(W_ - E_)


_UPPER, _FORE = _arm_dirs()
ARM_M = (0.22, 2.0, 3.0)      # the whole arm's cross-section follows its line, the start stays
HAND_M = (0.2, 2.0, 2.0)      # the hand follows its line, the forearm eases behind

SPECS += [
    # wave: the upper arm out to the side, the forearm up, the hand beside the cheek
    Spec("arm_wave_l", "arm_l", arm_pose(shoulder=_vec(0.0, 0.0, 0.3), elbow=_turn_to(_FORE, _vec(0.1, 1.0, 0.25))),
         "twist", None, ARM_M, (0.0, 1.0), "arm_wave_r", None, 400),
    # point (at the weather map on the frog's left): the forearm swings out to the side and a little up,
    # the upper arm stays at the body (turned at the shoulder, the arm's root left the body: a gap)
    Spec("arm_point_l", "arm_l", arm_pose(elbow=_turn_to(_FORE, _vec(0.95, 0.3, 0.1))),
         "twist", None, ARM_M, (0.0, 1.0), "arm_point_r", None, 400),
    # open palm: the forearm swings out and up a little, the hand rolls palm up
    Spec("palm_open_l", "hand_l", hand_roll(-100.0, lift=_vec(0.16, 0.14, 0.06)), "pull", None, HAND_M, (0.0, 1.0),
         "palm_open_r", None, 200),
    # shrug with the hands: elbows in, the forearms swing out and up, palms up
    Spec("hand_shrug_l", "arm_l", arm_pose(elbow=_turn_to(_FORE, _vec(0.55, 0.45, 0.7))), "twist", None, ARM_M,
         (0.0, 1.0), "hand_shrug_r", None, 400),
    # thumbs up: the fingers curl under, the thumb stands up, the hand rises
    Spec("thumbs_up_l", "hand_l", main_moves((0.0, 0.05, -0.05), (0.0, 0.14, 0.02), (0.01, 0.26, 0.03)), "pull", None,
         HAND_M, (0.0, 1.0), "thumbs_up_r", None, 200),
]
