"""Surface-bound vertices of a library (lashes, tear lines, brows as cards), placed per frame.

Every evolved motion bakes its bound pieces into its samples (`evolution.attach`): at a
motion's samples a surface-bound vertex is exactly where its binding puts it, but the
linear blend between samples shortens and turns its offset (on the multi-piece head the
gap to the bound skin point drifts by 9e-3·d_max at w = 5/8). So a library also carries
the bindings (`SurfaceBound`, ``extras.mimesys.bound``), and the runtime places those
vertices each frame from the blended skin, after the position pass and before normals:

    corner normal  N_c = Σ_f (x_b − x_a) × (x_c − x_a)     over the skin faces f = (a, b, c) round corner c
    n  = unit(β_a N_a + β_b N_b + β_c N_c),   q = β_a x_a + β_b x_b + β_c x_c
    e1 = unit((x_b − x_a) − ((x_b − x_a)·n) n),   e2 = n × e1
    p' = q + o_1 e1 + o_2 e2 + o_3 n

(a, b, c the vertex's skin triangle, β its barycentrics, o its offset's coefficients: the
frame `evolution.attach.SurfaceBinding.frames` uses). A bound vertex's position is its rest
position plus p'(blended skin) − p'(rest skin), both computed by the same arithmetic, so a
vertex whose skin does not move stays exactly where it is, and its distance to q' is |o|
at every weight, not only at the samples.

Rigid pieces (teeth, eyeballs) have the same trouble: the blend of a turn's samples is its chord,
not rigid between them (6e-6·d_max on a 0.2 rad jaw in 4 samples). `RigidPlacer` gives each
piece, each frame, the best rigid motion (Kabsch) of its region on the blended skin.

Which motions hand their bound vertices to the placement: those whose ``meta.pieces.moved``
names the entry (they were baked with a binding of that piece: this one, whose key is the
block's, or an older one, a session's earlier material or another merged file, which the
newest binding replaces, or the piece would move twice). Their baked entries on those
vertices are left out of the blend (`placed_rows`); every other motion's entries (a line
drawn on the piece itself, a foreign glTF) are blended as stored and the placement adds to
them: the pieces follow whatever moves their skin.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["SurfaceBound", "RigidBound", "RigidPlacer", "BOUND_VERSION", "place_numpy", "placed_rows", "kabsch"]

BOUND_VERSION = 1


@dataclass(eq=False)
class RigidBound:
    """The rigid pieces of a library (teeth, eyeballs) and the skin regions they follow.

    vertices : (R,) int64 piece vertex ids, entry after entry
    regions  : (G,) int64 skin vertex ids of each entry's region, entry after entry
    entries  : [(name, first, count, region_first, region_count)]
    """

    vertices: np.ndarray
    regions: np.ndarray
    entries: list = field(default_factory=list)


@dataclass(eq=False)
class SurfaceBound:
    """The surface bindings of a library, concatenated over its surface entries.

    vertices     : (P,) int64 bound vertex ids
    tri_corner   : (P, 3) int64 each vertex's triangle (a, b, c) as rows of `corners`
    bary         : (P, 3) float64 β of the bound point
    local        : (P, 3) float64 the offset's coefficients (e1, e2, n)
    corners      : (C,) int64 vertex ids of the triangles' corners
    corner_start : (C+1,) int64 CSR rows of `corner_faces` per corner
    corner_faces : (Σ, 3) int64 the skin faces round each corner (vertex ids, in face order)
    entries      : [(name, first, count)] the rows of each ``[[attach]]`` entry
    key          : the binding's key (``meta.pieces.attach`` of the motions made with it)
    """

    vertices: np.ndarray
    tri_corner: np.ndarray
    bary: np.ndarray
    local: np.ndarray
    corners: np.ndarray
    corner_start: np.ndarray
    corner_faces: np.ndarray
    entries: list = field(default_factory=list)
    key: str = ""
    rigid: RigidBound | None = None

    @property
    def empty(self) -> bool:
        """Nothing to place: no surface vertices and no rigid pieces."""
        return not self.count and (self.rigid is None or not self.rigid.entries)

    @property
    def count(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def triangles(self) -> np.ndarray:
        """(P, 3) int64 vertex ids of each bound vertex's skin triangle."""
        return self.corners[self.tri_corner]

    def check(self, n_vertices: int, fail) -> None:
        """`fail(message)` (an exception to raise) for ids out of range or inconsistent sizes."""
        p, c = self.count, self.corners.shape[0]
        shapes = [(self.tri_corner.shape, (p, 3)), (self.bary.shape, (p, 3)), (self.local.shape, (p, 3)),
                  (self.corner_start.shape, (c + 1,))]
        if any(a != b for a, b in shapes) or self.corner_faces.ndim != 2 or self.corner_faces.shape[1] != 3:
            raise fail("extras.mimesys.bound: array sizes do not match its counts")
        if p and (self.vertices.max() >= n_vertices or np.unique(self.vertices).size != p):
            raise fail(f"extras.mimesys.bound: bound vertices must be distinct ids below {n_vertices}")
        if p and self.tri_corner.max() >= c:
            raise fail("extras.mimesys.bound: a triangle names a corner the block does not have")
        if c and (self.corners.max() >= n_vertices or self.corner_start[0] != 0
                  or (np.diff(self.corner_start) < 0).any() or self.corner_start[-1] != self.corner_faces.shape[0]):
            raise fail("extras.mimesys.bound: corner rows are not a CSR over its faces")
        if self.corner_faces.size and self.corner_faces.max() >= n_vertices:
            raise fail(f"extras.mimesys.bound: a corner face names a vertex beyond {n_vertices}")
        if not (np.isfinite(self.bary).all() and np.isfinite(self.local).all()):
            raise fail("extras.mimesys.bound: barycentrics and offsets must be finite")
        if np.isin(self.corner_faces, self.vertices).any() or np.isin(self.corners, self.vertices).any():
            raise fail("extras.mimesys.bound: a bound vertex is also one of the skin it is bound to")
        r = self.rigid
        if r is None:
            return
        if any(f < 0 or n < 0 or f + n > r.vertices.size or rf < 0 or rn < 3 or rf + rn > r.regions.size
               for _, f, n, rf, rn in r.entries):
            raise fail("extras.mimesys.bound.rigid: entries beyond its arrays (or a region of fewer than 3 vertices)")
        ids = np.concatenate([r.vertices, r.regions])
        if ids.size and ids.max() >= n_vertices:
            raise fail(f"extras.mimesys.bound.rigid: vertex ids must be below {n_vertices}")
        if np.isin(r.vertices, self.vertices).any() or np.isin(r.regions, r.vertices).any() \
                or np.unique(r.vertices).size != r.vertices.size:
            raise fail("extras.mimesys.bound.rigid: a rigid vertex is in two pieces, bound twice or its own region")


def _unit(a: np.ndarray) -> np.ndarray:
    n = np.sqrt(np.einsum("...i,...i->...", a, a))
    return a / np.where(n > 0.0, n, 1.0)[..., None]


def place_numpy(bound: SurfaceBound, positions: np.ndarray) -> np.ndarray:
    """(P, 3) float64 placed positions p' of the bound vertices on `positions` (V, 3) (see the module)."""
    x = np.asarray(positions, np.float64)
    f = bound.corner_faces
    fa, fb, fc = x[f[:, 0]], x[f[:, 1]], x[f[:, 2]]
    fn = np.cross(fb - fa, fc - fa)
    owner = np.repeat(np.arange(bound.corners.shape[0]), np.diff(bound.corner_start))
    normals = np.zeros((bound.corners.shape[0], 3))
    np.add.at(normals, owner, fn)
    beta = bound.bary
    corner = normals[bound.tri_corner]  # (P, 3, 3)
    n = _unit(np.einsum("pk,pkc->pc", beta, corner))
    tri = bound.triangles
    ta, tb, tc = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    q = beta[:, 0:1] * ta + beta[:, 1:2] * tb + beta[:, 2:3] * tc
    edge = tb - ta
    e1 = _unit(edge - np.einsum("pc,pc->p", edge, n)[:, None] * n)
    e2 = np.cross(n, e1)
    o = bound.local
    return q + o[:, 0:1] * e1 + o[:, 1:2] * e2 + o[:, 2:3] * n


def placed_rows(bound: SurfaceBound | None, motion) -> np.ndarray:
    """(r,) int64 sorted vertex ids of `motion` whose displacement the placement gives (see the module)."""
    if bound is None or bound.empty:
        return np.zeros(0, np.int64)
    pieces = motion.meta.get("pieces") if isinstance(motion.meta, dict) else None
    if not isinstance(pieces, dict):
        return np.zeros(0, np.int64)
    moved = set(pieces.get("moved") or ())
    rows = [bound.vertices[first : first + count] for name, first, count in bound.entries if name in moved]
    if bound.rigid is not None:
        rows += [bound.rigid.vertices[f : f + n] for name, f, n, _, _ in bound.rigid.entries if name in moved]
    return np.sort(np.concatenate(rows)) if rows else np.zeros(0, np.int64)


def _region_sum_numpy(x, motion, row, at, lv, ff, counts, level_start, levels) -> None:
    """x (u, 3) float64 += each active motion's (1 − f)·P_level + f·P_(level+1) at its entries in the union."""
    on = lv[motion] >= 0
    if not on.any():
        return
    k, row, at = motion[on], row[on], at[on]
    m, lk = counts[k], lv[k]
    hi = levels[level_start[k] + lk * m + row].astype(np.float64)
    lo = np.where((lk > 0)[:, None], levels[level_start[k] + np.maximum(lk - 1, 0) * m + row], 0.0)
    d = ff[k].astype(np.float64)[:, None] * hi + (np.float32(1.0) - ff[k]).astype(np.float64)[:, None] * lo
    for c in range(3):
        x[:, c] += np.bincount(at, d[:, c], minlength=x.shape[0])


try:
    import numba

    @numba.njit(cache=True, fastmath=False, boundscheck=False, nogil=True)
    def _region_sum(x, motion, row, at, lv, ff, counts, level_start, levels):  # pragma: no cover - compiled
        for e in range(motion.shape[0]):
            k = motion[e]
            if lv[k] < 0:
                continue
            m = counts[k]
            hi = level_start[k] + lv[k] * m + row[e]
            f = np.float64(ff[k])
            g = np.float64(np.float32(1.0) - ff[k])
            for c in range(3):
                d = f * np.float64(levels[hi, c])
                if lv[k] > 0:
                    d += g * np.float64(levels[hi - m, c])
                x[at[e], c] += d
except ImportError:  # pragma: no cover - numba is a core dependency
    _region_sum = _region_sum_numpy


def kabsch(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R (S, 3, 3), t (S, 3)) float64: the rotations and translations minimising Σ_k |R x_k + t − y_k|².

    x : (k, 3) rest positions, y : (S, k, 3) moved ones (one fit per sample; the evolution's bake fits every
    sample of a motion, `RigidPlacer` one frame). A reflection is turned into the nearest rotation."""
    cx = x.mean(axis=0)
    cy = y.mean(axis=1)
    h = np.einsum("ki,skj->sij", x - cx, y - cy[:, None, :])
    u, _, vt = np.linalg.svd(h)
    v = np.swapaxes(vt, 1, 2)
    d = np.sign(np.linalg.det(v @ np.swapaxes(u, 1, 2)))
    d = np.where(d == 0, 1.0, d)
    v[:, :, 2] *= d[:, None]
    r = v @ np.swapaxes(u, 1, 2)
    return r, cy - np.einsum("sij,j->si", r, cx)


class RigidPlacer:
    """Each frame, the best rigid motion of every rigid piece's region on the blended skin, applied to
    the piece (the blend of a rigid motion's samples is not rigid between them: the chord of a turn).

    The region's blended positions are summed here in float64 from the pack (a few hundred vertices),
    so every backend gets the same displacements without reading the GPU back. A piece whose region
    does not move gets none (exactly)."""

    def __init__(self, pack):
        r = pack.bound.rigid
        self.rigid = r
        self.union = np.unique(r.regions)
        self.rest_u = pack.rest[self.union, :3].astype(np.float64)
        self.rest_v = pack.rest[r.vertices, :3].astype(np.float64)
        self.region_at = [np.searchsorted(self.union, r.regions[rf : rf + rn]) for _, _, _, rf, rn in r.entries]
        # every motion's support entries in the union, concatenated: motion, row in its support, place in the union
        motion, row, at = [], [], []
        for k in range(pack.n_motions):
            idx = pack.indices[pack.idx_start[k] : pack.idx_start[k] + pack.counts[k]]
            hit = np.flatnonzero(np.isin(idx, self.union))
            motion.append(np.full(hit.size, k, np.int64))
            row.append(hit)
            at.append(np.searchsorted(self.union, idx[hit]))
        cat = lambda a: np.concatenate(a).astype(np.int64) if a else np.zeros(0, np.int64)  # noqa: E731
        self.motion, self.row, self.at = cat(motion), cat(row), cat(at)
        self.pack = pack

    def displacements(self, active, level, f) -> tuple[np.ndarray, np.ndarray]:
        """(rows (n,) int64 of ``rigid.vertices``, displacements (n, 3) float64) of the rigid pieces that
        move this frame (`frame_params`' active, level, f)."""
        p, x = self.pack, self.rest_u.copy()
        lv = np.full(p.n_motions, -1, np.int64)
        ff = np.zeros(p.n_motions, np.float32)
        lv[active], ff[active] = level, f
        _region_sum(x, self.motion, self.row, self.at, lv, ff, p.counts, p.level_start, p.levels)
        moved = (x != self.rest_u).any(axis=1)
        ids, out = [], []
        for (_, first, count, _, _), at in zip(self.rigid.entries, self.region_at):
            if not moved[at].any():
                continue
            (r,), (t,) = kabsch(self.rest_u[at], x[at][None])
            rest = self.rest_v[first : first + count]
            ids.append(np.arange(first, first + count))
            out.append(rest @ r.T + t - rest)
        if not ids:
            return np.zeros(0, np.int64), np.zeros((0, 3))
        return np.concatenate(ids), np.concatenate(out)
