"""The evolutionary operators (§6.2): random generation with shape priors, mutation, mating.

Every operator takes a numpy ``Generator`` and returns ``(genome, params)``; ``params``
is the JSON-able record of what it did (shape prior, qualities, radii, weights), which
the session stores as provenance — it is not part of the genome.

Magnitudes are relative to the mesh's bounding-box diagonal d_max, so a rig of any
size behaves alike.

**random** draws one of the shape priors at fixed probabilities (``SHAPES``):
``mirror`` 20 % (the paper's "20 % horizontally symmetric": a free motion made mirror-
symmetric, one end the mirror image of the other), ``free`` 25 % (independent
translations), ``lift`` 15 % (the whole line moves by one vector), ``bulge`` 15 % (open
line: the middle moves, the ends stay; closed line: every main point moves away from or
towards the line's centre by the same amount), ``pull`` 15 % (one end, or one main point
of a closed line, moves; the rest stay), ``twist`` 10 % (a rigid rotation of the whole
line about its chord, or for closed lines about its plane normal, pivoting on its
centre; a closed line round a cap of a ball — an eye's rim, `rim_frame` — turns about its
longest axis through the ball's centre instead, so it rolls over the ball as a lid does, by up to
the opening's height). Sizes are log-uniform in [1.5 %, 10 %] of d_max; twists turn 0.1–0.5 rad.

**How many random motions are symmetric.** The paper's "20 % horizontally symmetric" is
the ``mirror`` prior. On a line that is its own mirror image other priors are exactly
symmetric too: an open line's ``twist`` (about its chord, which the mirror maps onto
itself, pivoting on its centre, on the plane) and a closed line's ``bulge`` (radial from
its centre). So 30 % of an open line's random motions are symmetric (mirror + twist) and
35 % of a closed line's (mirror + bulge). Measured on the test head, 4,000 draws each:
30.5 % on the mouth, 35.0 % on a closed ring round the head, and 31.1 % / 35.6 % within
5 % of their size (a few lifts and bulges, pulls by chance nearly in the plane). We keep
the paper's 20 % for the mirror prior itself rather than lower it to make the total 20 %.

**Mirror plane.** With ``symmetry`` from the rig, a line that maps onto itself under
that mirror (its main points land on main points) is symmetrised in the rig's plane —
so a lip's two corners move as mirror images. A line that does not (a left brow) is
symmetrised in its own plane: through the middle of its chord (closed lines: of main
points 1 and 3), normal to it.

**mutate** takes a quality q ∈ [0, 1] per main point. The step radius is drawn from a
normal distribution with mean ``MUTATE_RADIUS·(1 − q)²·d_max`` (sd a quarter of the mean,
folded to ≥ 0) and the new endpoint is uniform on the sphere of that radius around the
old one; rigid paths also move ω by a rotation vector drawn the same way, whose mean
angle is the translation step divided by half the line's length (so the rotation moves
the line's ends about as far as the translation does; at most ``MUTATE_ANGLE`` radians),
and the pivot by half the translation step.
q = 1 pins a main point exactly. ``quality_for_radius`` inverts the mean for a caller
who knows how far it wants to move. Optionally (``link=``) the mutated points share one
direction ("linked": the whole line varies together) or step as mirror images
("mirrored": a symmetric motion stays symmetric); each point's step is still uniform on
its sphere — only the correlation between points changes. Linked points share the
direction and the radius's normal draw z (radius_j = |m_j·(1 + z/4)|, m_j each point's own
mean): with equal qualities they step by one radius, with unequal ones each point's step
still follows its own quality.

**mate** interpolates two or more parents with random convex weights (uniform on the
simplex, Dirichlet(1, …, 1)) — "randomly weighted interpolation between the main paths"
(§6.2). Two readings, both kept:

- ``weights="per_point"`` (the default): every main point draws its own weights, so the
  child's left end is a random blend of the parents' left ends, its right end an
  independent blend of their right ends — an animator mates "the one with the good left
  end" with "the one with the good right end" and may get both.
- ``weights="shared"``: one weight per parent applied to all its main-point paths: the
  child lies "between" its parents as a whole, and parents of one kind give a child of
  that kind (two lifts a lift, two symmetric motions a symmetric one, two twists a twist).

A main point is rigid in the child if it is in any parent; translations then count as
ω = 0 pivoting on their own main vertex.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import libm
from .errors import EvolutionError
from .genome import Genome, LineGeometry, MainPath

__all__ = [
    "MATE_WEIGHTS",
    "MUTATE_ANGLE",
    "MUTATE_RADIUS",
    "SHAPES",
    "LineFrame",
    "mate",
    "mirror_symmetric",
    "mutate",
    "quality_for_radius",
    "random_genome",
    "rim_frame",
    "weighted_sum",
]

SHAPES: dict[str, float] = {"mirror": 0.20, "free": 0.25, "lift": 0.15, "bulge": 0.15, "pull": 0.15, "twist": 0.10}
SIZE_RANGE = (0.015, 0.10)  # × d_max, log-uniform
TWIST_RANGE = (0.1, 0.5)  # radians
MUTATE_RADIUS = 0.12  # × d_max at q = 0
MUTATE_ANGLE = 0.6  # radians, the largest mean rotation step


@dataclass(eq=False)
class LineFrame:
    """What the operators need of a line: its geometry, S, and its mirror plane and pairs.

    normal, origin : the mirror plane (unit normal, a point on it), mesh units
    pairs          : (k,) int, the main point each main point mirrors onto
    """

    geometry: LineGeometry
    samples: int
    normal: np.ndarray
    origin: np.ndarray
    pairs: np.ndarray
    rig_plane: bool
    ball: np.ndarray | None = None  # the centre of the part a rim surrounds (`enclosed_part`), if any

    @classmethod
    def of(cls, mesh, line, samples: int, symmetry: dict | None = None) -> LineFrame:
        geo = LineGeometry.of(mesh, line)
        main = geo.main_rest
        plane = rig_mirror(main, symmetry, geo.d_max)
        ball = enclosed_part(mesh, line, geo.rest) if line.closed else None
        if plane is not None:
            return cls(geo, samples, *plane, True, ball)
        a, b = (main[0], main[-1]) if not line.closed else (main[1], main[3])
        chord = b - a
        length = libm.norm3(chord)
        normal = chord / length if length > 0 else np.array([1.0, 0.0, 0.0])
        origin = 0.5 * (a + b)
        k = len(main)
        pairs = np.arange(k)[::-1].copy() if not line.closed else np.array([0, 3, 2, 1])
        return cls(geo, samples, normal, origin, pairs, False, ball)

    @property
    def d_max(self) -> float:
        return self.geometry.d_max

    @property
    def k(self) -> int:
        return self.geometry.line.n_main


def rig_mirror(main: np.ndarray, symmetry: dict | None, d_max: float):
    """(normal, origin, pairs) of the rig's mirror plane when it maps the main points (k, 3) onto
    each other, else None (no symmetry, or points that do not pair)."""
    if not symmetry:
        return None
    normal = np.eye(3)["xyz".index(symmetry["axis"])]
    origin = normal * float(symmetry.get("center", 0.0))
    pairs = _pairs(main, normal, origin, d_max)
    return None if pairs is None else (normal, origin, pairs)


def _pairs(main: np.ndarray, normal: np.ndarray, origin: np.ndarray, d_max: float) -> np.ndarray | None:
    mirrored = main - 2.0 * libm.dot3(main - origin, normal)[:, None] * normal
    d = libm.norm3(mirrored[:, None] - main[None])
    pairs = d.argmin(axis=1)
    if d[np.arange(len(main)), pairs].max() > 1e-3 * d_max or not np.array_equal(pairs[pairs], np.arange(len(main))):
        return None
    return pairs


def _unit(rng: np.random.Generator, n: int = 1) -> np.ndarray:
    u = rng.normal(size=(n, 3))
    return u / libm.norm3(u)[:, None]


def _size(rng: np.random.Generator, frame: LineFrame) -> float:
    lo, hi = libm.log(SIZE_RANGE[0]), libm.log(SIZE_RANGE[1])
    return float(libm.exp(rng.uniform(lo, hi)) * frame.d_max)


def mirror_symmetric(genome: Genome, frame: LineFrame) -> Genome:
    """The genome made symmetric in the frame's plane: paired points mirror the first of each pair,
    self-paired points are averaged with their own mirror image."""
    paths = list(genome.paths)
    n, o = frame.normal, frame.origin
    for k, j in enumerate(frame.pairs.tolist()):
        if j > k:
            paths[j] = paths[k].mirrored(n, o)
        elif j == k:
            p, m = paths[k], paths[k].mirrored(n, o)
            if p.kind == "translation":
                paths[k] = MainPath("translation", 0.5 * (np.array(p.T) + m.T))
            else:
                paths[k] = MainPath("rigid", 0.5 * (np.array(p.T) + m.T), 0.5 * (np.array(p.omega) + m.omega),
                                    0.5 * (np.array(p.pivot) + m.pivot))
    return genome.with_paths(paths)


def random_genome(frame: LineFrame, rng: np.random.Generator, shape: str | None = None) -> tuple[Genome, dict]:
    """A new genome from a shape prior (drawn with the SHAPES probabilities unless `shape` is given)."""
    names = list(SHAPES)
    if shape is None:
        shape = names[int(rng.choice(len(names), p=np.array(list(SHAPES.values()))))]
    if shape not in SHAPES:
        raise EvolutionError(f"random: unknown shape prior {shape!r} (expected one of {', '.join(names)})")
    k = frame.k
    line = frame.geometry.line
    main = frame.geometry.main_rest
    zero = MainPath()
    size = _size(rng, frame)
    params: dict = {"shape": shape, "size": size / frame.d_max}
    if shape in ("free", "mirror"):
        sizes = np.array([_size(rng, frame) for _ in range(k)])
        paths = [MainPath("translation", s * u) for s, u in zip(sizes, _unit(rng, k))]
        params["size"] = float(sizes.mean() / frame.d_max)
    elif shape == "lift":
        paths = [MainPath("translation", size * _unit(rng)[0])] * k
    elif shape == "bulge":
        if line.closed:
            centre = main.mean(axis=0)
            sign = 1.0 if rng.random() < 0.5 else -1.0
            radial = main - centre
            radial /= np.maximum(libm.norm3(radial), 1e-30)[:, None]
            paths = [MainPath("translation", sign * size * r) for r in radial]
        else:
            paths = [zero, MainPath("translation", size * _unit(rng)[0]), zero]
    elif shape == "pull":
        ends = [0, k - 1] if not line.closed else list(range(k))
        which = int(ends[int(rng.integers(len(ends)))])
        paths = [MainPath("translation", size * _unit(rng)[0]) if j == which else zero for j in range(k)]
        params["point"] = which
    else:  # twist
        rim = rim_frame(frame) if line.closed else None
        if rim is not None:  # a rim round a cap of a ball rolls over the ball, like a lid
            axis, pivot, span = rim
        elif line.closed:
            centred = main - main.mean(axis=0)
            # the best-fit plane's normal, computed without LAPACK; LAPACK's SVD only picks its sign
            # (the sign the recorded sessions were made with; a sign does not depend on rounding)
            axis = libm.smallest_axis(main)
            if libm.dot3(axis, np.linalg.svd(centred)[2][-1]) < 0.0:
                axis = -axis
        else:
            axis = main[-1] - main[0]
        axis = axis / max(libm.norm3(axis), 1e-30)
        angle = rng.uniform(*TWIST_RANGE) * (1.0 if rng.random() < 0.5 else -1.0)
        if rim is None:
            pivot = main.mean(axis=0)
        else:  # a lid rolls by up to the height of its opening on the ball (the same share of it)
            angle = angle / TWIST_RANGE[1] * span
        paths = [MainPath("rigid", (0.0, 0.0, 0.0), angle * axis, pivot)] * k
        params.update(angle=float(angle))
    genome = Genome(line.name, tuple(paths), frame.samples)
    if shape == "mirror":
        genome = mirror_symmetric(genome, frame)
        params["plane"] = "rig" if frame.rig_plane else "line"
    return genome, params


RIM_BULGE = 0.12  # a closed line this far off its plane (RMS, × its in-plane radius) may be a rim
RIM_FIT = 0.05  # ... if it lies on a sphere within this (RMS, × the radius)
RIM_CENTRE = 0.3  # ... whose centre stands this far behind or before its plane (× its in-plane radius)


def _bulges(rest: np.ndarray) -> tuple[bool, np.ndarray, np.ndarray, float]:
    """(whether a closed line bulges off its plane like a rim round a cap, sd, axes, in-plane radius)."""
    sd, axes = libm.principal_axes(rest)
    radius = float(np.sqrt(sd[1] ** 2 + sd[2] ** 2))
    return bool(radius > 0.0 and sd[0] >= RIM_BULGE * radius), sd, axes, radius


def enclosed_part(mesh, line, rest: np.ndarray) -> np.ndarray | None:
    """The centre (mean of its vertices, exactly rounded) of another part of the mesh that a rim
    surrounds — an eyeball in its socket, seen through the lid's opening: its centre lies on the
    rim's axis (within a tenth of the rim's radius of the normal through the rim's middle) and
    within two radii of it. None for a line that is not a rim or surrounds no part."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rim, sd, axes, radius = _bulges(rest)
    if not rim:
        return None
    e = mesh.edges
    n = mesh.n_vertices
    labels = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)),
                                  directed=False)[1]
    own = set(labels[np.asarray(line.vertices)].tolist())
    mid = rest.mean(axis=0)
    best = None
    v = mesh.vertices
    for lab in sorted(set(labels.tolist()) - own):
        ids = np.flatnonzero(labels == lab)
        pts = v[ids].astype(np.float64)
        c = np.array([math.fsum(pts[:, k].tolist()) / len(ids) for k in range(3)])
        rel = c - mid
        along = float(libm.dot3(rel, axes[0]))
        off = float(libm.norm3(rel - along * axes[0]))
        if off <= 0.1 * radius and abs(along) <= 2.0 * radius and (best is None or abs(along) < best[0]):
            best = (abs(along), c)
    return None if best is None else best[1]


def rim_frame(frame: LineFrame) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(axis, pivot, span) of a closed line's twist when it is a rim round a cap of a ball (an
    eyelid's opening: it bulges off its plane and lies on a sphere whose centre is well off that
    plane): the rim's longest axis through the sphere's centre, so a turn rolls the rim over the
    ball on arcs, as a lid slides over an eyeball, and the angle the opening spans across that axis
    (radians, seen from the centre: how far a lid may roll). None for a line that is nearly flat (a
    great circle of the ball, a ring round the head, the lips): those turn about their plane's normal."""
    rest = frame.geometry.rest
    rim, sd, axes, radius = _bulges(rest)
    if not rim:
        return None
    centre, r, residual = libm.fit_sphere(rest)
    behind = abs(float(libm.dot3(centre - rest.mean(axis=0), axes[0])))
    if not (r > 0.0 and residual <= RIM_FIT * r and behind >= RIM_CENTRE * radius):
        return None
    if frame.ball is not None:  # the ball it surrounds: its centre, not the rim's own sphere's
        centre = frame.ball
        r = float(libm.norm3(rest - centre).mean())
    across = libm.dot3(rest - centre, axes[1])
    span = math.asin(min(float(across.max()) / r, 1.0)) - math.asin(max(float(across.min()) / r, -1.0))
    return axes[2], centre, span


def quality_for_radius(radius: float, d_max: float) -> float:
    """The quality q whose mean mutation radius is `radius` (mesh units); 1 for radius 0."""
    return float(np.clip(1.0 - np.sqrt(max(radius, 0.0) / (MUTATE_RADIUS * d_max)), 0.0, 1.0))


def _directions(k: int, link: str | None, frame: LineFrame, rng: np.random.Generator) -> np.ndarray:
    """(k, 3) unit step directions: independent, one shared, or mirror images across the plane."""
    u = _unit(rng, k)
    if link == "linked":
        u[:] = u[0]
    elif link == "mirrored":
        n = frame.normal
        for j, partner in enumerate(frame.pairs.tolist()):
            if partner > j:
                u[partner] = u[j] - 2.0 * libm.dot3(u[j], n) * n
            elif partner == j:  # a point on the mirror plane stays on it
                v = u[j] - libm.dot3(u[j], n) * n
                u[j] = v / max(libm.norm3(v), 1e-30)
    elif link is not None:
        raise EvolutionError(f"mutate: link must be None, 'linked' or 'mirrored', got {link!r}")
    return u


def mutate(
    genome: Genome, qualities, frame: LineFrame, rng: np.random.Generator, link: str | None = None
) -> tuple[Genome, dict]:
    """A mutant of `genome`; qualities (k,) in [0, 1], one per main point (a scalar applies to all).

    link: None — each main point steps in its own uniform direction; "linked" — all
    mutated points step in one uniform direction (the whole line varies together);
    "mirrored" — paired points step as mirror images in the frame's plane and points on
    the plane stay on it (a symmetric motion stays symmetric; each pair shares a radius).
    """
    k = len(genome.paths)
    q = np.broadcast_to(np.asarray(qualities, np.float64), (k,)).copy()
    if not np.all((q >= 0.0) & (q <= 1.0)):
        raise EvolutionError(f"mutate: qualities must lie in [0, 1], got {q.tolist()}")
    dirs = _directions(k, link, frame, rng)
    spread = (1.0 - q) ** 2
    means = [MUTATE_RADIUS * sp * frame.d_max for sp in spread]
    # one standard normal z per moving point, in order: the draws rng.normal(m, m/4) = m + (m/4)·z made before
    z = [float(rng.standard_normal()) if m > 0.0 else 0.0 for m in means]
    if link == "linked":  # one shared draw: the points step alike, each by its own quality's mean
        moving = [j for j, m in enumerate(means) if m > 0.0]
        if moving:
            z = [z[moving[0]]] * k
    radii = np.array([abs(m + 0.25 * m * zj) if m > 0.0 else 0.0 for m, zj in zip(means, z)])
    if link == "mirrored":
        for j, partner in enumerate(frame.pairs.tolist()):
            if partner > j:
                radii[partner] = radii[j] if q[partner] < 1.0 else 0.0
    lever = max(0.5 * frame.geometry.line.length, 1e-9 * frame.d_max)
    # rotation and pivot steps: shared by all points when linked, else one per point
    w_dirs = _directions(k, "linked" if link == "linked" else None, frame, rng)
    c_dirs = _directions(k, "linked" if link == "linked" else None, frame, rng)
    w_scale = abs(rng.normal(1.0, 0.25))
    paths = []
    for j, p in enumerate(genome.paths):
        if q[j] >= 1.0:
            radii[j] = 0.0
            paths.append(p)
            continue
        T = np.array(p.T) + radii[j] * dirs[j]
        if p.kind == "translation":
            paths.append(MainPath("translation", T))
        else:
            angle = min(MUTATE_RADIUS * spread[j] * frame.d_max / lever, MUTATE_ANGLE)
            omega = np.array(p.omega) + w_scale * angle * w_dirs[j]
            pivot = np.array(p.pivot) + 0.5 * radii[j] * c_dirs[j]
            paths.append(MainPath("rigid", T, omega, pivot))
    params = {"qualities": q.tolist(), "radii": (radii / frame.d_max).tolist()}
    if link:
        params["link"] = link
    return genome.with_paths(paths), params


MATE_WEIGHTS = ("per_point", "shared")


def weighted_sum(weights: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Σ_p weights[p]·rows[p] (rows (P, D)), added in parent order (not BLAS: the same bits on every CPU)."""
    out = weights[0] * rows[0]
    for p in range(1, len(weights)):
        out = out + weights[p] * rows[p]
    return out


def mate(
    parents: list[Genome], frame: LineFrame, rng: np.random.Generator, weights: str = "per_point"
) -> tuple[Genome, dict]:
    """A child of two or more parents: a random convex combination of their main-point paths.

    weights: "per_point" — each main point its own Dirichlet(1) weights over the parents;
    "shared" — one Dirichlet(1) weight per parent for all main points. ``params["weights"]``
    is (k, P) per point, or (P,) shared.
    """
    if len(parents) < 2:
        raise EvolutionError(f"mate: needs at least 2 parents, got {len(parents)}")
    if weights not in MATE_WEIGHTS:
        raise EvolutionError(f"mate: weights must be 'per_point' or 'shared', got {weights!r}")
    k = len(parents[0].paths)
    if any(len(g.paths) != k or g.line != parents[0].line for g in parents):
        raise EvolutionError("mate: parents must be genomes of the same line")
    main = frame.geometry.main_rest
    if weights == "shared":
        w = np.broadcast_to(rng.dirichlet(np.ones(len(parents))), (k, len(parents)))
    else:
        w = rng.dirichlet(np.ones(len(parents)), size=k)  # (k, P)
    paths = []
    for j in range(k):
        ps = [g.paths[j] for g in parents]
        y = np.stack([p.params(main[j]) for p in ps])  # (P, 9)
        mix = weighted_sum(w[j], y)
        if any(p.kind == "rigid" for p in ps):
            paths.append(MainPath("rigid", mix[0:3], mix[3:6], mix[6:9]))
        else:
            paths.append(MainPath("translation", mix[0:3]))
    samples = parents[0].samples
    record = w[0] if weights == "shared" else w
    return Genome(parents[0].line, tuple(paths), samples), {"weights": record.round(12).tolist(), "mode": weights}
