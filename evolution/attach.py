"""Bound pieces: lashes, tear lines, teeth and eyeballs that ride on the skin (``[[attach]]``).

The material function spreads a line's motion over the surface distance on the line's own
piece (§6.3); lashes, teeth and eyeballs are separate components, at infinite surface
distance, and never move by it. A rig names them (`runtime.parts`), and every motion
carries them: after the material function, for every sample p(j/S) of the polyline
motion, the pieces are placed from the moved skin, and the stored motion holds their
vertices like any other (a glTF viewer plays it). Three steps, in this order:

1. **rigid** pieces (teeth, tongue, eyeballs) follow the best rigid motion of their region
   (Kabsch: R, t minimising Σ_k |R x_k + t − y_k|² over the region's rest positions x_k and
   moved positions y_k, by the SVD of the cross-covariance with the reflection removed).
   The region is ``to`` (lines: their traced vertices; parts or ranges: their skin
   vertices) or, without it, the skin within ``radius``·d_max of the piece. A piece whose
   region does not move does not move (exactly);
2. **collision**: a rigid piece that is a sphere (an eyeball: least-squares sphere fit within
   1 % of its radius; ``collide``) keeps the skin out: a skin vertex that comes nearer its
   (moved) centre c than ρ, the nearest any skin vertex is at rest, is put back on the
   sphere of radius ρ along the ray from c (a lid slides over the ball instead of cutting
   it). At rest nothing is nearer than ρ, so the rest pose and motions that stay clear are
   unchanged, bit for bit;
3. **surface** pieces (lashes, tear lines, brows as cards): each vertex p is bound once to
   its nearest skin triangle (a, b, c): the closest point q = β_a a + β_b b + β_c c, the
   normal n = normalise(Σ β_k n_k) (area-weighted vertex normals of the skin faces), the
   tangent e1 = normalise((b − a) − ((b − a)·n) n) and e2 = n × e1; it stores β and the
   offset's coordinates o = ((p − q)·e1, (p − q)·e2, (p − q)·n) (o_3 is the normal offset).
   On the moved skin p' = q' + o_1 e1' + o_2 e2' + o_3 n': the vertex keeps its distance
   |o| to its bound point exactly and turns with the local skin (Blender's Surface Deform
   and Maya's proximity wrap do the same with more triangles per vertex). The offset
   written is p'(moved) − p'(rest), both computed by the same arithmetic, so a vertex
   whose skin neighbourhood does not move gets exactly 0.

Separate pieces are never moved by the geodesic spread (they are at infinite surface
distance); a piece that shares edges with the skin (a vertex range) gets the binding's
value instead of the material's. A piece on which one of the motion's own lines lies (a
gaze line on an eyeball) is left to the material function for that motion.

Every motion of a line (or motion space) with pieces is stored on one support, fixed per
line: the material's support and everything the pieces can add to it (`Pieces.reach`):
the surface vertices whose skin neighbourhood is in it, the rigid pieces whose region is,
and, for a collide piece whose region is, the skin within ρ + r of its centre (a ball that
moves more than its radius pushes only the skin it had near it). Rigs without
``[[attach]]`` are untouched: `pieces_from_rig` gives None.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse
from scipy.spatial import cKDTree

from runtime.bound import kabsch
from runtime.errors import RigError
from runtime.motion import BasicMotion
from runtime.parts import AttachSpec, components, resolve_names

from .libm import dot3, norm3

__all__ = ["Pieces", "SurfaceBinding", "RigidBinding", "pieces_from_rig", "attach_definition", "pieces_from_definition",
           "closest_on_triangles", "kabsch", "fit_sphere", "SPHERE_TOLERANCE", "ATTACH_VERSION"]

ATTACH_VERSION = 1
SPHERE_TOLERANCE = 0.01  # RMS of |x − c| − r over the piece, relative to r: below it the piece is a sphere
_REACH_CACHE = 16  # plans kept per Pieces (one per line or motion space in use)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis, elementwise (no BLAS, the same bits on every CPU)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _unit(a: np.ndarray) -> np.ndarray:
    n = norm3(a)
    return a / np.where(n > 0.0, n, 1.0)[..., None]


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(N, 3) float64 barycentric coordinates of the point of triangle (a, b, c) nearest p.

    p, a, b, c : (N, 3) float64. Ericson, Real-Time Collision Detection §5.1.5: the Voronoi
    region of p (a vertex, an edge, the face) decides, in that order of precedence."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = dot3(ab, ap), dot3(ac, ap)
    bp = p - b
    d3, d4 = dot3(ab, bp), dot3(ac, bp)
    cp = p - c
    d5, d6 = dot3(ab, cp), dot3(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    out = np.empty(p.shape[:-1] + (3,))
    done = np.zeros(p.shape[:-1], bool)

    def take(cond, u, v, w):
        nonlocal done
        sel = cond & ~done
        out[sel, 0], out[sel, 1], out[sel, 2] = u[sel], v[sel], w[sel]
        done |= sel

    one, zero = np.ones_like(d1), np.zeros_like(d1)
    with np.errstate(divide="ignore", invalid="ignore"):
        take((d1 <= 0) & (d2 <= 0), one, zero, zero)
        take((d3 >= 0) & (d4 <= d3), zero, one, zero)
        v = d1 / (d1 - d3)
        take((vc <= 0) & (d1 >= 0) & (d3 <= 0), 1 - v, v, zero)
        take((d6 >= 0) & (d5 <= d6), zero, zero, one)
        w = d2 / (d2 - d6)
        take((vb <= 0) & (d2 >= 0) & (d6 <= 0), 1 - w, zero, w)
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        take((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), zero, 1 - w, w)
        denom = 1.0 / (va + vb + vc)
        v, w = vb * denom, vc * denom
        take(np.ones_like(done), 1 - v - w, v, w)
    return out


def fit_sphere(points: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(centre (3,), radius, RMS of |x − c| − r relative to r): least squares on |x|² = 2 c·x + k."""
    x = np.asarray(points, np.float64)
    a = np.c_[2.0 * x, np.ones(len(x))]
    sol = np.linalg.lstsq(a, dot3(x, x), rcond=None)[0]
    c = sol[:3]
    r = float(np.sqrt(max(sol[3] + dot3(c, c), 0.0)))
    resid = float(np.sqrt(np.mean((norm3(x - c) - r) ** 2)) / r) if r > 0 else np.inf
    return c, r, resid


@dataclass(eq=False)
class SurfaceBinding:
    """A surface piece bound to skin triangles (see the module).

    vertices : (p,) int64 piece vertex ids
    triangles: (p, 3) int64 skin vertex ids of each vertex's triangle (a, b, c)
    bary     : (p, 3) float64 β of the bound point q
    local    : (p, 3) float64 offset coordinates (e1, e2, n) of p − q; local[:, 2] is the normal offset
    """

    spec: AttachSpec
    vertices: np.ndarray
    triangles: np.ndarray
    bary: np.ndarray
    local: np.ndarray
    target: str
    ring: np.ndarray = field(repr=False)  # (u,) skin vertices whose motion moves the piece
    _faces: np.ndarray = field(repr=False)  # (f, 3) local (into ring) skin faces around the triangles' corners
    _corners: np.ndarray = field(repr=False)  # (a,) local ids of the triangles' vertices
    _tri: np.ndarray = field(repr=False)  # (p, 3) local ids of each triangle
    _tri_corner: np.ndarray = field(repr=False)  # (p, 3) positions of the triangle vertices in _corners
    _incidence: scipy.sparse.csr_matrix = field(repr=False)  # (a, f): corner normal = Σ face normals
    _depends: scipy.sparse.csr_matrix = field(repr=False)  # (p, u): which ring vertices move vertex i
    rest_place: np.ndarray = field(repr=False, default=None)  # (p, 3) p'(rest)

    @property
    def gap(self) -> np.ndarray:
        """(p,) distance of each vertex to its bound point at rest (|o|)."""
        return norm3(self.local)

    def frames(self, x: np.ndarray, rows: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """(q, e1, e2, n), each (S, p, 3) float64, on ring positions x (S, u, 3) (`rows`: only those vertices)."""
        rows = slice(None) if rows is None else rows
        f = self._faces
        fa, fb, fc = x[:, f[:, 0]], x[:, f[:, 1]], x[:, f[:, 2]]
        fn = _cross(fb - fa, fc - fa)  # (S, f, 3), |fn| = 2·area: area-weighted
        # (a, f) @ (f, 3·S): each corner's sum in a fixed order, the same for any S
        normals = (self._incidence @ fn.transpose(1, 0, 2).reshape(f.shape[0], -1)).reshape(-1, x.shape[0], 3)
        normals = normals.transpose(1, 0, 2)  # (S, a, 3)
        beta = self.bary[rows][None]
        tri, tri_corner = self._tri[rows], self._tri_corner[rows]
        corner = normals[:, tri_corner]  # (S, p, 3, 3)
        n = _unit(beta[..., 0:1] * corner[:, :, 0] + beta[..., 1:2] * corner[:, :, 1]
                  + beta[..., 2:3] * corner[:, :, 2])
        ta, tb, tc = x[:, tri[:, 0]], x[:, tri[:, 1]], x[:, tri[:, 2]]
        q = beta[..., 0:1] * ta + beta[..., 1:2] * tb + beta[..., 2:3] * tc
        edge = tb - ta
        t = edge - dot3(edge, n)[..., None] * n
        e1 = _unit(t)
        e2 = _cross(n, e1)
        return q, e1, e2, n

    def place(self, x: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """(S, p, 3) float64 positions of the piece (`rows`: of those vertices) on ring positions x (S, u, 3)."""
        q, e1, e2, n = self.frames(x, rows)
        o = self.local[None] if rows is None else self.local[rows][None]
        return q + o[..., 0:1] * e1 + o[..., 1:2] * e2 + o[..., 2:3] * n


@dataclass(eq=False)
class RigidBinding:
    """A rigid piece and its region (see the module).

    vertices : (p,) int64 piece vertex ids;  region : (k,) int64 skin vertex ids
    sphere   : (centre (3,), radius) of the piece's sphere fit; residual its RMS relative to r
    collide  : whether the skin is kept out of that sphere;  rho : ρ, the nearest the skin is to the centre at rest
    """

    spec: AttachSpec
    vertices: np.ndarray
    region: np.ndarray
    target: str
    rest: np.ndarray = field(repr=False)
    region_rest: np.ndarray = field(repr=False)
    centre: np.ndarray = field(repr=False)
    radius: float = 0.0
    residual: float = np.inf
    collide: bool = False
    rho: float = 0.0
    _near: np.ndarray = field(repr=False, default=None)  # skin vertex ids sorted by rest distance to the centre
    _near_d: np.ndarray = field(repr=False, default=None)


@dataclass(eq=False)
class _Plan:
    """What the pieces do to motions on one support (built once per support, `Pieces.plan`).

    work : (w,) int64 sorted vertex ids the computation touches;  full : (m',) int32 the motions' support
    Positions ``*_at`` index `work`."""

    work: np.ndarray
    full: np.ndarray
    full_at: np.ndarray
    support_at: np.ndarray
    zero_at: np.ndarray  # piece vertices of the support: the binding's value replaces the material's
    rigid: list  # (binding, region_at, vertices_at) of the rigid pieces whose region is in the support
    collide: list  # (rigid index, binding, support skin positions in work, their rest distance, near positions)
    surface: list  # (binding, rows, ring_at, vertices_at)


class Pieces:
    """The bound pieces of one mesh: build with `pieces_from_rig`; `apply` them to a motion.

    surface, rigid : the bindings;  skin : (V,) bool mask of the skin (vertices no entry names)
    """

    def __init__(self, mesh, surface: list[SurfaceBinding], rigid: list[RigidBinding], skin: np.ndarray,
                 key: str):
        self.mesh = mesh
        self.surface, self.rigid = list(surface), list(rigid)
        self.skin = skin
        self.key = key
        self.n_vertices = mesh.n_vertices
        self._rest = mesh.vertices.astype(np.float64)
        self._owner = np.full(mesh.n_vertices, -1, np.int64)  # which binding a piece vertex belongs to
        for i, b in enumerate(self.bindings):
            self._owner[b.vertices] = i
        self._plans: dict = {}

    @property
    def bindings(self) -> list:
        return self.rigid + self.surface

    def _skipped(self, lines) -> set[int]:
        if lines is None or len(lines) == 0:
            return set()
        own = self._owner[np.asarray(lines, np.int64)]
        return set(own[own >= 0].tolist())

    def reach(self, support: np.ndarray, lines=None) -> np.ndarray:
        """(m',) int32 sorted: `support` and every vertex the pieces can add to a motion on it (the
        support of every motion `apply` makes from it); `lines`: the motion's lines' vertices."""
        return self.plan(support, lines).full

    def plan(self, support: np.ndarray, lines=None) -> _Plan:
        support = np.asarray(support, np.int64)
        skip = self._skipped(lines)
        key = (hashlib.sha256(support.tobytes()).hexdigest(), tuple(sorted(skip)))
        hit = self._plans.get(key)
        if hit is not None:
            return hit
        moved = np.zeros(self.n_vertices, bool)
        moved[support] = True
        add, touch, rigid, collide, surface = [], [], [], [], []
        for i, b in enumerate(self.rigid):
            if i in skip:
                continue
            triggered = bool(moved[b.region].any())
            if triggered:
                add.append(b.vertices)
                touch.append(b.region)
                rigid.append(b)
            if b.collide:
                near = b._near[: np.searchsorted(b._near_d, b.rho + b.radius, side="right")] if triggered else \
                    np.zeros(0, np.int64)
                add.append(near)
                moved[near] = True
                collide.append((len(rigid) - 1 if triggered else -1, b, near))
        for j, b in enumerate(self.surface):
            if len(self.rigid) + j in skip:
                continue
            rows = np.flatnonzero((b._depends @ moved[b.ring].astype(np.float64)) > 0)
            if rows.size:
                add.append(b.vertices[rows])
                touch.append(b.ring)
                surface.append((b, rows))
        full = np.union1d(support, np.concatenate(add)) if add else support
        work = np.union1d(full, np.concatenate(touch)) if touch else full
        at = lambda ids: np.searchsorted(work, ids)  # noqa: E731
        skin_support = support[self.skin[support]]
        d0 = norm3(self._rest[skin_support][None] - np.stack([b.centre for _, b, _ in collide])[:, None, :]) \
            if collide else None
        owner = self._owner[support]
        zero = support[(owner >= 0) & ~np.isin(owner, list(skip))]
        out = _Plan(work, np.ascontiguousarray(full, np.int32), at(full), at(support), at(zero),
                    [(b, at(b.region), at(b.vertices)) for b in rigid],
                    [(k, b, at(skin_support), d0[c], at(near)) for c, (k, b, near) in enumerate(collide)],
                    [(b, rows, at(b.ring), at(b.vertices[rows])) for b, rows in surface])
        if len(self._plans) >= _REACH_CACHE:
            self._plans.pop(next(iter(self._plans)))
        self._plans[key] = out
        return out

    def apply(self, support: np.ndarray, offsets: np.ndarray, lines=None) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """(indices (m',) int32 = `reach(support)`, offsets (S, m', 3) float32, names of the pieces that moved)
        of a motion given on `support` (m,) by `offsets` (S, m, 3); `lines`: its lines' vertices."""
        plan = self.plan(support, lines)
        offsets = np.asarray(offsets)
        S = offsets.shape[0]
        disp = np.zeros((S, len(plan.work), 3))
        disp[:, plan.support_at] = offsets
        applied: list[str] = []
        disp[:, plan.zero_at] = 0.0  # a piece the material reached (a range welded to the skin): bound instead
        if (offsets != 0).any():
            rest = self._rest[plan.work]
            centres = self._rigid(plan, disp, applied)
            self._collide(plan, disp, rest, centres, offsets)
            self._surface(plan, disp, rest, applied)
        return plan.full, np.ascontiguousarray(disp[:, plan.full_at], np.float32), applied

    def _rigid(self, plan: _Plan, disp: np.ndarray, applied: list) -> list:
        """Step 1; returns each rigid piece's sphere centres (S, 3) (at rest where it does not move)."""
        S = disp.shape[0]
        centres = []
        for b, region_at, vertices_at in plan.rigid:
            c = np.broadcast_to(b.centre, (S, 3))
            if (disp[:, region_at] != 0).any():
                r, t = kabsch(b.region_rest, b.region_rest[None] + disp[:, region_at])
                disp[:, vertices_at] = np.einsum("sij,pj->spi", r, b.rest) + t[:, None, :] - b.rest[None]
                c = np.einsum("sij,j->si", r, b.centre) + t
                if (disp[:, vertices_at] != 0).any():
                    applied.append(b.spec.name)
            centres.append(c)
        return centres

    def _collide(self, plan: _Plan, disp: np.ndarray, rest: np.ndarray, centres: list, offsets: np.ndarray) -> None:
        """Step 2: skin that comes nearer a collide piece's centre than ρ goes back to the sphere of radius ρ."""
        if not plan.collide:
            return
        reach = float(np.sqrt(np.max(dot3(offsets, offsets), initial=0.0)))  # the largest displacement
        for k, b, skin_at, d0, near_at in plan.collide:
            c = centres[k] if k >= 0 else b.centre[None]
            shift = float(norm3(c - b.centre).max())
            # a support vertex at rest distance d0 comes within ρ of a centre moved by `shift` only if
            # d0 < ρ + shift + its displacement; a vertex off the support only if it is within ρ + shift
            cand = skin_at[d0 < b.rho + shift + reach]
            if shift > 0 and near_at.size:
                cand = np.union1d(cand, near_at)
            if not cand.size:
                continue
            x = rest[cand][None] + disp[:, cand]
            rel = x - c[:, None, :]
            d = norm3(rel)
            inside = (d < b.rho) & (d > 0)
            if inside.any():
                pushed = c[:, None, :] + rel * (b.rho / np.where(d > 0, d, 1.0))[..., None]
                disp[:, cand] = np.where(inside[..., None], pushed - rest[cand][None], disp[:, cand])

    def _surface(self, plan: _Plan, disp: np.ndarray, rest: np.ndarray, applied: list) -> None:
        """Step 3: surface pieces placed on the moved skin."""
        for b, rows, ring_at, vertices_at in plan.surface:
            x = rest[ring_at][None] + disp[:, ring_at]
            disp[:, vertices_at] = b.place(x, rows) - b.rest_place[rows][None]
            if (disp[:, vertices_at] != 0).any():
                applied.append(b.spec.name)

    def motion(self, motion: BasicMotion, lines=None) -> BasicMotion:
        """`motion` (on any support) with its pieces: on `reach` of its support, meta ``pieces`` added."""
        idx, off, applied = self.apply(motion.indices, motion.offsets, lines)
        meta = dict(motion.meta, pieces={"moved": applied, "attach": self.key})
        return BasicMotion(motion.name, idx, off, clamp=motion.clamp, meta=meta)  # normals: the library computes them

    def bound(self):
        """The bindings as a library carries them (`runtime.bound.SurfaceBound`, the same frames
        `SurfaceBinding.frames` uses, and its ``rigid``: each rigid piece and its region), or None."""
        if not self.surface and not self.rigid:
            return None
        from runtime.bound import RigidBound

        out = surface_bound(self.surface, self.key)
        if self.rigid:
            sizes = np.cumsum([0] + [len(b.vertices) for b in self.rigid])
            regions = np.cumsum([0] + [len(b.region) for b in self.rigid])
            out.rigid = RigidBound(np.concatenate([b.vertices for b in self.rigid]).astype(np.int64),
                                   np.concatenate([b.region for b in self.rigid]).astype(np.int64),
                                   [(b.spec.name, int(sizes[i]), len(b.vertices), int(regions[i]), len(b.region))
                                    for i, b in enumerate(self.rigid)])
        return out

    def to_json(self) -> dict:
        """What a library records of the binding (``extras.mimesys.extras.attach``)."""
        return {"version": ATTACH_VERSION, "key": self.key, "entries": [describe(b) for b in self.bindings]}


def surface_bound(bindings: list[SurfaceBinding], key: str):
    """`runtime.bound.SurfaceBound` of surface bindings: per vertex its triangle (as corner rows), β and o;
    per corner the skin faces its normal sums (the rows of the binding's incidence, in face order)."""
    from runtime.bound import SurfaceBound

    verts, tri_corner, bary, local, corners, starts, faces, entries = [], [], [], [], [], [], [], []
    first = c0 = f0 = 0
    for b in bindings:
        inc = b._incidence.tocsr()
        inc.sort_indices()  # each corner's faces in face order
        verts.append(b.vertices)
        tri_corner.append(b._tri_corner + c0)
        bary.append(b.bary)
        local.append(b.local)
        corners.append(b.ring[b._corners])
        starts.append(inc.indptr[1:] + f0)
        faces.append(b.ring[b._faces[inc.indices]])  # (Σ, 3) vertex ids
        entries.append((b.spec.name, first, int(len(b.vertices))))
        first, c0, f0 = first + len(b.vertices), c0 + len(b._corners), f0 + len(inc.indices)
    ids = lambda a, shape: np.concatenate(a or [np.zeros(0)]).reshape(shape).astype(np.int64)  # noqa: E731
    real = lambda a: np.concatenate(a or [np.zeros((0, 3))]).astype(np.float64)  # noqa: E731
    return SurfaceBound(ids(verts, (-1,)), ids(tri_corner, (-1, 3)), real(bary), real(local), ids(corners, (-1,)),
                        np.concatenate([np.zeros(1, np.int64), *starts]).astype(np.int64), ids(faces, (-1, 3)),
                        entries, key)


def describe(b) -> dict:
    """One binding as JSON: its entry, vertex count and what it is bound to."""
    out = dict(b.spec.to_json(), vertices=int(len(b.vertices)), bound_to=b.target)
    if isinstance(b, RigidBinding):
        out.update(region=int(len(b.region)), collide=bool(b.collide))
        if b.collide:
            out.update(sphere={"centre": [round(float(c), 7) for c in b.centre], "radius": round(b.radius, 7)},
                       clearance=round(b.rho - b.radius, 7))
    else:
        out.update(max_gap=round(float(b.gap.max(initial=0.0)), 7))
    return out


# ----------------------------------------------------------------------------- binding


def bind_surface(mesh, spec: AttachSpec, piece: np.ndarray, faces: np.ndarray, target: str) -> SurfaceBinding:
    """Bind the vertices `piece` to their nearest triangles among `faces` (F, 3) of the skin."""
    v = mesh.vertices.astype(np.float64)
    p = v[piece]
    tri_v = v[faces]  # (F, 3, 3)
    centroid = tri_v.mean(axis=1)
    spread = float(norm3(tri_v - centroid[:, None, :]).max())
    corners = np.unique(faces)
    d0 = cKDTree(v[corners]).query(p, workers=1)[0]  # an upper bound on the distance to the surface
    lists = cKDTree(centroid).query_ball_point(p, d0 + spread * (1 + 1e-9) + 1e-12, workers=1)
    counts = np.array([len(c) for c in lists])
    rows = np.repeat(np.arange(len(p)), counts)
    cand = np.concatenate([np.asarray(c, np.int64) for c in lists]) if counts.sum() else np.zeros(0, np.int64)
    beta = closest_on_triangles(p[rows], tri_v[cand, 0], tri_v[cand, 1], tri_v[cand, 2])
    q = np.einsum("nk,nkc->nc", beta, tri_v[cand])
    dist = norm3(p[rows] - q)
    order = np.lexsort((cand, dist, rows))  # nearest first, ties to the lower face
    first = order[np.searchsorted(rows[order], np.arange(len(p)))]
    tri = faces[cand[first]].astype(np.int64)
    bary = beta[first]
    # the ring: the triangles' corners, and every skin face round them (the corners' normals)
    corner_ids = np.unique(tri)
    around = faces[np.isin(faces, corner_ids).any(axis=1)]
    ring = np.unique(np.concatenate([around.ravel(), corner_ids]))
    local = np.searchsorted(ring, around)
    corner_local = np.searchsorted(ring, corner_ids)
    corner_pos = np.full(len(ring), -1, np.int64)
    corner_pos[corner_local] = np.arange(len(corner_ids))
    rr, cc = [], []
    for k in range(3):
        hit = corner_pos[local[:, k]] >= 0
        rr.append(corner_pos[local[hit, k]])
        cc.append(np.flatnonzero(hit))
    incidence = scipy.sparse.csr_matrix((np.ones(sum(len(r) for r in rr)), (np.concatenate(rr), np.concatenate(cc))),
                                        shape=(len(corner_ids), len(around)))
    tri_local = np.searchsorted(ring, tri)
    tri_corner = corner_pos[tri_local]
    # vertex i moves when a ring vertex of a face round one of its corners moves
    face_of_corner = incidence.tocsr()  # (a, f)
    face_vertex = scipy.sparse.csr_matrix((np.ones(local.size), (np.repeat(np.arange(len(around)), 3), local.ravel())),
                                          shape=(len(around), len(ring)))
    corner_dep = (face_of_corner @ face_vertex) > 0  # (a, u)
    pick = scipy.sparse.csr_matrix((np.ones(tri_corner.size), (np.repeat(np.arange(len(p)), 3), tri_corner.ravel())),
                                   shape=(len(p), len(corner_ids)))
    depends = ((pick @ corner_dep.astype(np.float64)) > 0).astype(np.float64).tocsr()
    b = SurfaceBinding(spec, np.asarray(piece, np.int64), tri, bary, np.zeros((len(p), 3)), target, ring, local,
                       corner_local, tri_local, tri_corner, incidence, depends)
    q, e1, e2, n = (a[0] for a in b.frames(v[ring][None]))
    d = p - q
    b.local = np.stack([dot3(d, e1), dot3(d, e2), dot3(d, n)], axis=1)
    b.rest_place = b.place(v[ring][None])[0]
    return b


def bind_rigid(mesh, spec: AttachSpec, piece: np.ndarray, region: np.ndarray, skin: np.ndarray, target: str,
               where: str) -> RigidBinding:
    v = mesh.vertices.astype(np.float64)
    if len(region) < 3:
        raise RigError(f"{where}: the region of rigid piece {spec.name!r} ({target}) has {len(region)} skin vertices; "
                       "a rigid motion needs at least 3 (name a line or part with to = ..., or a larger radius)")
    x = v[region] - v[region].mean(axis=0)
    sv = np.linalg.svd(x, compute_uv=False)
    if sv[1] <= 1e-6 * max(sv[0], 1e-30):
        raise RigError(f"{where}: the region of rigid piece {spec.name!r} ({target}) lies on a straight line: "
                       "its turns about that line are not defined; add vertices off it")
    centre, radius, resid = fit_sphere(v[piece])
    sphere = resid <= SPHERE_TOLERANCE
    collide = sphere if spec.collide is None else spec.collide
    if collide and not sphere:
        raise RigError(f"{where}: collide = true needs a round piece; {spec.name!r} is {100 * resid:.1f} % off its "
                       "best sphere (more than 1 %)")
    skin_ids = np.flatnonzero(skin)
    dist = norm3(v[skin_ids] - centre)
    order = np.argsort(dist, kind="stable")
    near, near_d = skin_ids[order], dist[order]
    return RigidBinding(spec, np.asarray(piece, np.int64), np.asarray(region, np.int64), target, v[piece],
                        v[region], centre, radius, resid, bool(collide),
                        float(near_d[0]) if len(near_d) else 0.0, near, near_d)


def _line_vertices(rig, names) -> dict[str, np.ndarray]:
    from .lines import line_from_rig

    return {name: line_from_rig(rig, name).vertices for name in names}


def attach_definition(rig) -> dict | None:
    """Everything the binding of a rig's ``[[attach]]`` depends on besides the mesh, resolved: per entry
    its spec, its piece's vertex ids and, for an entry with ``to``, the vertex ids it names (lines
    traced, parts and ranges looked up) and how the report names them. None without ``[[attach]]``.

    Plain JSON, so a session can store it with its material (``evolution.studio.spaces``): the pieces
    of an old individual are bound as they were, whatever rig.toml or its lines say now
    (`pieces_from_definition`). RigError for an unknown part or line."""
    specs = list(getattr(rig, "attach", None) or [])
    if not specs:
        return None
    toml = rig.directory / "rig.toml"
    used_lines = sorted({n for s in specs for n in s.to if n in rig.lines})
    lines = _line_vertices(rig, used_lines)
    entries = []
    for s in specs:
        where = f"{toml} [[attach]] #{s.index + 1}"
        entry = {"spec": s.to_json(), "vertices": rig.piece_vertices(s).tolist()}
        if s.to:
            extra = lines if s.mode == "rigid" else None
            entry["to"] = resolve_names(s.to, rig.parts, rig.mesh.n_vertices, where, extra=extra).tolist()
            entry["target"] = ", ".join(f"line {n}" if n in lines and s.mode == "rigid" else n for n in s.to)
        entries.append(entry)
    return {"version": ATTACH_VERSION, "entries": entries}


def pieces_from_rig(rig) -> Pieces | None:
    """The bound pieces of a rig (None without ``[[attach]]``), built once per rig and cached on its mesh.

    RigError for an unknown part, overlapping entries, an empty region or a degenerate one."""
    definition = attach_definition(rig)
    if definition is None:
        return None
    return pieces_from_definition(rig.mesh, definition, str(rig.directory / "rig.toml"))


def _spec_of(index: int, d: dict) -> AttachSpec:
    from runtime.parts import DEFAULT_RADIUS

    return AttachSpec(index, tuple(d["parts"]), d["mode"], tuple(d.get("to", ())), float(d.get("radius",
                      DEFAULT_RADIUS)), d.get("collide"))


def pieces_from_definition(mesh, definition: dict, where: str = "the stored [[attach]]") -> Pieces:
    """The bound pieces of `mesh` as `definition` (`attach_definition`) describes them, cached on the mesh
    by their key: a hash of the definition and the mesh, so the same binding has the same key wherever
    it is built (a rig now, a session's stored version later)."""
    if int(definition.get("version", ATTACH_VERSION)) > ATTACH_VERSION:
        raise RigError(f"{where}: [[attach]] version {definition['version']} is newer than this Mimesys "
                       f"({ATTACH_VERSION})")
    key_src = json.dumps({"attach": definition, "mesh": mesh.content_hash}, sort_keys=True)
    key = hashlib.sha256(key_src.encode()).hexdigest()[:16]
    memo = mesh._cache.setdefault("evolution.pieces", {})
    if key in memo:
        return memo[key]
    entries = definition["entries"]
    specs = [_spec_of(i, e["spec"]) for i, e in enumerate(entries)]
    pieces = [np.asarray(e["vertices"], np.int64) for e in entries]
    skin = _skin_of(mesh, specs, pieces, where)
    faces = mesh.faces.astype(np.int64)
    skin_faces = faces[skin[faces].all(axis=1)]
    v = mesh.vertices.astype(np.float64)
    area = norm3(_cross(v[skin_faces[:, 1]] - v[skin_faces[:, 0]], v[skin_faces[:, 2]] - v[skin_faces[:, 0]]))
    skin_faces = skin_faces[area > 0]
    bound = [_bind(mesh, s, ids, e, skin, skin_faces, f"{where} [[attach]] #{s.index + 1}")
             for s, ids, e in zip(specs, pieces, entries)]
    surface = [b for b in bound if isinstance(b, SurfaceBinding)]
    rigid = [b for b in bound if isinstance(b, RigidBinding)]
    out = Pieces(mesh, surface, rigid, skin, key)
    memo[key] = out
    return out


def _skin_of(mesh, specs, pieces, where) -> np.ndarray:
    """(V,) bool: the vertices no entry names; RigError for a vertex in two entries or no skin at all."""
    owner = np.full(mesh.n_vertices, -1, np.int64)
    for s, ids in zip(specs, pieces):
        taken = owner[ids]
        if (taken >= 0).any():
            other = int(taken[taken >= 0][0])
            raise RigError(f"{where} [[attach]] #{s.index + 1}: vertex {int(ids[taken >= 0][0])} is also in "
                           f"[[attach]] #{other + 1}; a vertex rides on the skin one way")
        owner[ids] = s.index
    skin = owner < 0
    if not skin.any():
        raise RigError(f"{where}: [[attach]] names every vertex of the mesh; nothing is left as skin")
    return skin


def _bind(mesh, s: AttachSpec, ids, entry: dict, skin, skin_faces, where):
    """One entry's binding: its target faces (surface) or region (rigid), from the resolved `entry`."""
    to = np.asarray(entry.get("to", ()), np.int64)
    if s.mode == "surface":
        if s.to:
            allowed = np.zeros(mesh.n_vertices, bool)
            allowed[to] = True
            f = skin_faces[allowed[skin_faces].all(axis=1)]
            target = f"skin faces of {entry['target']}"
        else:
            f, target = skin_faces, "the nearest skin triangles"
        if not len(f):
            raise RigError(f"{where}: no skin faces to bind {s.name!r} to ({target})")
        return bind_surface(mesh, s, ids, f, target)
    if s.to:
        region = to[skin[to]]
        target = entry["target"]
    else:
        v = mesh.vertices.astype(np.float64)
        gap = cKDTree(v[ids]).query(v[skin], distance_upper_bound=s.radius * mesh.d_max, workers=1)[0]
        region = np.flatnonzero(skin)[np.isfinite(gap)]
        target = f"the skin within {s.radius:g}·d_max"
    return bind_rigid(mesh, s, ids, region, skin, f"{target} ({len(region)} vertices)", where)


def loose_components(rig, line_vertices) -> list[np.ndarray]:
    """Vertex ids of each connected component that no ``[[attach]]`` entry touches and no line lies on
    (without lines: every component but the largest), in the mesh's order."""
    labels = components(rig.mesh)
    n = int(labels.max()) + 1
    held = np.zeros(n, bool)
    for s in rig.attach:
        held[labels[rig.piece_vertices(s)]] = True
    lv = np.concatenate([np.asarray(x, np.int64) for x in line_vertices]) if line_vertices else np.zeros(0, np.int64)
    held[labels[lv]] = True
    if not lv.size:
        held[int(np.argmax(np.bincount(labels)))] = True
    return [np.flatnonzero(labels == k) for k in range(n) if not held[k]]
