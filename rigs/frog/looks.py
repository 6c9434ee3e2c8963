"""Look checks of lid and lip motions: the lids stay outside the eyeball, the lips do not cross.

Everything is found on the mesh itself, so the checks hold for any build of the Frog:

- eyeballs: the mesh's connected components other than the largest (the head) that are
  spheres (centre = the mean of its vertices, radius = their mean distance from it; the
  arms are pieces of their own too, not round);
- lips: the vertices of the head within `MOUTH_REACH` of the mouth ring, split into upper
  and lower by which lip crest they are nearer to along the surface (edge paths), leaving
  out a band of `SPLIT_MARGIN` round the split (the bottom of the groove, and the skin at
  the corners where the lips meet and fold when the mouth purses).

`lid_clear(motion, eye)` samples the motion's path (weights j/n, j = 1..n) and returns the
smallest distance of a moved head edge from the eyeball's centre minus its radius: negative
means the lid cut into the ball. `lips_cross(motion)` returns the first weight at which a
triangle of the upper lip intersects one of the lower lip (None when they never do).
Triangle pairs are tested exactly (each edge of one against the other, Möller–Trumbore),
over candidate pairs whose centroids are within reach of each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

__all__ = ["Looks", "looks_check", "segments_hit_triangles", "triangles_intersect"]

MOUTH_REACH = 0.13
SPLIT_MARGIN = 0.03  # mesh units along the surface
LID_MARGIN = 0.001
WEIGHTS = 8


@dataclass
class Eye:
    center: np.ndarray
    radius: float
    vertices: np.ndarray  # (b,) ids of its sphere


class Looks:
    """The Frog's eyeballs and lips, found on `mesh` with the help of its `mouth` line (ActiveLine)."""

    def __init__(self, mesh, mouth_line=None):
        from evolution.lines import edge_graph

        self.mesh = mesh
        v = mesh.vertices.astype(np.float64)
        self.rest = v
        graph = edge_graph(mesh)
        n, labels = connected_components(graph, directed=False)
        sizes = np.bincount(labels)
        head = int(np.argmax(sizes))
        self.head = labels == head
        self.eyes: list[Eye] = []
        for lab in range(n):
            if lab == head:
                continue
            ids = np.flatnonzero(labels == lab)
            c = v[ids].mean(axis=0)
            r = np.linalg.norm(v[ids] - c, axis=1)
            if r.std() > 1e-3 * r.mean():
                continue  # not a sphere: an arm
            self.eyes.append(Eye(c, float(r.mean()), ids))
        self.eyes.sort(key=lambda e: -e.center[0])  # the frog's left (+x) first
        self.upper_faces = self.lower_faces = None
        if mouth_line is not None:
            self._lips(graph, mouth_line)

    def eye_for(self, line_name: str) -> Eye:
        return self.eyes[1] if line_name.endswith("_r") else self.eyes[0]

    def _lips(self, graph, line) -> None:
        v = self.rest
        s = line.arc / line.length
        ids = line.vertices
        upper = ids[(s < 0.25) | (s > 0.75)]
        lower = ids[(s > 0.25) & (s < 0.75)]
        near = cKDTree(v[ids]).query(v, distance_upper_bound=MOUTH_REACH)[0] < MOUTH_REACH
        near &= self.head
        du = dijkstra(graph, directed=False, indices=upper, min_only=True, limit=3 * MOUTH_REACH)
        dl = dijkstra(graph, directed=False, indices=lower, min_only=True, limit=3 * MOUTH_REACH)
        # the groove bottom and the skin round the corners (where the lips meet) belong to neither
        up = near & (du < dl - SPLIT_MARGIN)
        lo = near & (dl < du - SPLIT_MARGIN)
        f = self.mesh.faces
        self.upper_faces = f[up[f].all(axis=1)]
        self.lower_faces = f[lo[f].all(axis=1)]
        self.lip_vertices = np.flatnonzero(up | lo)

    # ------------------------------------------------------------------ checks
    def positions(self, motion, w: float) -> np.ndarray:
        pos = self.rest.copy()
        pos[motion.indices] += motion.evaluate(w)
        return pos

    def lid_clear(self, motion, eye: Eye, n: int = WEIGHTS) -> float:
        """min over weights j/n of the distance from the eyeball's centre, less its radius (mesh units),
        of the head's edges that the motion moves: a stretched lid triangle can cut the ball between
        vertices that stay clear of it."""
        moved = np.zeros(len(self.rest), bool)
        moved[motion.indices[self.head[motion.indices]]] = True
        if not moved.any():
            return np.inf
        if getattr(self, "_edges", None) is None:
            self._edges = self.mesh.edges
        e = self._edges[moved[self._edges[:, 0]] | moved[self._edges[:, 1]]]
        e = e[self.head[e[:, 0]] & self.head[e[:, 1]]]
        best = np.inf
        for j in range(1, n + 1):
            pos = self.rest.copy()
            pos[motion.indices] += motion.evaluate(j / n)
            a, b = pos[e[:, 0]], pos[e[:, 1]]
            d = b - a
            t = np.clip(np.einsum("ij,ij->i", eye.center - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-30),
                        0.0, 1.0)
            best = min(best, float(np.linalg.norm(a + t[:, None] * d - eye.center, axis=1).min() - eye.radius))
        return best

    def lips_cross(self, motion, n: int = WEIGHTS) -> float | None:
        """The first weight j/n at which the upper and lower lips intersect, or None."""
        for j in range(0, n + 1):
            w = j / n
            pos = self.positions(motion, w) if j else self.rest
            if triangles_intersect(pos, self.upper_faces, self.lower_faces):
                return w
        return None


def segments_hit_triangles(p0: np.ndarray, p1: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray,
                           eps: float = 1e-12) -> np.ndarray:
    """(k,) bool: segment p0→p1 crosses triangle (a, b, c), row by row (all (k, 3) float64)."""
    d = p1 - p0
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(det) > eps
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = p0 - a
    u = inv * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    w = inv * np.einsum("ij,ij->i", d, q)
    t = inv * np.einsum("ij,ij->i", e2, q)
    return ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t >= 0) & (t <= 1)


def triangles_intersect(pos: np.ndarray, fa: np.ndarray, fb: np.ndarray) -> bool:
    """Whether any triangle of `fa` intersects any of `fb` (faces (k, 3) into positions (V, 3))."""
    if fa is None or len(fa) == 0 or len(fb) == 0:
        return False
    ta, tb = pos[fa], pos[fb]
    ca, cb = ta.mean(axis=1), tb.mean(axis=1)
    ra = np.linalg.norm(ta - ca[:, None], axis=2).max()
    rb = np.linalg.norm(tb - cb[:, None], axis=2).max()
    pairs = cKDTree(ca).query_ball_tree(cKDTree(cb), r=ra + rb)
    ia = np.repeat(np.arange(len(fa)), [len(p) for p in pairs])
    if ia.size == 0:
        return False
    ib = np.concatenate([np.asarray(p, np.int64) for p in pairs if p])
    A, Bt = ta[ia], tb[ib]
    for k in range(3):
        if segments_hit_triangles(A[:, k], A[:, (k + 1) % 3], Bt[:, 0], Bt[:, 1], Bt[:, 2]).any():
            return True
        if segments_hit_triangles(Bt[:, k], Bt[:, (k + 1) % 3], A[:, 0], A[:, 1], A[:, 2]).any():
            return True
    return False


def looks_check(rig):
    """check(kind, motion, line_name) -> bool for the studio: "lid" (clear of the ball by LID_MARGIN)
    or "lip" (never crossing)."""
    from evolution.lines import line_from_rig

    looks = Looks(rig.mesh, line_from_rig(rig, "mouth"))

    def check(kind: str, motion, line_name: str) -> bool:
        if kind == "lid":
            return looks.lid_clear(motion, looks.eye_for(line_name)) >= LID_MARGIN
        if kind == "lip":
            return looks.lips_cross(motion, n=4) is None
        raise ValueError(f"unknown look check {kind!r} (expected 'lid' or 'lip')")

    return check
