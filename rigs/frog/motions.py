"""Provisional linear Basic Motions of the Frog (S = 1), built analytically.

Each motion is a displacement field on the rest mesh, non-zero only inside a smooth
compact region around landmarks of the body model (Wendland falloff: exactly zero
outside its radius), so supports are sparse. Evolved motions replace these later.

Left/right pairs are modelled once on the frog's left (x > 0) and mirrored.
"""

from __future__ import annotations

import numpy as np

from runtime.motion import BasicMotion, motion_from_targets

from .body import EYE, FrogBody, SAC, CHEEK, _unit, smoothstep

__all__ = ["build_motions", "MOTION_SPECS"]

TOLERANCE = 1e-6


def wendland(d: np.ndarray, radius: float) -> np.ndarray:
    """C2 compact falloff: 1 at 0, exactly 0 from `radius` on."""
    q = np.clip(np.asarray(d, np.float64) / radius, 0.0, 1.0)
    return (1.0 - q) ** 4 * (4.0 * q + 1.0)


def rotate(p: np.ndarray, center: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotate points p (n,3) about the line (center, unit axis) by per-point angles (radians)."""
    a = _unit(axis)
    q = p - center
    c = np.cos(angle)[:, None]
    s = np.sin(angle)[:, None]
    return center + q * c + np.cross(a, q) * s + a * (q @ a)[:, None] * (1.0 - c)


class _Side:
    """The body seen from one side: coordinates mirrored so the side in question is x > 0."""

    def __init__(self, body: FrogBody, sign: float):
        self.sign = sign
        flip = np.array([sign, 1.0, 1.0])
        self.flip = flip
        self.v = body.vertices.astype(np.float64) * flip
        self.n = body.parts["normals"] * flip
        self.parts = body.parts
        self.model = body.model

    def out(self, displaced: np.ndarray) -> np.ndarray:
        """Back to mesh coordinates."""
        return displaced * self.flip


# ----------------------------------------------------------------------------- eye helpers


def _eye_frame():
    e = EYE
    c = np.asarray(e.center, np.float64)
    g = e.gaze_dir
    lateral = _unit(np.cross(g, [0.0, 1.0, 0.0]))  # rotating about it by +angle lifts the front
    up = _unit(np.cross(lateral, g))
    return c, g, lateral, up


def _elevation(v: np.ndarray) -> np.ndarray:
    """Elevation (degrees) of points around the left eye centre in its vertical gaze plane."""
    c, g, lateral, up = _eye_frame()
    q = v - c
    return np.degrees(np.arctan2(q @ up, q @ g))


def _lid_margin_elevation(edge_deg: float) -> float:
    """Elevation of a pole-angle circle where it crosses the gaze's vertical plane, front side."""
    c, g, lateral, up = _eye_frame()
    best, bestd = 0.0, 1e9
    for psi in np.linspace(-89.0, 89.0, 3561):
        u = np.cos(np.radians(psi)) * g + np.sin(np.radians(psi)) * up
        d = abs(np.degrees(np.arccos(np.clip(u @ EYE.pole, -1, 1))) - edge_deg)
        if d < bestd:
            best, bestd = psi, d
    return float(best)


def _ball_weight(v: np.ndarray) -> np.ndarray:
    """~1 on the exposed (white) eyeball of the left eye, 0 elsewhere."""
    e = EYE
    q = v - np.asarray(e.center)
    r = np.linalg.norm(q, axis=1)
    ang = np.degrees(np.arccos(np.clip((q / np.maximum(r, 1e-12)[:, None]) @ e.pole, -1, 1)))
    return (smoothstep(e.radius + 0.011, e.radius + 0.004, r)
            * smoothstep(e.lid_edge_deg - 3.0, e.lid_edge_deg + 1.0, ang)
            * smoothstep(e.low_edge_deg + 6.0, e.low_edge_deg, ang)), r, ang


# ----------------------------------------------------------------------------- motions


def blink(side: _Side) -> np.ndarray:
    """Upper lid closes over the eyeball: lid skin rotates down about the eye's lateral axis,
    the exposed eyeball it passes over is tucked in under it."""
    e = EYE
    v = side.v
    c, g, lateral, up = _eye_frame()
    ball, r, ang = _ball_weight(v)
    psi = _elevation(v)
    psi_m = _lid_margin_elevation(e.lid_edge_deg)
    psi_c = _lid_margin_elevation(e.low_edge_deg) + 2.0
    alpha = psi_m - psi_c + 7.0
    near_eye = smoothstep(e.lid_radius + 0.05, e.lid_radius + 0.012, r) * (v[:, 0] > 0.02)
    lid = (1.0 - smoothstep(0.2, 0.6, ball)) * near_eye * (ang < e.lid_edge_deg + 10.0)
    # lid: full turn near the margin, fading toward the back of the lid
    turn = lid * smoothstep(psi_m + 50.0, psi_m + 6.0, psi)
    angle = -np.radians(alpha) * turn
    # exposed eyeball above the closing line: compressed into a thin band just above it, tucked in
    above = np.clip(psi - psi_c, 0.0, None)
    wball = ball * (psi > psi_c)
    angle = angle - np.radians(0.93 * above) * wball * (1 - lid)
    out = rotate(v, c, lateral, angle)
    shrink = 1.0 - 0.1 * wball * smoothstep(0.0, 10.0, above)
    out = c + (out - c) * shrink[:, None]
    return out


def look(side: _Side, yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """Both eyeballs turn (pupils move); the white near the lids stays put."""
    e = EYE
    v = side.v
    c, g, lateral, up = _eye_frame()
    ball, r, ang = _ball_weight(v)
    q = v - c
    ang_g = np.degrees(np.arccos(np.clip((q / np.maximum(r, 1e-12)[:, None]) @ g, -1, 1)))
    w = (ball * (v[:, 0] > 0.02)
         * smoothstep(e.lid_edge_deg + 2.0, e.lid_edge_deg + 12.0, ang)
         * smoothstep(e.low_edge_deg - 1.0, e.low_edge_deg - 10.0, ang)
         * smoothstep(75.0, 45.0, ang_g))
    out = rotate(v, c, np.array([0.0, 1.0, 0.0]), np.radians(yaw_deg) * w)
    out = rotate(out, c, lateral, np.radians(pitch_deg) * w)
    return out


def _brow_distance(v: np.ndarray, model) -> tuple[np.ndarray, np.ndarray]:
    """Distance from points (left side) to the left brow ridge, and the brow parameter (0 inner, 1 outer)."""
    d, idx = model._brow_tree.query(v, workers=1)
    return d, idx / (len(model.brow_pts) - 1)


def brow(side: _Side, lift: float, inner_only: bool, pull_in: float = 0.0) -> np.ndarray:
    e = EYE
    v = side.v
    c, g, lateral, up = _eye_frame()
    d, u = _brow_distance(v, side.model)
    ball, r, ang = _ball_weight(v)
    w = wendland(d, 0.13) * (1.0 - ball) * (v[:, 0] > 0.01) * smoothstep(e.lid_radius + 0.09, e.lid_radius, r)
    if inner_only:
        w = w * smoothstep(0.85, 0.1, u)
    out = v.copy()
    out[:, 1] += lift * w
    out[:, 2] += 0.3 * abs(lift) * w
    if pull_in:
        out[:, 0] -= pull_in * w
    return out


def mouth_corner(side: _Side, dy: float, dz: float, dx: float) -> np.ndarray:
    """The left mouth corner moves (smile: up, back; frown: down), dragging lips and cheek."""
    v = side.v
    model = side.model
    corner = model.mouth_pts[-1]
    d = np.linalg.norm(v - corner, axis=1)
    w = wendland(d, 0.3) * (v[:, 0] > -0.05)
    # the lips carry the motion further along the mouth
    depth, vert, t = side.parts["mouth_depth"], side.parts["mouth_vert"], side.parts["mouth_t"]
    along = wendland(np.abs(vert), 0.13) * (depth < 0.12) * smoothstep(0.15, 0.95, t) * (v[:, 0] > 0)
    w = np.maximum(w, along * wendland(d, 0.55))
    out = v.copy()
    out[:, 0] += dx * w
    out[:, 1] += dy * w
    out[:, 2] += dz * w
    return out


def mouth_narrow(side: _Side) -> np.ndarray:
    v = side.v
    model = side.model
    d, idx = model._mouth_tree.query(v, workers=1)
    t = np.abs(model.mouth_t[idx])
    w = wendland(d, 0.12)
    out = v.copy()
    out[:, 0] -= 0.17 * v[:, 0] * w
    out[:, 2] += 0.045 * (1 - t ** 2) * w
    out[:, 1] += 0.01 * w * t
    return out


def jaw_open(side: _Side, angle_deg: float = 17.0) -> np.ndarray:
    """The lower jaw (with the chin and the vocal sac) turns down about a hinge behind the mouth."""
    v = side.v
    model = side.model
    depth, vert = side.parts["mouth_depth"], side.parts["mouth_vert"]
    from .body import GROOVE_RISE

    split = vert - GROOVE_RISE * np.clip(depth, 0.0, 0.12)
    lower = smoothstep(-0.002, -0.016, split)
    hinge = np.array([0.0, model.mouth_pts[-1][1] + 0.01, model.mouth_pts[-1][2] - 0.12])
    body_fade = smoothstep(-0.4, -0.22, v[:, 1]) * smoothstep(hinge[2] - 0.1, hinge[2] + 0.12, v[:, 2])
    w = lower * body_fade
    out = rotate(v, hinge, np.array([1.0, 0.0, 0.0]), np.radians(angle_deg) * w)
    return out


def cheek_puff(side: _Side) -> np.ndarray:
    v = side.v
    cc = np.abs(np.asarray(CHEEK[0]))
    cc = cc + np.array([0.06, 0.0, 0.06])
    m = v.copy()
    m[:, 0] = np.abs(m[:, 0])
    d = np.linalg.norm(m - cc, axis=1)
    depth = side.parts["mouth_depth"]
    w = wendland(d, 0.24) * smoothstep(0.02, -0.01, depth)
    return v + side.n * (0.09 * w)[:, None]


def throat_pulse(side: _Side) -> np.ndarray:
    v = side.v
    sc = np.asarray(SAC[0]) + np.array([0.0, -0.03, 0.1])
    d = np.linalg.norm((v - sc) / np.array([1.0, 1.2, 1.0]), axis=1)
    vert = side.parts["mouth_vert"]
    w = wendland(d, 0.38) * smoothstep(-0.07, -0.13, vert)
    # a balloon: radially out from a point inside the sac, a little along the normal
    c_in = np.asarray(SAC[0]) + np.array([0.0, 0.02, -0.02])
    radial = (v - c_in) / np.maximum(np.linalg.norm(v - c_in, axis=1), 1e-9)[:, None]
    push = 0.6 * radial + 0.4 * side.n
    return v + push * (0.11 * w)[:, None]


# name: (builder, sides, clamp)
MOTION_SPECS = {
    "jaw_open": (lambda s: jaw_open(s), "sym", (-0.1, 1.25)),
    "smile_l": (lambda s: mouth_corner(s, 0.1, -0.04, 0.02), "l", (-0.25, 1.3)),
    "smile_r": (lambda s: mouth_corner(s, 0.1, -0.04, 0.02), "r", (-0.25, 1.3)),
    "frown_l": (lambda s: mouth_corner(s, -0.085, 0.015, -0.01), "l", (0.0, 1.2)),
    "frown_r": (lambda s: mouth_corner(s, -0.085, 0.015, -0.01), "r", (0.0, 1.2)),
    "mouth_narrow": (lambda s: mouth_narrow(s), "sym", (-0.3, 1.2)),
    "brow_raise_l": (lambda s: brow(s, 0.05, False), "l", (-0.5, 1.5)),
    "brow_raise_r": (lambda s: brow(s, 0.05, False), "r", (-0.5, 1.5)),
    "brow_frown": (lambda s: brow(s, -0.055, True, pull_in=0.035), "both", (0.0, 1.3)),
    "blink_l": (lambda s: blink(s), "l", (0.0, 1.0)),
    "blink_r": (lambda s: blink(s), "r", (0.0, 1.0)),
    "look_l": (lambda s: look(s, 24.0 * s.sign, 0.0), "both", (-1.0, 1.0)),
    "look_r": (lambda s: look(s, -24.0 * s.sign, 0.0), "both", (-1.0, 1.0)),
    "look_up": (lambda s: look(s, 0.0, 11.0), "both", (0.0, 1.0)),
    "look_down": (lambda s: look(s, 0.0, -12.0), "both", (0.0, 1.0)),
    "cheek_puff": (lambda s: cheek_puff(s), "sym", (0.0, 1.5)),
    "throat_pulse": (lambda s: throat_pulse(s), "sym", (0.0, 1.5)),
}


def target_positions(body: FrogBody, name: str) -> np.ndarray:
    """(V,3) float64 positions of the motion at weight 1."""
    fn, sides, _ = MOTION_SPECS[name]
    rest = body.vertices.astype(np.float64)
    if sides == "sym":  # the field is already symmetric: one evaluation
        return _Side(body, 1.0).out(fn(_Side(body, 1.0)))
    signs = {"l": (1.0,), "r": (-1.0,), "both": (1.0, -1.0)}[sides]
    disp = np.zeros_like(rest)
    for sign in signs:
        side = _Side(body, sign)
        d = side.out(fn(side)) - rest
        # each side's field acts on its own half (x*sign > 0) only
        mask = (rest[:, 0] * sign) > 0
        disp[mask] = d[mask]
    return rest + disp


def build_motions(body: FrogBody) -> list[BasicMotion]:
    out = []
    for name, (_, sides, clamp) in MOTION_SPECS.items():
        target = target_positions(body, name)
        out.append(
            motion_from_targets(
                name,
                target.astype(np.float32),
                body.vertices,
                TOLERANCE,
                clamp=clamp,
                meta={"provisional": True, "source": "rigs/frog/motions.py", "kind": "analytic"},
            )
        )
    return out
