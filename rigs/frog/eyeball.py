"""The Frog's eyeball: a sphere meshed in rings round the gaze, one ring on the pupil's edge.

The pupil is painted per vertex (`body._paint`: black within `EyeDesign.pupil_deg` of the gaze, blended
to white over `pupil_soft` degrees either side). On a geodesic sphere (2,562 vertices) that edge crossed
the triangles anyhow, and a 512 px close-up showed it faceted, a polygon of ~4° steps. Here the vertices
lie on circles of constant angle from the gaze: three of them at the edge of the blend (pupil_deg -
pupil_soft, pupil_deg, pupil_deg + pupil_soft), 80-odd vertices each, so the edge is drawn along rings,
round at any size a close-up has; inside the pupil rings every 2.5°, outside them rings ever further
apart toward the back, which the socket hides.

The back hemisphere is the front's antipodal image (every vertex v has -v, the equator's ring its own):
the vertices' mean is the centre to float rounding, which the look checks, the rim frame and the tests
find the eyeball by.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ring_layout", "ring_sphere"]

INNER_STEP = 2.5   # degrees between the rings inside the pupil
EDGE_SPACING = 1.9  # degrees between the vertices of the edge rings (a ~95-gon at 25°)
LAST_STEP = 5.0    # the widest ring spacing, toward the equator


def ring_layout(pupil_deg: float, soft: float) -> tuple[list[float], list[int]]:
    """(polar angles in degrees of the front hemisphere's rings, the last 90; vertices on each)."""
    rings = [INNER_STEP * k for k in range(1, int((pupil_deg - soft) / INNER_STEP - 1e-9) + 1)]
    edge = [pupil_deg - soft, pupil_deg, pupil_deg + soft]
    outer = []
    t, step = edge[-1], 2.0
    while t + step < 90.0 - 0.5 * step:
        t += step
        outer.append(t)
        step = min(step + 0.5, LAST_STEP)
    rings = rings + edge + outer + [90.0]
    counts = []
    for k, th in enumerate(rings):
        if th in edge:
            spacing = EDGE_SPACING
        else:
            before = th - (rings[k - 1] if k else 0.0)
            after = rings[k + 1] - th if k + 1 < len(rings) else before
            spacing = max(INNER_STEP, 1.15 * min(before, after))
        counts.append(max(6, int(round(2.0 * np.pi * np.sin(np.radians(th)) / np.radians(spacing)))))
    counts[-1] += counts[-1] % 2  # the equator's ring is its own antipodal image
    return rings, counts


def _zip(a: np.ndarray, pa: np.ndarray, b: np.ndarray, pb: np.ndarray) -> list[tuple[int, int, int]]:
    """Triangles between two rings (ids a, b with azimuths pa, pb in [0, 2pi)), each ring walked once from
    its smallest azimuth, always advancing the one whose next vertex comes first."""
    ia, ib = int(np.argmin(pa)), int(np.argmin(pb))
    na, nb = len(a), len(b)

    def ahead(p, start, m, n):  # the azimuth of the m-th vertex from `start`, unwrapped
        return p[start] + (p[(start + m) % n] - p[start]) % (2.0 * np.pi) + (2.0 * np.pi if m >= n else 0.0)

    out = []
    i = j = 0
    while i < na or j < nb:
        next_a = ahead(pa, ia, i + 1, na) if i < na else np.inf
        next_b = ahead(pb, ib, j + 1, nb) if j < nb else np.inf
        ca, cb = a[(ia + i) % na], b[(ib + j) % nb]
        if next_a <= next_b:
            out.append((ca, cb, a[(ia + i + 1) % na]))
            i += 1
        else:
            out.append((ca, cb, b[(ib + j + 1) % nb]))
            j += 1
    return out


def ring_sphere(rings: list[float], counts: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """A unit sphere (vertices (n, 3) float64, faces (m, 3) int64, outward) in a local frame whose pole, +z,
    is the gaze: a vertex at the pole, the front rings at `rings` degrees from it (the last the equator),
    staggered by half a step every other ring, and their antipodal images behind."""
    verts = [np.array([[0.0, 0.0, 1.0]])]
    ids = [np.array([0])]
    az = [np.zeros(1)]
    n = 1
    for k, (th, count) in enumerate(zip(rings, counts)):
        t = np.radians(th)
        phi = 2.0 * np.pi * (np.arange(count) + 0.5 * (k % 2)) / count
        p = np.stack([np.sin(t) * np.cos(phi), np.sin(t) * np.sin(phi), np.full(count, np.cos(t))], axis=1)
        if th == 90.0:
            p[:, 2] = 0.0
            p[count // 2:] = -p[: count // 2]  # exactly antipodal
        verts.append(p)
        ids.append(np.arange(n, n + count))
        az.append(np.arctan2(p[:, 1], p[:, 0]) % (2.0 * np.pi))
        n += count
    first = ids[1]
    faces = [(0, int(first[i]), int(first[(i + 1) % len(first)])) for i in range(len(first))]
    for k in range(1, len(ids) - 1):
        faces += _zip(ids[k], az[k], ids[k + 1], az[k + 1])
    v = np.concatenate(verts)
    f = np.array(faces, np.int64)
    normal = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    if np.einsum("ij,ij->i", normal, v[f].mean(axis=1)).mean() < 0:
        f = f[:, ::-1]
    equator = ids[-1]
    off = np.ones(n, bool)
    off[equator] = False
    back = np.full(n, -1, np.int64)
    back[off] = n + np.arange(int(off.sum()))
    half = len(equator) // 2
    back[equator] = equator[(np.arange(len(equator)) + half) % len(equator)]
    # the antipodal map turns a triangle inside out: reverse the winding to keep it facing out
    return np.concatenate([v, -v[off]]), np.concatenate([f, back[f][:, ::-1]])
