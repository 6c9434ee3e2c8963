"""The Frog's body: a signed-distance cartoon frog, meshed with marching cubes.

Everything here is deterministic numpy: the same source gives the same bytes.
Frame: +Y up, the frog looks toward +Z, symmetric about x = 0; 1.0 ≈ head width.
The frog's left is +x (ARKit convention: ``*_l`` motions act on x > 0).

The model (all distances in head widths):

* head, snout and jaw ellipsoids, cheeks, a vocal sac under the chin and a
  shoulder/chest block cut flat at the bottom, joined by smooth unions;
* eyes on top: a white eyeball sphere, an upper lid (a thicker spherical cap that
  covers the top of the eyeball, cut by a plane so its margin is a crisp step) and a
  small lower lid, blended into the head;
* a brow ridge (a tube) over each upper lid;
* a wide mouth: a curve found on the surface, upper and lower lip rolls along it
  (tubes), and a deep wedge-shaped groove between them that opens when the jaw
  drops (its walls are coloured as the inside of the mouth);
* nostrils (small smooth dimples).

`FrogBody` keeps the landmarks (eye frames, mouth curve, brow curves) that the
provisional motions and the Active Lines are placed from.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from evolution.libm import dot3, norm3

__all__ = ["FrogBody", "make_body", "EYE", "SPACING"]

SPACING = 0.0165  # marching-cubes grid step (head widths)
TAUBIN_ITERATIONS = 2
RELAX_ITERATIONS = 6


# ----------------------------------------------------------------------------- sdf helpers


def smin(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum (smooth union) with blend radius k."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def smax(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Smooth maximum (smooth intersection / subtraction with -b)."""
    return -smin(-a, -b, k)


def ellipsoid(p: np.ndarray, c, r) -> np.ndarray:
    """Approximate signed distance to an axis-aligned ellipsoid (Quilez' bound)."""
    q = (p - np.asarray(c, np.float64)) / np.asarray(r, np.float64)
    k0 = np.linalg.norm(q, axis=-1)
    k1 = np.linalg.norm(q / np.asarray(r, np.float64), axis=-1)
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)


def sphere(p: np.ndarray, c, r: float) -> np.ndarray:
    return np.linalg.norm(p - np.asarray(c, np.float64), axis=-1) - r


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / norm3(v)


def smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((np.asarray(x, np.float64) - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def mirror(p: np.ndarray) -> np.ndarray:
    """Points folded onto x >= 0 (paired features are modelled once, on the frog's left)."""
    q = np.array(p, np.float64, copy=True)
    q[..., 0] = np.abs(q[..., 0])
    return q


# ----------------------------------------------------------------------------- design


@dataclass(frozen=True)
class EyeDesign:
    center: tuple = (0.245, 0.335, 0.12)    # the frog's left eye (x > 0)
    radius: float = 0.162                    # eyeball (a separate sphere)
    socket: float = 0.196                    # the socket it sits in: the head keeps this far from the centre
                                             # (0.034 clear of the ball: room for a lid rolling over it)
    lid_radius: float = 0.221                # upper lid shell
    lid_tilt_deg: float = 30.0               # lid pole: up, tilted back by this angle
    lid_out_deg: float = 8.0                 # ... and outward
    lid_edge_deg: float = 82.0               # (the brow ridge is placed from these pole angles)
    open_half_width: float = 64.0            # the opening round the gaze, degrees
    open_half_height: float = 35.0
    open_lift: float = 2.0                   # its centre above the gaze, degrees
    gaze: tuple = (0.12, 0.02, 1.0)          # pupil direction (left eye)
    pupil_deg: float = 25.0
    pupil_soft: float = 1.5                  # the pupil's edge blends to white over this either side (degrees)
    highlight_offset: tuple = (0.6, 0.8)     # highlight direction: +outward, +up
    highlight_deg: float = 8.0

    @property
    def pole(self) -> np.ndarray:
        t, o = np.radians(self.lid_tilt_deg), np.radians(self.lid_out_deg)
        return _unit([np.sin(o), np.cos(t), -np.sin(t)])

    @property
    def gaze_dir(self) -> np.ndarray:
        return _unit(self.gaze)

    @property
    def frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(gaze, lateral, up) unit vectors of the left eye; lateral points toward the nose (-x)."""
        g = self.gaze_dir
        lat = _unit(np.cross(g, [0.0, 1.0, 0.0]))
        return g, lat, _unit(np.cross(lat, g))


EYE = EyeDesign()

HEAD = ((0.0, 0.06, 0.0), (0.5, 0.31, 0.41))
SNOUT = ((0.0, 0.04, 0.13), (0.43, 0.25, 0.32))
JAW = ((0.0, -0.09, 0.07), (0.47, 0.21, 0.37))
CHEEK = ((0.33, -0.03, 0.17), (0.17, 0.14, 0.16))
SAC = ((0.0, -0.235, 0.2), (0.26, 0.13, 0.2))
CHEST = ((0.0, -0.54, -0.04), (0.64, 0.25, 0.36))
NECK = ((0.0, -0.27, -0.06), (0.46, 0.24, 0.36))
SHOULDER = ((0.5, -0.47, -0.08), (0.24, 0.17, 0.27))
BOTTOM_Y = -0.66
NOSTRIL = ((0.068, 0.17, 0.0), 0.024)       # z is found on the surface, along NOSTRIL_AIM
NOSTRIL_AIM = (0.15, 0.1, 1.0)               # forward onto the snout, clear of the eye's socket
MOUTH_Y = -0.045                             # mouth height at the middle
MOUTH_CORNER_RISE = 0.075                    # corners turn up (a smile at rest)
MOUTH_HALF_ANGLE_DEG = 72.0                  # the mouth wraps round to here (from +z, about y)
MOUTH_CENTER_Z = 0.0
LIP_R = (0.026, 0.03)                        # upper, lower lip roll radii
LIP_OFFSET = (0.03, 0.034)                   # their distance above / below the mouth line
GROOVE_HALF = 0.0145                         # groove half height at the surface
GROOVE_RISE = 0.45                           # slope of the slot (up per unit depth)
GROOVE_DEPTH = 0.1                           # groove depth into the head
BROW_R = 0.022


# ----------------------------------------------------------------------------- curves


def _surface_along(sdf, origin: np.ndarray, direction: np.ndarray, t_max: float = 1.2) -> np.ndarray:
    """Where rays origin + t·direction (one per row) first leave the solid: bisection on `sdf`."""
    origin = np.atleast_2d(origin).astype(np.float64)
    direction = np.atleast_2d(direction).astype(np.float64)
    lo = np.zeros(len(origin))
    hi = np.full(len(origin), t_max)
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        inside = sdf(origin + mid[:, None] * direction) < 0
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    return origin + (0.5 * (lo + hi))[:, None] * direction


def mouth_curve(base_sdf, n: int = 401) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mouth line on the pre-mouth surface: points (n,3), outward normals (n,3) in the xz plane, param t in [-1,1]."""
    t = np.linspace(-1.0, 1.0, n)
    phi = t * np.radians(MOUTH_HALF_ANGLE_DEG)
    y = MOUTH_Y + MOUTH_CORNER_RISE * np.abs(t) ** 2.2
    direction = np.stack([np.sin(phi), np.zeros_like(phi), np.cos(phi)], axis=1)
    origin = np.stack([np.zeros_like(phi), y, np.full_like(phi, MOUTH_CENTER_Z)], axis=1)
    pts = _surface_along(base_sdf, origin, direction)
    # exact symmetry: the right half mirrors the left
    half = n // 2
    pts[:half] = pts[::-1][:half] * np.array([-1.0, 1.0, 1.0])
    pts[half, 0] = 0.0
    return pts, direction, t


def brow_curve(n: int = 121) -> np.ndarray:
    """The left brow ridge: an arc over the upper lid, above its margin (n,3)."""
    e = EYE
    c = np.asarray(e.center)
    pole = e.pole
    front = _unit(np.cross(np.cross(pole, e.gaze_dir), pole))  # gaze projected normal to the pole
    side = np.cross(pole, front)
    a = np.radians(np.linspace(-68.0, 58.0, n))  # around the pole, negative = toward the nose
    theta = np.radians(e.lid_edge_deg - 26.0 - 8.0 * np.cos(a))
    dirs = (np.cos(theta)[:, None] * pole + np.sin(theta)[:, None] * (np.cos(a)[:, None] * front - np.sin(a)[:, None] * side))
    # which way is "toward the nose"? side = pole x front points to -x for the left eye; fix below
    if dirs[0, 0] + c[0] > dirs[-1, 0] + c[0]:
        dirs = dirs[::-1]
    return c + dirs * (e.lid_radius + 0.004)


# ----------------------------------------------------------------------------- model


class _Model:
    """The signed-distance function and its parts, with the curves it needs."""

    def __init__(self) -> None:
        self.mouth_pts, self.mouth_out, self.mouth_t = mouth_curve(self.face_sdf)
        self._mouth_tree = cKDTree(self.mouth_pts)
        seg = np.gradient(self.mouth_pts, axis=0)
        self.mouth_tan = seg / np.linalg.norm(seg, axis=1, keepdims=True)
        self.brow_pts = brow_curve()
        self._brow_tree = cKDTree(self.brow_pts)
        npts = np.array([[NOSTRIL[0][0], NOSTRIL[0][1], 0.0]])
        self.nostril = _surface_along(self.face_sdf, npts, np.array([NOSTRIL_AIM]) / norm3(NOSTRIL_AIM))[0]

    # parts ------------------------------------------------------------------
    def face_sdf(self, p: np.ndarray) -> np.ndarray:
        """Head, snout, jaw, cheeks, sac, neck and chest: the surface the mouth is drawn on."""
        m = mirror(p)
        d = smin(ellipsoid(p, *HEAD), ellipsoid(p, *SNOUT), 0.1)
        d = smin(d, ellipsoid(p, *JAW), 0.08)
        d = smin(d, ellipsoid(m, *CHEEK), 0.07)
        d = smin(d, ellipsoid(p, *SAC), 0.07)
        d = smin(d, ellipsoid(p, *NECK), 0.12)
        d = smin(d, ellipsoid(p, *CHEST), 0.14)
        d = smin(d, ellipsoid(m, *SHOULDER), 0.12)
        d = smax(d, BOTTOM_Y - p[..., 1], 0.04)
        return d

    def eye_sdf(self, p: np.ndarray) -> np.ndarray:
        """The lids: a spherical shell round the eye with an almond-shaped opening round the gaze
        (an elliptical cone: half width `open_half_width`, half height `open_half_height`, centred
        `open_lift` above the gaze); the eyeball is a separate sphere (`eyeballs`)."""
        e = EYE
        m = mirror(p) - np.asarray(e.center)
        r = np.maximum(np.linalg.norm(m, axis=-1), 1e-9)
        g, lat, up = e.frame
        z, x, y = dot3(m, g), dot3(m, lat), dot3(m, up)  # not BLAS: the same bits on every CPU
        az = np.arctan2(x, z)
        el = np.arctan2(y, z)  # the elevation in the plane of gaze and up (turning about lat adds to it)
        A, E = np.radians(e.open_half_width), np.radians(e.open_half_height)
        inside = np.sqrt((az / A) ** 2 + ((el - np.radians(e.open_lift)) / E) ** 2) - 1.0
        inside = np.where(z > 0, inside, 2.0)  # behind the eye's centre there is no opening
        return smax(r - e.lid_radius, -inside * r * E, 0.015)

    def socket_sdf(self, p: np.ndarray) -> np.ndarray:
        """The socket carved out of the head round each eyeball (the lids slide over the ball
        without touching it)."""
        return np.linalg.norm(mirror(p) - np.asarray(EYE.center), axis=-1) - EYE.socket

    def brow_sdf(self, p: np.ndarray) -> np.ndarray:
        m = mirror(p)
        dist, idx = self._brow_tree.query(m, workers=1)
        n = len(self.brow_pts)
        u = np.abs(idx / (n - 1) * 2.0 - 1.0)
        taper = 1.0 - 0.45 * u ** 2
        return dist - BROW_R * taper

    def _mouth_frame(self, p: np.ndarray):
        _, idx = self._mouth_tree.query(p, workers=1)
        v = p - self.mouth_pts[idx]
        depth = -np.einsum("ij,ij->i", v, self.mouth_out[idx])
        vert = v[:, 1]
        along = np.einsum("ij,ij->i", v, self.mouth_tan[idx])
        ends = (idx == 0) | (idx == len(self.mouth_pts) - 1)
        along = np.where(ends, along, 0.0)
        t = np.abs(self.mouth_t[idx])
        return depth, vert, along, t

    def lips_groove(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        depth, vert, along, t = self._mouth_frame(p)
        taper = 1.0 - 0.55 * t ** 3
        ru, rl = LIP_R[0] * taper, LIP_R[1] * taper
        ou, ol = LIP_OFFSET[0] * taper, LIP_OFFSET[1] * taper
        up = np.sqrt((depth - 0.3 * ru) ** 2 + (vert - ou) ** 2 + along ** 2) - ru
        lo = np.sqrt((depth - 0.3 * rl) ** 2 + (vert + ol) ** 2 + along ** 2) - rl
        lips = smin(up, lo, 0.02)
        gh = GROOVE_HALF * (1.0 - 0.4 * t ** 2)
        gd = GROOVE_DEPTH * (1.0 - 0.5 * t ** 2)
        # wedge: an ellipse profile (vertical half gh, depth gd) centred on the surface
        # the slot rises as it goes in, so the upper lip hides the inside of the mouth at rest
        vs = vert - GROOVE_RISE * np.clip(depth, 0.0, None)
        q = np.sqrt((vs / gh) ** 2 + (depth / gd) ** 2 + (along / gh) ** 2)
        groove = (q - 1.0) * gh
        return lips, groove

    def nostril_sdf(self, p: np.ndarray) -> np.ndarray:
        return sphere(mirror(p), self.nostril, NOSTRIL[1])

    def sdf(self, p: np.ndarray) -> np.ndarray:
        d = self.face_sdf(p)
        d = smin(d, self.eye_sdf(p), 0.06)
        d = smin(d, self.brow_sdf(p), 0.025)
        near_mouth = self._near_mouth(p)
        if near_mouth.any():
            lips, groove = self.lips_groove(p[near_mouth])
            dm = d[near_mouth]
            dm = smin(dm, lips, 0.032)
            dm = smax(dm, -groove, 0.014)
            d[near_mouth] = dm
        d = smax(d, -self.nostril_sdf(p), 0.018)
        d = smax(d, -self.socket_sdf(p), 0.008)
        return d

    def _near_mouth(self, p: np.ndarray) -> np.ndarray:
        lo = self.mouth_pts.min(axis=0) - 0.14
        hi = self.mouth_pts.max(axis=0) + 0.14
        return np.all((p >= lo) & (p <= hi), axis=-1)


# ----------------------------------------------------------------------------- meshing


@dataclass(eq=False)
class FrogBody:
    vertices: np.ndarray          # (V,3) float32
    faces: np.ndarray             # (F,3) int32, counter-clockwise seen from outside
    colors: np.ndarray            # (V,4) float32
    model: _Model = field(repr=False)
    parts: dict = field(repr=False, default_factory=dict)  # per-vertex region masks/fields


def _grid(lo: float, hi: float, h: float) -> np.ndarray:
    """Grid coordinates symmetric about 0 when lo = -hi (odd count, integer multiples of h)."""
    i0 = int(np.floor(lo / h)) - 2
    i1 = int(np.ceil(hi / h)) + 2
    return np.arange(i0, i1 + 1, dtype=np.float64) * h


def make_body(spacing: float = SPACING) -> FrogBody:
    """The head (one watertight surface, meshed on the left half and mirrored), two eyeballs
    (separate spheres in its sockets) and the two arms with their hands (separate pieces appended
    after them: `arms`), each vertex and face with an exact mirror twin."""
    import trimesh

    model = _Model()
    v, f = _mirrored_surface(model.sdf, spacing)
    tm = trimesh.Trimesh(v, f, process=False)
    tm.update_faces(tm.nondegenerate_faces())
    tm.remove_unreferenced_vertices()
    parts = tm.split(only_watertight=False)
    if len(parts) > 1:
        tm = max(parts, key=lambda m: (len(m.faces), float(m.bounds[1][1])))
    if tm.volume < 0:
        tm.invert()
    v = np.asarray(tm.vertices, np.float64)
    # trimesh's split lists faces in an order that follows numpy's unstable, CPU-dependent sort:
    # put them in a canonical order before the smoothing sums face normals in face order
    f = _sorted_faces(np.asarray(tm.faces, np.int64))
    partner = _mirror_partners(v)
    v = _relax(v, f, model.sdf, partner)
    bv, bf = eyeballs()
    head = np.concatenate([np.zeros(len(v), bool), np.ones(len(bv), bool)])
    v, f, order = _canonical_order(np.concatenate([v, bv]), np.concatenate([f, bf + len(v)]))
    ball = head[order]
    _check_mirror(v, f)
    colors, regions = _paint(model, v, f, ball)
    v, f, colors, regions = _with_arms(v, f, colors, regions)
    return FrogBody(v.astype(np.float32), f.astype(np.int32), colors.astype(np.float32), model, regions)


def eyeballs() -> tuple[np.ndarray, np.ndarray]:
    """Both eyeballs: a sphere of radius EYE.radius at the left eye's centre meshed in rings round its
    gaze, three on the pupil's edge (`eyeball`: the edge is drawn along them, round in a close-up), and
    its mirror image (vertices (2n, 3) float64, faces (2f, 3) int64, outward winding)."""
    from .eyeball import ring_layout, ring_sphere

    unit, faces = ring_sphere(*ring_layout(EYE.pupil_deg, EYE.pupil_soft))
    g, lat, up = EYE.frame
    frame = np.stack([up, lat, g])  # the local x, y and pole (z) axes, right-handed: the faces stay outward
    left = (unit @ frame) * EYE.radius + np.asarray(EYE.center)
    right = left * np.array([-1.0, 1.0, 1.0])
    return np.concatenate([left, right]), np.concatenate([faces, faces[:, ::-1] + len(left)])


def _mirrored_surface(sdf, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """The zero level set of `sdf`, meshed on the frog's left (x >= 0) and mirrored.

    Marching cubes triangulates ambiguous cells by their corner values, which need not
    follow the mirror: meshing the whole grid left ~25 % of the edges without a mirror
    twin. Meshing the half x >= 0 (the plane x = 0 is a grid plane) and reflecting it
    gives a mesh that is symmetric vertex for vertex and edge for edge; the halves share
    the vertices that marching cubes puts on grid edges inside the plane (x is exactly 0
    there, computed from the same corner values on both sides)."""
    from skimage import measure

    xs = _grid(-0.7, 0.7, spacing)
    xs = xs[xs >= 0.0]  # starts at exactly 0.0
    ys = _grid(BOTTOM_Y - 0.02, 0.56, spacing)
    zs = _grid(-0.48, 0.52, spacing)
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    P = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    field_ = sdf(P).reshape(X.shape)
    field_[field_ == 0.0] = 1e-9  # no vertex exactly on a grid point: plane vertices come from plane edges
    verts, faces, _, _ = measure.marching_cubes(field_.astype(np.float64), level=0.0, spacing=(spacing,) * 3)
    verts = verts + np.array([xs[0], ys[0], zs[0]])
    verts, faces = _merge_exact(verts, faces)
    on_plane = verts[:, 0] == 0.0
    n = len(verts)
    # the mirror half: off-plane vertices get new ids, plane vertices are shared
    mirror_id = np.where(on_plane, np.arange(n), n + np.cumsum(~on_plane) - 1)
    mv = verts[~on_plane] * np.array([-1.0, 1.0, 1.0])
    mf = mirror_id[faces][:, ::-1]  # reflection reverses the winding
    v = np.concatenate([verts, mv])
    f = np.concatenate([faces, mf])
    # a triangle lying in the plane would meet its own reflection (a two-sided fin): drop both
    flat = on_plane[faces].all(axis=1)
    if flat.any():
        keep = np.concatenate([~flat, ~flat])
        f = f[keep]
    return v, f


def _merge_exact(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices at bit-identical positions merged (first occurrence kept), faces remapped."""
    _, first, inverse = np.unique(v, axis=0, return_index=True, return_inverse=True)
    order = np.sort(first)
    new_id = np.empty(len(first), np.int64)
    new_id[np.argsort(first)] = np.arange(len(first))
    return v[order], new_id[inverse.reshape(-1)][f]


def _check_mirror(v: np.ndarray, f: np.ndarray) -> None:
    """RuntimeError unless every vertex and every face has an exact mirror twin."""
    partner = _mirror_partners(v, tol=0.0)
    faces = {tuple(x) for x in np.sort(f, axis=1).tolist()}
    mirrored = np.sort(partner[f], axis=1)
    missing = sum(1 for x in mirrored.tolist() if tuple(x) not in faces)
    if missing:
        raise RuntimeError(f"frog body: {missing} faces without a mirror twin")


def _mirror_partners(v: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """For each vertex the index of its mirror image (x -> -x); itself on the plane x = 0."""
    d, j = cKDTree(v).query(v * np.array([-1.0, 1.0, 1.0]), workers=1)
    if (d > tol).any():
        raise RuntimeError(f"frog body: {int((d > tol).sum())} vertices without a mirror image")
    return j


def _symmetrize(v: np.ndarray, partner: np.ndarray) -> np.ndarray:
    out = 0.5 * (v + v[partner] * np.array([-1.0, 1.0, 1.0]))  # on the mirror plane: x = 0
    return out


def _relax(v: np.ndarray, f: np.ndarray, sdf, partner: np.ndarray) -> np.ndarray:
    """Smooth the marching-cubes surface: Taubin steps, then tangential Laplacian steps,
    each followed by a Newton projection back onto the zero level set of `sdf` (keeps the
    creases of the model); mirror symmetry is restored after every step."""
    import scipy.sparse as sp

    from runtime.mesh import vertex_normals

    nv = len(v)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    a = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(nv, nv)).tocsr()
    a = ((a + a.T) > 0).astype(np.float64)
    deg = np.asarray(a.sum(axis=1)).ravel()
    for _ in range(TAUBIN_ITERATIONS):
        for factor in (0.5, -0.53):
            v = v + factor * ((a @ v) / deg[:, None] - v)
        v = _symmetrize(v, partner)
    eps = 1e-4
    offs = np.eye(3) * eps
    for _ in range(RELAX_ITERATIONS):
        n = vertex_normals(v.astype(np.float32), f.astype(np.int32)).astype(np.float64)
        lap = (a @ v) / deg[:, None] - v
        lap -= np.einsum("ij,ij->i", lap, n)[:, None] * n
        v = v + 0.6 * lap
        for _ in range(2):
            d = sdf(v)
            g = np.stack([(sdf(v + o) - sdf(v - o)) / (2 * eps) for o in offs], axis=1)
            g2 = np.maximum(np.einsum("ij,ij->i", g, g), 1e-6)
            step = (d / g2)[:, None] * g
            # never jump far (gradient kinks at creases): at most a quarter grid step
            lim = 0.25 * SPACING
            ln = np.linalg.norm(step, axis=1, keepdims=True)
            v = v - step * np.minimum(1.0, lim / np.maximum(ln, 1e-12))
        v = _symmetrize(v, partner)
    return v


def _canonical_order(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sort vertices top-to-bottom (then z, x) and faces by their vertices: a stable, readable order.
    Returns (vertices, faces, key) with vertices = v[key]."""
    key = np.lexsort((np.round(v[:, 0], 6), np.round(v[:, 2], 6), -np.round(v[:, 1], 6)))
    inv = np.empty_like(key)
    inv[key] = np.arange(len(key))
    v2 = v[key]
    f2 = inv[f]
    return v2, _sorted_faces(f2), key


def _sorted_faces(f: np.ndarray) -> np.ndarray:
    """Each face rotated so its smallest index comes first (keeps winding), then the faces sorted."""
    r = np.argmin(f, axis=1)
    f = np.stack([f[np.arange(len(f)), (r + k) % 3] for k in range(3)], axis=1)
    return f[np.lexsort((f[:, 2], f[:, 1], f[:, 0]))]


# ----------------------------------------------------------------------------- colours
# The palette is designed as display (sRGB-encoded) colours and blended as a painter mixes them;
# `_paint` stores the result as linear light, which is what glTF's COLOR_0 holds (a viewer, and
# our renderer, encode it to sRGB once for the screen).

SKIN = np.array([0.33, 0.66, 0.2])
SKIN_DARK = np.array([0.2, 0.47, 0.14])
BELLY = np.array([0.86, 0.9, 0.58])
LIP = np.array([0.2, 0.42, 0.13])
MOUTH_LINE = np.array([0.1, 0.06, 0.05])
MOUTH_IN = np.array([0.78, 0.33, 0.38])
WHITE = np.array([0.97, 0.97, 0.94])
PUPIL = np.array([0.03, 0.03, 0.05])
LID_EDGE = np.array([0.16, 0.38, 0.11])
NOSTRIL_C = np.array([0.03, 0.05, 0.03])
BLUSH = np.array([0.93, 0.56, 0.5])
LID_MATTE = 0.85  # how much of the specular the lids lose
SOCKET = np.array([0.14, 0.33, 0.1])   # the skin in the lid's shade: a wide-open or pulled lid shows no black ring


def _paint(model: _Model, v: np.ndarray, f: np.ndarray, ball: np.ndarray) -> tuple[np.ndarray, dict]:
    """Per-vertex RGBA (V, 4), linear light (the palette blended as designed, in sRGB, then converted),
    and region fields; `ball` (V,) marks the eyeball vertices."""
    from runtime.mesh import vertex_normals

    n = vertex_normals(v.astype(np.float32), f.astype(np.int32)).astype(np.float64)
    e = EYE
    m = mirror(v)
    mn = n.copy()
    mn[:, 0] = np.where(v[:, 0] < 0, -n[:, 0], n[:, 0])
    rel = m - np.asarray(e.center)
    r = np.linalg.norm(rel, axis=1)
    u = rel / np.maximum(r, 1e-12)[:, None]
    ang_pole = np.degrees(np.arccos(np.clip(dot3(u, e.pole), -1, 1)))

    # skin: darker on top and back, lighter belly/throat in front below the mouth
    top = smoothstep(-0.1, 0.45, v[:, 1]) * smoothstep(-0.2, 0.7, n[:, 1])
    col = SKIN[None] * (1 - 0.55 * top[:, None]) + SKIN_DARK[None] * (0.55 * top[:, None])
    back = smoothstep(0.05, -0.35, v[:, 2])
    col = col * (1 - 0.25 * back[:, None]) + SKIN_DARK[None] * 0.25 * back[:, None]
    depth, vert, along, t = model._mouth_frame(v)
    below_mouth = smoothstep(-0.05, -0.13, vert) * smoothstep(-0.35, 0.1, v[:, 2] + 0.25 * n[:, 2])
    belly = below_mouth * smoothstep(-0.15, 0.35, n[:, 2] - 0.4 * n[:, 1]) * smoothstep(0.5, 0.3, np.abs(v[:, 0]))
    col = col * (1 - belly[:, None]) + BELLY[None] * belly[:, None]
    # blush on the cheeks
    blush = np.exp(-np.sum(((m - np.array([0.37, 0.02, 0.24])) / np.array([0.07, 0.05, 0.07])) ** 2, axis=1))
    col = col * (1 - 0.35 * blush[:, None]) + BLUSH[None] * 0.35 * blush[:, None]

    # lips: a darker roll along the mouth; groove walls: a dark mouth line, the pink inside deeper
    near = (np.abs(vert) < 0.075) & (np.abs(depth) < 0.14) & (t < 0.999)
    lip = near * smoothstep(0.07, 0.035, np.abs(vert)) * smoothstep(-0.05, 0.0, depth)
    col = col * (1 - 0.6 * lip[:, None]) + LIP[None] * 0.6 * lip[:, None]
    groove = np.full(len(v), 1.0)
    nm = model._near_mouth(v)
    groove[nm] = model.lips_groove(v[nm])[1]
    in_groove = smoothstep(0.007, 0.001, groove)
    line = near * in_groove * smoothstep(0.0, 0.01, depth)
    mouth_in = near * in_groove * smoothstep(0.045, 0.075, depth)
    col = col * (1 - line[:, None]) + MOUTH_LINE[None] * line[:, None]
    col = col * (1 - mouth_in[:, None]) + MOUTH_IN[None] * mouth_in[:, None]

    # eyes: the eyeballs are white with a pupil and a highlight; the lid margins darker, the socket
    # (seen in the gap between lid and ball) dark
    gaze = e.gaze_dir
    ang_gaze = np.degrees(np.arccos(np.clip(dot3(u, gaze), -1, 1)))
    white = ball.astype(np.float64)
    col = col * (1 - white[:, None]) + WHITE[None] * white[:, None]
    pupil = white * smoothstep(e.pupil_deg + e.pupil_soft, e.pupil_deg - e.pupil_soft, ang_gaze)
    col = col * (1 - pupil[:, None]) + PUPIL[None] * pupil[:, None]
    outward = _unit(np.cross([0.0, 1.0, 0.0], gaze))  # toward +x for the left eye
    upw = _unit(np.cross(gaze, outward))
    a = np.radians(e.pupil_deg * 0.5)
    hdir = _unit(gaze * np.cos(a) + np.sin(a) * _unit(e.highlight_offset[0] * outward + e.highlight_offset[1] * upw))
    ang_h = np.degrees(np.arccos(np.clip(dot3(u, hdir), -1, 1)))
    hl = white * smoothstep(e.highlight_deg + 2.0, e.highlight_deg - 2.0, ang_h)
    col = col * (1 - hl[:, None]) + WHITE[None] * hl[:, None]
    head = ~ball
    socket = head * smoothstep(e.socket + 0.012, e.socket + 0.002, r)
    col = col * (1 - socket[:, None]) + SOCKET[None] * socket[:, None]
    rim = head * smoothstep(e.lid_radius + 0.012, e.lid_radius - 0.004, r) * smoothstep(e.socket + 0.004, e.socket + 0.014, r)
    col = col * (1 - 0.6 * rim[:, None]) + LID_EDGE[None] * 0.6 * rim[:, None]
    # nostrils
    dn = model.nostril_sdf(v)
    nos = smoothstep(0.02, 0.0, dn)
    col = col * (1 - nos[:, None]) + NOSTRIL_C[None] * nos[:, None]

    from runtime.mesh import srgb_to_linear

    # alpha is the renderer's specular mask: the lid skin is matte, since a shut lid is its skin stretched
    # over the ball in long thin triangles, whose hard highlight broke into streaks
    gloss = 1.0 - LID_MATTE * head * smoothstep(e.lid_radius + 0.035, e.lid_radius + 0.01, r)
    gloss = gloss * (1.0 - LID_MATTE * nos)  # the inside of a nostril is a hole in shade, not wet skin
    rgba = np.concatenate([srgb_to_linear(np.clip(col, 0, 1)), gloss[:, None]], axis=1)
    regions = {
        "normals": n,
        "eye_r": r,
        "eye_ang_pole": ang_pole,
        "on_ball": ball,
        "mouth_depth": depth,
        "mouth_vert": vert,
        "mouth_t": t,
    }
    return rgba, regions


# ----------------------------------------------------------------------------- arms and hands
# Each arm with its hand is a piece of its own (meshed separately, appended after the head and the
# eyeballs, as the eyeballs are separate spheres): the head's vertex ids stay as they were, and a
# face motion cannot reach an arm (the material's surface distance to another component is
# infinite). The pose is a presenter's that keeps inside the bust's frame: the upper arm hangs from
# inside the shoulder, the elbow bent, the forearm forward and in, the hand in front of the belly,
# palm down, three fat frog fingers with round pads pointing toward the middle, the thumb up.


@dataclass(frozen=True)
class ArmDesign:
    shoulder: tuple = (0.6, -0.36, 0.0)      # the left arm's joints (x > 0); the shoulder is inside the body
    elbow: tuple = (0.665, -0.55, 0.15)
    wrist: tuple = (0.44, -0.5, 0.35)
    upper_r: tuple = (0.072, 0.062)          # capsule radii at its two ends
    fore_r: tuple = (0.058, 0.047)
    hand: tuple = (-0.93, 0.04, 0.27)        # the hand's direction from the wrist (toward the middle)
    back: tuple = (0.0, 0.35, 1.0)           # the back of the hand faces forward and a little up
    palm: tuple = (0.085, 0.034, 0.07)       # palm half length (along the hand), thickness, half width
    finger_deg: tuple = (-28.0, 0.0, 28.0)   # the three fingers fanned about the palm's normal
    finger_len: float = 0.1
    finger_r: float = 0.023
    pad_r: float = 0.028
    thumb: tuple = (-0.3, 0.9, 0.1)          # the thumb's direction (up and in)
    thumb_len: float = 0.075


ARM = ArmDesign()
ARM_SPACING = 0.0125


def _capsule(p: np.ndarray, a, b, ra: float, rb: float) -> np.ndarray:
    """Signed distance (approximate) to a capsule from a to b, its radius tapering from ra to rb."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    ab = b - a
    t = np.clip(((p - a) @ ab) / float(ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1) - (ra + (rb - ra) * t)


def hand_frame(arm: ArmDesign = ARM) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(palm centre, along: toward the fingertips, normal: the back of the hand, side) of the left hand."""
    along = _unit(arm.hand)
    normal = _unit(np.cross(np.cross(along, arm.back), along))  # the back of the hand, square to it
    side = np.cross(normal, along)
    centre = np.asarray(arm.wrist) + along * (arm.palm[0] * 0.85)
    return centre, along, normal, side


def finger_tips(arm: ArmDesign = ARM) -> tuple[np.ndarray, np.ndarray]:
    """(fingers (3, 3) pad centres, thumb (3,) pad centre) of the left hand."""
    c, along, normal, side = hand_frame(arm)
    tips = []
    for deg in arm.finger_deg:
        a = np.radians(deg)
        d = np.cos(a) * along + np.sin(a) * side
        tips.append(c + d * (arm.palm[0] * 0.6 + arm.finger_len))
    thumb = c - along * arm.palm[0] * 0.2 + _unit(arm.thumb) * (arm.palm[2] * 0.5 + arm.thumb_len)
    return np.array(tips), thumb


def arm_sdf(p: np.ndarray, arm: ArmDesign = ARM) -> np.ndarray:
    """Both arms (folded onto the left): upper arm, forearm, palm, three fingers with pads, thumb."""
    m = mirror(np.atleast_2d(p))
    d = _capsule(m, arm.shoulder, arm.elbow, *arm.upper_r)
    d = smin(d, _capsule(m, arm.elbow, arm.wrist, *arm.fore_r), 0.03)
    c, along, normal, side = hand_frame(arm)
    q = m - c
    local = np.stack([q @ along, q @ normal, q @ side], axis=1)
    palm = ellipsoid(local, (0.0, 0.0, 0.0), arm.palm)
    d = smin(d, palm, 0.035)
    tips, thumb = finger_tips(arm)
    for tip in tips:
        root = c + (tip - c) * 0.3
        f = smin(_capsule(m, root, tip, arm.finger_r, arm.finger_r * 0.9), sphere(m, tip, arm.pad_r), 0.012)
        d = smin(d, f, 0.018)
    root = c - along * arm.palm[0] * 0.2
    t = smin(_capsule(m, root, thumb, arm.finger_r * 1.05, arm.finger_r * 0.95), sphere(m, thumb, arm.pad_r * 0.9),
             0.01)
    return smin(d, t, 0.02)


def arms() -> tuple[np.ndarray, np.ndarray]:
    """Both arms with their hands: the left meshed with marching cubes and smoothed as the head is,
    the right its mirror image (vertices (2n, 3) float64, faces (2f, 3) int64, outward winding,
    each in the canonical order of `_canonical_order`)."""
    import trimesh
    from skimage import measure

    tips, thumb = finger_tips()
    pts = np.concatenate([np.array([ARM.shoulder, ARM.elbow, ARM.wrist]), tips, thumb[None]])
    lo, hi = pts.min(axis=0) - 0.1, pts.max(axis=0) + 0.1
    h = ARM_SPACING
    xs, ys, zs = (np.arange(np.floor(a / h), np.ceil(b / h) + 1) * h for a, b in zip(lo, hi))
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    grid = arm_sdf(np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)).reshape(X.shape)
    grid[grid == 0.0] = 1e-9
    v, f, _, _ = measure.marching_cubes(grid, level=0.0, spacing=(h,) * 3)
    v = v + np.array([xs[0], ys[0], zs[0]])
    v, f = _merge_exact(v, f)
    tm = trimesh.Trimesh(v, f, process=False)
    tm.update_faces(tm.nondegenerate_faces())
    tm.remove_unreferenced_vertices()
    if tm.volume < 0:
        tm.invert()
    v, f = np.asarray(tm.vertices, np.float64), _sorted_faces(np.asarray(tm.faces, np.int64))
    n = len(v)
    both_v = np.concatenate([v, v * np.array([-1.0, 1.0, 1.0])])
    both_f = np.concatenate([f, f[:, ::-1] + n])
    partner = np.concatenate([np.arange(n) + n, np.arange(n)])
    both_v = _relax(both_v, both_f, arm_sdf, partner)
    both_v, both_f, _ = _canonical_order(both_v, both_f)
    return both_v, both_f


# The arms' paint spans at most 0.25 in every linear channel: a level of detail decimates a piece
# painted with more contrast only where it is large (`runtime.lod.kept_whole`); kept whole, the two
# arms' 13,200 triangles would push the Frog's level 1 past the software renderer's 30,000.
PALM = np.array([0.58, 0.78, 0.48])    # a lighter, yellower green than the skin (the belly's, toned to it)
PAD = np.array([0.6, 0.8, 0.52])


def _paint_arms(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Per-vertex RGBA of the arms, linear light: the skin a little darker on top and at the back, the
    palm (the inside of the hand) and the finger pads lighter (see PALM: a span the level of detail
    may decimate)."""
    from runtime.mesh import srgb_to_linear, vertex_normals

    n = vertex_normals(v.astype(np.float32), f.astype(np.int32)).astype(np.float64)
    m = mirror(v)
    mn = np.where(v[:, :1] < 0, n * np.array([-1.0, 1.0, 1.0]), n)  # the normals folded onto the left
    top = smoothstep(-0.2, 0.8, n[:, 1])
    col = SKIN[None] * (1 - 0.1 * top[:, None]) + SKIN_DARK[None] * (0.1 * top[:, None])
    back = smoothstep(0.05, -0.2, m[:, 2])
    col = col * (1 - 0.1 * back[:, None]) + SKIN_DARK[None] * 0.1 * back[:, None]
    c, along, normal, side = hand_frame()
    on_hand = smoothstep(-0.02, 0.02, (m - np.asarray(ARM.wrist)) @ along)
    palm = on_hand * smoothstep(0.1, -0.5, mn @ normal)
    col = col * (1 - palm[:, None]) + PALM[None] * palm[:, None]
    tips, thumb = finger_tips()
    dpad = np.min(np.linalg.norm(m[:, None, :] - np.concatenate([tips, thumb[None]])[None], axis=2), axis=1)
    pad = smoothstep(ARM.pad_r + 0.012, ARM.pad_r - 0.004, dpad)
    col = col * (1 - pad[:, None]) + PAD[None] * pad[:, None]
    return np.concatenate([srgb_to_linear(np.clip(col, 0, 1)), np.ones((len(v), 1))], axis=1)


def _with_arms(v: np.ndarray, f: np.ndarray, colors: np.ndarray, regions: dict):
    """The head and eyeballs with the arms appended after them (their vertex ids unchanged); the
    region fields extended (`on_arm` marks the arms' vertices)."""
    from runtime.mesh import vertex_normals

    av, af = arms()
    n0 = len(v)
    v2 = np.concatenate([v, av])
    f2 = np.concatenate([f, af + n0])
    _check_mirror(v2, f2)
    out = {}
    for key, val in regions.items():
        pad = np.zeros((len(av),) + val.shape[1:], val.dtype)
        if key == "normals":
            pad = vertex_normals(av.astype(np.float32), af.astype(np.int32)).astype(np.float64)
        elif val.dtype != bool:
            pad = np.full((len(av),) + val.shape[1:], np.inf)
        out[key] = np.concatenate([val, pad])
    out["on_arm"] = np.concatenate([np.zeros(n0, bool), np.ones(len(av), bool)])
    return v2, f2, np.concatenate([colors, _paint_arms(av, af)]), out
