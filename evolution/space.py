"""Search spaces beyond the paper's "ad hoc genome": one Basic Motion over several Active
Lines, material parameters as genes, and a fall-off the genome can shape.

The paper evolves one line at a time with a material the animator sets by hand, and names
both as its limits (§8). A `MotionSpace` is the search space of one motion:

- **Several lines, one material.** The data points of the material function (eq. 6–8)
  are the vertices of all the motion's lines together, so a smile moves both lips and a
  cheek with one Shepard interpolation over their union. A vertex on two lines (the
  mouth corners, where both lips meet) is one data point; its main point is one *slot*
  of the genome, shared by both lines, so the lines cannot tear apart there. The genome
  is one path per slot: 3 per open line, 4 per closed one, minus the shared ones.
- **Material genes.** e, µ and inner are genes of each motion, mutated and mated like the
  paths, inside the bounds the rig sets (``[genes]`` in rig.toml, below). Precomputing
  the material costs 5 ms to 1.2 s per (line set, e, µ) — far too much per individual —
  so e and µ take values on a fixed grid (`GeneBounds.grid`) and the precomputed
  kernels are cached: a search visits a few grid cells, each paid once. inner is free
  (it only changes the per-genome scales a_i).
- **Two-sided elasticity, the fall-off the genome shapes.** The paper's λ_i (eq. 8) falls
  off with the space distance r_i to a single radius R = e·d_max all round the line.
  Real motions are not round: a smile spreads far up into the cheek and hardly down to
  the chin; a lid moves over the eye and not the brow. Measured on a procedural smile
  (both lips, least squares over every genome of the form, ``bench/search_floor.py``),
  letting e, µ, inner be genes lowers the floor from 0.49 to 0.41, and splitting R in
  two, one radius on each side of the line, to 0.35. Other forms measured and not kept:
  a radius per main point (0.39), a second displacement per main point on a ring at R/3
  (0.39; both together 0.38), a Shepard exponent separate from the fall-off exponent
  (0.41). So the genes are (e_above, e_below, µ, inner): the side of a vertex x relative
  to data point i is the sign of (x − v_i)·b_i with b_i = n_i × t_i (surface normal ×
  line tangent at v_i), oriented so that b points up (+y, or the rig's ``[genes] up``
  axis) on average along an open line and outwards on a closed one.
  λ is then the paper's eq. (8) with R = e_side·d_max: still exactly c_i at the line
  points (w_i = 1, λ_i = 1 there), still zero beyond max(e_above, e_below)·d_max, and a
  motion is still one or two matrix products (one precomputed kernel per side).

rig.toml::

    [genes]                      # optional; without it the material is fixed (the paper)
    elasticity = [0.03, 0.3]     # bounds of e_above and e_below
    mu = [1.0, 6.0]
    inner = [0.0, 1.0]
    sides = true                 # two-sided elasticity (default true when [genes] is given)
    up = "y"                     # which way "above" is, for open lines

Operators (`random`, `mutate`, `mate`) call the per-line operators of
`evolution.operators` on the slots, so their shape priors, qualities and weights mean the
same as for one line; material genes are drawn uniformly on the grid by `random`, stepped
by one grid cell (each gene with probability ½·(1 − q̄)^½, q̄ the mean quality) by
`mutate`, and blended with the parents' shared weights by `mate`.
"""

from __future__ import annotations

import json
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from runtime.mesh import Mesh
from runtime.motion import BasicMotion

from . import libm
from .distances import LineDistances, line_distances
from .errors import EvolutionError
from .genome import Genome, MainPath
from .lines import line_from_rig
from .material import Material, MaterialParams
from .operators import LineFrame, mirror_symmetric, mutate, random_genome, rig_mirror, weighted_sum

__all__ = ["GeneBounds", "Genes", "MotionGenome", "MotionSpace", "load_genome", "space_from_rig"]

MOTION_VERSION = 2
E_STEPS = 10  # grid cells of e between its bounds (log-spaced)
MU_STEP = 0.5
KERNEL_CACHE = 24  # precomputed kernels kept per space, at most …
KERNEL_BYTES = 256 << 20  # … and about this much memory (the Frog's mouth and cheeks: ~90 MB a kernel)


@dataclass(frozen=True)
class Genes:
    """The material genes of one motion: e on each side of its lines, µ, inner."""

    elasticity: float
    elasticity_below: float
    mu: float
    inner: float

    def to_json(self) -> dict:
        return {"elasticity": self.elasticity, "elasticity_below": self.elasticity_below, "mu": self.mu,
                "inner": self.inner}

    @classmethod
    def from_json(cls, d: dict) -> "Genes":
        try:
            return cls(float(d["elasticity"]), float(d.get("elasticity_below", d["elasticity"])), float(d["mu"]),
                       float(d["inner"]))
        except (KeyError, TypeError, ValueError):
            raise EvolutionError(f"genome: bad material genes {d!r}") from None


@dataclass(frozen=True)
class GeneBounds:
    """Where the material genes may go: (lo, hi) per gene; lo == hi fixes a gene (the paper)."""

    elasticity: tuple[float, float]
    mu: tuple[float, float]
    inner: tuple[float, float]
    sides: bool = False
    up: int = 1

    def __post_init__(self) -> None:
        for name in ("elasticity", "mu", "inner"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise EvolutionError(f"[genes] {name}: bounds must be finite with lo <= hi, got {[lo, hi]}")
        if not 0.0 < self.elasticity[0] <= self.elasticity[1] <= 1.0:
            raise EvolutionError(f"[genes] elasticity must lie in (0, 1], got {list(self.elasticity)}")
        if not 0.0 < self.mu[0]:
            raise EvolutionError(f"[genes] mu must be > 0, got {list(self.mu)}")
        if self.inner[0] < 0.0:
            raise EvolutionError(f"[genes] inner must be >= 0, got {list(self.inner)}")

    @classmethod
    def fixed(cls, params: MaterialParams) -> "GeneBounds":
        """No material genes: the paper's fixed material."""
        e, mu, inner = params.elasticity, params.mu, params.inner
        return cls((e, e), (mu, mu), (inner, inner), False)

    @classmethod
    def of_toml(cls, genes: dict | None, params: MaterialParams, where: str = "rig.toml") -> "GeneBounds":
        """From a rig's ``[genes]`` table (None: fixed)."""
        if not genes:
            return cls.fixed(params)
        known = {"elasticity", "mu", "inner", "sides", "up"}
        unknown = sorted(set(genes) - known)
        if unknown:
            raise EvolutionError(f"{where}: unknown [genes] key {unknown[0]!r} (expected {sorted(known)})")

        def pair(name, default):
            v = genes.get(name, default)
            if isinstance(v, (int, float)):
                v = (v, v)
            if not (isinstance(v, (list, tuple)) and len(v) == 2):
                raise EvolutionError(f"{where}: [genes] {name} must be [lo, hi] or a number, got {v!r}")
            return (float(v[0]), float(v[1]))

        up = genes.get("up", "y")
        if up not in ("x", "y", "z"):
            raise EvolutionError(f"{where}: [genes] up must be \"x\", \"y\" or \"z\", got {up!r}")
        return cls(pair("elasticity", params.elasticity), pair("mu", params.mu), pair("inner", params.inner),
                   bool(genes.get("sides", True)), "xyz".index(up))

    @property
    def evolvable(self) -> bool:
        return self.elasticity[0] < self.elasticity[1] or self.mu[0] < self.mu[1] or self.inner[0] < self.inner[1] \
            or self.sides

    def e_grid(self) -> np.ndarray:
        """(cells,) the values e may take (read-only: computed once, snapped to on every evaluation)."""
        return self._grids[0]

    def mu_grid(self) -> np.ndarray:
        """(cells,) the values µ may take (read-only)."""
        return self._grids[1]

    @cached_property
    def _grids(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self.elasticity
        e = np.array([lo]) if lo == hi else libm.exp(np.linspace(libm.log(lo), libm.log(hi), E_STEPS + 1))
        lo, hi = self.mu
        mu = np.array([lo]) if lo == hi else np.linspace(lo, hi, max(int(round((hi - lo) / MU_STEP)), 1) + 1)
        e.flags.writeable = mu.flags.writeable = False
        return e, mu

    def snap(self, genes: Genes) -> Genes:
        """The genes on the grid (nearest cell; e in log), inner clipped to its bounds."""
        eg, mg = self.e_grid(), self.mu_grid()

        def near_e(e):
            return float(eg[int(np.argmin(np.abs(libm.log(eg) - libm.log(max(e, 1e-12)))))])

        e_up = near_e(genes.elasticity)
        e_dn = near_e(genes.elasticity_below) if self.sides else e_up
        mu = float(mg[int(np.argmin(np.abs(mg - genes.mu)))])
        inner = float(np.clip(genes.inner, *self.inner))
        return Genes(e_up, e_dn, mu, inner)

    def to_json(self) -> dict:
        return {"elasticity": list(self.elasticity), "mu": list(self.mu), "inner": list(self.inner),
                "sides": self.sides, "up": "xyz"[self.up]}


@dataclass(frozen=True)
class MotionGenome:
    """One path per main-point slot of the space's lines, and the material genes.

    lines   : the line names, in the space's order
    paths   : (k,) MainPath, one per slot (`MotionSpace.slots`)
    samples : S
    genes   : the material genes (None: the rig's fixed material)
    """

    lines: tuple[str, ...]
    paths: tuple[MainPath, ...]
    samples: int = 4
    genes: Genes | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "lines", tuple(self.lines))
        object.__setattr__(self, "paths", tuple(self.paths))
        if not self.lines:
            raise EvolutionError("genome: a motion needs at least one line")
        if int(self.samples) < 1:
            raise EvolutionError(f"genome: samples must be >= 1, got {self.samples}")

    @property
    def line(self) -> str:
        """The lines as one name (``a+b``), for records that name a line."""
        return "+".join(self.lines)

    def with_paths(self, paths) -> "MotionGenome":
        return MotionGenome(self.lines, tuple(paths), self.samples, self.genes)

    def with_genes(self, genes: Genes | None) -> "MotionGenome":
        return MotionGenome(self.lines, self.paths, self.samples, genes)

    def to_json(self) -> dict:
        return {"version": MOTION_VERSION, "kind": "motion", "lines": list(self.lines), "samples": self.samples,
                "paths": [p.to_json() for p in self.paths],
                "genes": None if self.genes is None else self.genes.to_json()}

    @classmethod
    def from_json(cls, d: dict) -> "MotionGenome":
        if not isinstance(d, dict) or d.get("kind") != "motion" or "paths" not in d or "lines" not in d:
            raise EvolutionError(f"genome: expected a motion genome object, got {str(d)[:80]!r}")
        if int(d.get("version", MOTION_VERSION)) > MOTION_VERSION:
            raise EvolutionError(f"genome: version {d['version']} is newer than this Mimesys ({MOTION_VERSION})")
        genes = d.get("genes")
        return cls(tuple(str(x) for x in d["lines"]), tuple(MainPath.from_json(p) for p in d["paths"]),
                   int(d.get("samples", 4)), None if genes is None else Genes.from_json(genes))

    def dumps(self) -> str:
        return json.dumps(self.to_json(), sort_keys=True)


def _kernel_bytes(mat: Material) -> int:
    return sum(a.nbytes for a in (mat._WT, mat._QT, mat._order, mat._r_flat, mat._rows))


def load_genome(text: str) -> Genome | MotionGenome:
    """A stored genome: one line's (`Genome`) or a motion's (`MotionGenome`)."""
    from runtime.limits import load_json

    d = load_json(text, "genome", EvolutionError)
    if isinstance(d, dict) and d.get("kind") == "motion":
        return MotionGenome.from_json(d)
    return Genome.from_json(d)


@dataclass(frozen=True, eq=False)
class _DataPoints:
    """The union of the lines' vertices, as the material function's data points."""

    name: str
    vertices: np.ndarray

    @property
    def n(self) -> int:
        return int(self.vertices.shape[0])


class _SlotGenome:
    """The slots' paths dressed as a genome, for the per-line operators (mutate, mirror)."""

    def __init__(self, paths, line="slots", samples=4):
        self.paths, self.line, self.samples = tuple(paths), line, samples

    def with_paths(self, paths):
        return _SlotGenome(paths, self.line, self.samples)


class _SlotFrame:
    """What `operators.mutate` and `mirror_symmetric` need of a frame, over the slots."""

    def __init__(self, normal, origin, pairs, rig_plane, d_max, length):
        self.normal, self.origin, self.pairs, self.rig_plane = normal, origin, pairs, rig_plane
        self._d_max, self._length = d_max, length
        self.geometry = self  # mutate reads frame.geometry.line.length
        self.line = self

    @property
    def d_max(self):
        return self._d_max

    @property
    def length(self):
        return self._length


class MotionSpace:
    """The search space of one Basic Motion over `lines` of `mesh`.

    slots        : (k,) int mesh vertex ids of the main points (a vertex shared by lines once)
    main_vertices: the same (the name the users use)
    support      : (m,) int32 sorted vertex ids any genome of the space can move
    """

    def __init__(self, mesh: Mesh, lines, distances, params: MaterialParams, bounds: GeneBounds | None = None,
                 symmetry: dict | None = None, pieces=None):
        lines = tuple(lines)
        if not lines:
            raise EvolutionError("a motion space needs at least one line")
        names = [ln.name for ln in lines]
        if len(set(names)) != len(names):
            raise EvolutionError(f"a motion space lists a line twice: {names}")
        self.mesh, self.lines, self.params = mesh, lines, params
        self.bounds = bounds or GeneBounds.fixed(params)
        self.d_max = float(mesh.d_max)
        self.samples = params.samples
        self.frames = tuple(LineFrame.of(mesh, ln, params.samples, symmetry) for ln in lines)
        self.geometries = tuple(f.geometry for f in self.frames)
        # slots: main vertices in line order, shared vertices once
        slots: list[int] = []
        for ln in lines:
            for v in ln.main_vertices.tolist():
                if v not in slots:
                    slots.append(int(v))
        self.slots = np.asarray(slots, np.int64)
        self.slot_of = tuple(np.array([slots.index(int(v)) for v in ln.main_vertices], np.int64) for ln in lines)
        # data points: line vertices in line order, shared vertices once
        concat = np.concatenate([ln.vertices for ln in lines])
        order = np.sort(np.unique(concat, return_index=True)[1])
        self._first = order  # where each data point first occurs among the lines' vertices
        self.points = concat[order]
        pos = {int(v): i for i, v in enumerate(self.points.tolist())}
        self._point_of = np.array([pos[int(v)] for v in concat.tolist()], np.int64)
        self._dup = np.bincount(self._point_of, minlength=len(self.points)).astype(np.float64)
        if isinstance(distances, LineDistances):
            distances = [distances]
        distances = list(distances)
        if len(distances) != len(lines):
            raise EvolutionError(f"{len(lines)} lines but {len(distances)} distance sets")
        surface = np.concatenate([d.surface for d in distances])[order]
        space = np.concatenate([d.space for d in distances])[order]
        self._distances = LineDistances(surface=surface, space=space, method=distances[0].method)
        self.method = distances[0].method
        self._data = _DataPoints("+".join(names), self.points)
        self._above = self._sides() if self.bounds.sides else None
        e_max = float(self.bounds.elasticity[1])
        reach = (space < e_max * self.d_max) & np.isfinite(surface)
        self.support = np.flatnonzero(reach.any(axis=0)).astype(np.int32)
        self._kernels: OrderedDict = OrderedDict()
        self.slot_frame = self._slot_frame(symmetry)
        # bound pieces (evolution.attach): added to every stored motion, on this fixed support
        self.pieces = pieces
        self.motion_support = self.support if pieces is None else pieces.reach(self.support, self.points)

    # ------------------------------------------------------------------ structure
    @property
    def k(self) -> int:
        return int(self.slots.shape[0])

    @property
    def main_vertices(self) -> np.ndarray:
        return self.slots

    @property
    def name(self) -> str:
        return self._data.name

    @property
    def n_support(self) -> int:
        return int(self.support.shape[0])

    def _sides(self) -> np.ndarray:
        """(n, V) bool: vertex x lies on the 'above' side of data point i (see the module docstring)."""
        v = self.mesh.vertices.astype(np.float64)
        normals = self.mesh.normals.astype(np.float64)
        rows = []
        for ln in self.lines:
            p = v[ln.vertices]
            if ln.closed:
                t = np.roll(p, -1, axis=0) - np.roll(p, 1, axis=0)
            else:
                t = np.gradient(p, axis=0)
            b = np.cross(normals[ln.vertices], t)
            b /= np.maximum(np.linalg.norm(b, axis=1, keepdims=True), 1e-30)
            if ln.closed:
                sign = np.sum(b * (p - p.mean(axis=0))) >= 0.0  # outwards
            else:
                sign = np.sum(b[:, self.bounds.up]) >= 0.0  # up
            rows.append(b if sign else -b)
        b = np.concatenate(rows)[self._first]
        # (x − v_i)·b_i = x·b_i − v_i·b_i, without an (n, V, 3) array of differences
        # (not BLAS: a vertex on the plane must fall on the same side on every CPU)
        xb = b[:, 0:1] * v[:, 0] + b[:, 1:2] * v[:, 1] + b[:, 2:3] * v[:, 2]  # (n, V), in the order of dot3
        return xb - libm.dot3(v[self.points], b)[:, None] >= 0.0

    def _slot_frame(self, symmetry) -> _SlotFrame:
        main = self.mesh.vertices[self.slots].astype(np.float64)
        length = float(np.mean([ln.length for ln in self.lines]))
        plane = rig_mirror(main, symmetry, self.d_max)
        if plane is not None:
            return _SlotFrame(*plane, True, self.d_max, length)
        f0 = self.frames[0]
        return _SlotFrame(f0.normal, f0.origin, np.arange(self.k), False, self.d_max, length)

    # ------------------------------------------------------------------ genomes
    def _default_genes(self) -> Genes | None:
        if not self.bounds.evolvable:
            return None
        p = self.params
        return self.bounds.snap(Genes(p.elasticity, p.elasticity, p.mu, p.inner))

    def genes_of(self, genome: MotionGenome) -> Genes:
        if genome.genes is None:
            p = self.params
            return Genes(p.elasticity, p.elasticity, p.mu, p.inner)
        return self.bounds.snap(genome.genes)

    def rest(self) -> MotionGenome:
        return MotionGenome(tuple(ln.name for ln in self.lines), (MainPath(),) * self.k, self.samples,
                            self._default_genes())

    def check(self, genome) -> MotionGenome:
        """`genome` as a motion genome of this space (a one-line Genome of a one-line space is converted)."""
        if isinstance(genome, Genome) and len(self.lines) == 1 and genome.line == self.lines[0].name:
            return MotionGenome((genome.line,), genome.paths, genome.samples, None)
        names = tuple(ln.name for ln in self.lines)
        if not isinstance(genome, MotionGenome) or genome.lines != names or len(genome.paths) != self.k:
            raise EvolutionError(f"genome of lines {getattr(genome, 'lines', getattr(genome, 'line', '?'))} "
                                 f"does not fit the space of lines {list(names)} ({self.k} main points)")
        return genome

    def line_genome(self, genome: MotionGenome, j: int) -> Genome:
        """The one-line genome of line j (its main points' slot paths)."""
        return Genome(self.lines[j].name, tuple(genome.paths[s] for s in self.slot_of[j]), genome.samples)

    def _random_genes(self, rng) -> Genes | None:
        if not self.bounds.evolvable:
            return None
        eg, mg = self.bounds.e_grid(), self.bounds.mu_grid()
        e_up = float(eg[int(rng.integers(len(eg)))])
        e_dn = float(eg[int(rng.integers(len(eg)))]) if self.bounds.sides else e_up
        mu = float(mg[int(rng.integers(len(mg)))])
        inner = float(rng.uniform(*self.bounds.inner))
        return Genes(e_up, e_dn, mu, inner)

    def random(self, rng: np.random.Generator, shape: str | None = None, *, random_genes: bool = False
               ) -> tuple[MotionGenome, dict]:
        """A new motion: one shape prior for all its lines (`operators.random_genome` per line). Its
        genes are the rig's material (on the grid) — the paper's user sets the material before
        asking for random motions, and a random fall-off makes most random motions useless starts
        (measured: an oracle starting from random genes stayed at rest on a brow raise) — or, with
        ``random_genes``, uniform on the grid. A lift moves every line by the same vector; a mirror
        prior is symmetrised over all slots when the rig's plane pairs them."""
        paths: list[MainPath | None] = [None] * self.k
        params: dict = {}
        per_line = []
        for j, frame in enumerate(self.frames):
            g, p = random_genome(frame, rng, shape if j == 0 else params["shape"])
            if j == 0:
                params = dict(p)
            per_line.append(p)
            for s, path in zip(self.slot_of[j], g.paths):
                if paths[s] is None:
                    paths[s] = path
        if params["shape"] == "lift":  # one vector for the whole motion
            paths = [paths[0]] * self.k
        genes = self._random_genes(rng) if random_genes else self._default_genes()
        genome = MotionGenome(tuple(ln.name for ln in self.lines), tuple(paths), self.samples, genes)
        if params["shape"] == "mirror" and self.slot_frame.rig_plane:
            genome = genome.with_paths(mirror_symmetric(_SlotGenome(genome.paths), self.slot_frame).paths)
            params["plane"] = "rig"
        if len(self.lines) > 1:
            params["lines"] = per_line
        if genome.genes is not None:
            params["genes"] = genome.genes.to_json()
        return genome, params

    def mutate(self, genome, qualities, rng: np.random.Generator, link: str | None = None, *,
               gene_rate: float | None = None) -> tuple[MotionGenome, dict]:
        """A mutant: `operators.mutate` on the slots (qualities (k,) per slot), and each material gene
        stepped by one grid cell with probability ``gene_rate`` (default ½·√(1 − q̄), q̄ the mean
        quality: all slots pinned, q = 1, pins the genes too)."""
        genome = self.check(genome)
        q = np.broadcast_to(np.asarray(qualities, np.float64), (self.k,)).copy()
        if link == "mirrored" and not self.slot_frame.rig_plane:
            link = None
        child, params = mutate(_SlotGenome(genome.paths), q, self.slot_frame, rng, link=link)
        genes = genome.genes
        if genes is not None and self.bounds.evolvable:
            p_step = 0.5 * float(np.sqrt(max(1.0 - q.mean(), 0.0))) if gene_rate is None else float(gene_rate)
            genes, moved = self._step_genes(genes, p_step, rng)
            if moved:
                params["genes"] = genes.to_json()
        return MotionGenome(genome.lines, child.paths, genome.samples, genes), params

    def _step_genes(self, genes: Genes, p: float, rng) -> tuple[Genes, bool]:
        eg, mg = self.bounds.e_grid(), self.bounds.mu_grid()
        g = self.bounds.snap(genes)
        e_up = list(eg).index(g.elasticity)
        e_dn = list(eg).index(g.elasticity_below)
        mu = int(np.argmin(np.abs(mg - g.mu)))
        inner = g.inner
        moved = False
        draws = rng.random(4)
        signs = rng.choice((-1, 1), size=4)
        if len(eg) > 1 and draws[0] < p:
            e_up, moved = int(np.clip(e_up + signs[0], 0, len(eg) - 1)), True
        if len(eg) > 1 and self.bounds.sides and draws[1] < p:
            e_dn, moved = int(np.clip(e_dn + signs[1], 0, len(eg) - 1)), True
        if len(mg) > 1 and draws[2] < p:
            mu, moved = int(np.clip(mu + signs[2], 0, len(mg) - 1)), True
        lo, hi = self.bounds.inner
        if hi > lo and draws[3] < p:
            inner, moved = float(np.clip(inner + signs[3] * 0.1 * (hi - lo) * abs(rng.normal(1.0, 0.25)), lo, hi)), True
        if not self.bounds.sides:
            e_dn = e_up
        return Genes(float(eg[e_up]), float(eg[e_dn]), float(mg[mu]), inner), moved

    GENE_NAMES = ("elasticity", "elasticity_below", "mu", "inner")

    def free_genes(self) -> tuple[str, ...]:
        """The names of the genes that can move in this space (`GENE_NAMES` order)."""
        b = self.bounds
        out = []
        if b.elasticity[0] < b.elasticity[1]:
            out.append("elasticity")
            if b.sides:
                out.append("elasticity_below")
        if b.mu[0] < b.mu[1]:
            out.append("mu")
        if b.inner[0] < b.inner[1]:
            out.append("inner")
        return tuple(out)

    def step_gene(self, genome, gene: str, direction: int) -> tuple[MotionGenome, dict]:
        """`genome` with one material gene one step up (direction +1) or down (−1): one grid cell of e
        or µ, a tenth of its range for inner; the paths stay. A person at a slider: "wider", "softer"."""
        genome = self.check(genome)
        if gene not in self.free_genes():
            raise EvolutionError(f"step_gene: {gene!r} is not a free gene of this space ({', '.join(self.free_genes())})")
        g = self.genes_of(genome)
        d = 1 if direction > 0 else -1
        values = g.to_json()
        if gene in ("elasticity", "elasticity_below"):
            grid = list(self.bounds.e_grid())
            values[gene] = float(grid[int(np.clip(grid.index(values[gene]) + d, 0, len(grid) - 1))])
        elif gene == "mu":
            grid = self.bounds.mu_grid()
            values[gene] = float(grid[int(np.clip(int(np.argmin(np.abs(grid - g.mu))) + d, 0, len(grid) - 1))])
        else:
            lo, hi = self.bounds.inner
            values[gene] = float(np.clip(g.inner + d * 0.1 * (hi - lo), lo, hi))
        if not self.bounds.sides:
            values["elasticity_below"] = values["elasticity"]
        genes = Genes.from_json(values)
        return genome.with_genes(genes), {"gene": gene, "step": d, "genes": genes.to_json()}

    def mate(self, parents, rng: np.random.Generator, weights: str = "per_point") -> tuple[MotionGenome, dict]:
        """A child: per-slot (or shared) Dirichlet(1) blends of the parents' paths, as
        `operators.mate`; the genes blend with the mean of the weights (e in log), then snap."""
        parents = [self.check(g) for g in parents]
        if len(parents) < 2:
            raise EvolutionError(f"mate: needs at least 2 parents, got {len(parents)}")
        if weights not in ("per_point", "shared"):
            raise EvolutionError(f"mate: weights must be 'per_point' or 'shared', got {weights!r}")
        k, P = self.k, len(parents)
        main = self.mesh.vertices[self.slots].astype(np.float64)
        if weights == "shared":
            w = np.broadcast_to(rng.dirichlet(np.ones(P)), (k, P))
        else:
            w = rng.dirichlet(np.ones(P), size=k)
        paths = []
        for j in range(k):
            ps = [g.paths[j] for g in parents]
            mix = weighted_sum(w[j], np.stack([p.params(main[j]) for p in ps]))
            if any(p.kind == "rigid" for p in ps):
                paths.append(MainPath("rigid", mix[0:3], mix[3:6], mix[6:9]))
            else:
                paths.append(MainPath("translation", mix[0:3]))
        genes = None
        if parents[0].genes is not None:
            wg = w.mean(axis=0)
            gs = [self.genes_of(g) for g in parents]
            genes = gs[0] if all(g == gs[0] for g in gs) else self.bounds.snap(Genes(
                float(libm.exp(weighted_sum(wg, libm.log([g.elasticity for g in gs])))),
                float(libm.exp(weighted_sum(wg, libm.log([g.elasticity_below for g in gs])))),
                float(weighted_sum(wg, np.array([g.mu for g in gs]))),
                float(weighted_sum(wg, np.array([g.inner for g in gs])))))
        record = w[0] if weights == "shared" else w
        params = {"weights": np.asarray(record).round(12).tolist(), "mode": weights}
        if genes is not None:
            params["genes"] = genes.to_json()
        return MotionGenome(parents[0].lines, tuple(paths), parents[0].samples, genes), params

    # ------------------------------------------------------------------ the material
    def coefficients(self, genome) -> np.ndarray:
        """(n, S, 3) float64 line samples of the data points (a shared vertex: the mean of its lines')."""
        genome = self.check(genome)
        parts = [geo.line_samples(self.line_genome(genome, j)) for j, geo in enumerate(self.geometries)]
        c = np.concatenate(parts)
        out = np.zeros((len(self.points),) + c.shape[1:])
        np.add.at(out, self._point_of, c)
        return out / self._dup[:, None, None]

    def _kernel(self, side: str, e: float, mu: float) -> tuple[Material, np.ndarray]:
        """The precomputed material of one side ('both', 'above', 'below') at (e, µ), and the rows of
        its support in the space's support."""
        key = (side, round(e, 12), round(mu, 12))
        hit = self._kernels.get(key)
        if hit is not None:
            self._kernels.move_to_end(key)
            return hit
        d = self._distances
        space = d.space
        if side != "both":
            mask = self._above if side == "above" else ~self._above
            # the other side's pairs lie beyond every R (e ≤ 1): λ = 0 there; a finite value keeps
            # Material's sorted-prefix search (distances < 2·(d_max + R)) valid
            space = np.where(mask, space, np.float32(1.9 * self.d_max))
        mat = Material(self.mesh, self._data, LineDistances(d.surface, space, d.method),
                       MaterialParams(e, mu, 0.0, self.samples))
        rows = np.searchsorted(self.support, mat.support)
        self._kernels[key] = (mat, rows)
        while len(self._kernels) > 2 and (len(self._kernels) > KERNEL_CACHE or sum(
                _kernel_bytes(m) for m, _ in self._kernels.values()) > KERNEL_BYTES):
            self._kernels.popitem(last=False)
        return mat, rows

    def _parts(self, genes: Genes):
        """The kernels of a genes cell: one per side, or — equal radii — the paper's one kernel."""
        if self.bounds.sides and genes.elasticity != genes.elasticity_below:
            return [self._kernel("above", genes.elasticity, genes.mu),
                    self._kernel("below", genes.elasticity_below, genes.mu)]
        return [self._kernel("both", genes.elasticity, genes.mu)]

    def _evaluate(self, values: np.ndarray, ends: np.ndarray, genes: Genes) -> np.ndarray:
        """(m, D) float32 Σ_i w_i λ_i values_i over the support; ends (n, 3) the data points' p(1)."""
        return self._evaluate_many([(values, ends, genes)])[0]

    def _evaluate_many(self, items) -> list[np.ndarray]:
        """`_evaluate` for many (values, ends, genes) at once: the items of one genes cell share each
        kernel's matrix product (the kernel, m × n float32, is read once per batch, not per motion)."""
        outs = [np.zeros((self.n_support, v.shape[1]), np.float32) for v, _, _ in items]
        groups: dict = {}
        for i, (_, _, genes) in enumerate(items):
            groups.setdefault(genes, []).append(i)
        for genes, idx in groups.items():
            for mat, rows in self._parts(genes):
                batch = []
                for i in idx:
                    values, ends, _ = items[i]
                    a = np.minimum(genes.inner * np.linalg.norm(ends, axis=1), mat.R * (1.0 - 1e-6))
                    batch.append((values, a, libm.power(mat.R / (mat.R - a), genes.mu)))
                for i, part in zip(idx, mat._interpolate_many(batch)):
                    outs[i][rows] += part
        return outs

    def end_offsets_many(self, genomes) -> list[np.ndarray]:
        """`end_offsets` of several genomes (an operation's descendants) in one pass per kernel."""
        items = []
        for g in genomes:
            g = self.check(g)
            c = self.coefficients(g)[:, -1, :]
            items.append((c, c, self.genes_of(g)))
        return self._evaluate_many(items)

    def end_offsets(self, genome) -> np.ndarray:
        """(m, 3) float32 p(1) of every support vertex: the motion at weight 1."""
        genome = self.check(genome)
        c = self.coefficients(genome)
        return self._evaluate(c[:, -1, :], c[:, -1, :], self.genes_of(genome))

    def offsets(self, genome) -> np.ndarray:
        """(S, m, 3) float32 samples p(j/S) of every support vertex."""
        genome = self.check(genome)
        c = self.coefficients(genome)
        n, S, _ = c.shape
        genes = self.genes_of(genome)
        if all(p.kind == "translation" for p in genome.paths):
            end = self._evaluate(c[:, -1, :], c[:, -1, :], genes)
            t = (np.arange(1, S + 1, dtype=np.float32) / np.float32(S))[:, None, None]
            return t * end[None]
        out = self._evaluate(c.reshape(n, S * 3), c[:, -1, :], genes)
        return np.ascontiguousarray(out.reshape(-1, S, 3).transpose(1, 0, 2))

    def dense(self, genome, w: float = 1.0) -> np.ndarray:
        """(V, 3) float64 displacement of every vertex at weight w."""
        out = np.zeros((self.mesh.n_vertices, 3))
        out[self.support] = self.end_offsets(genome).astype(np.float64) * w
        return out

    def main_ends(self, genome) -> np.ndarray:
        """(k, 3) float64 p(1) of the main points (exact: the motion is exact at line points)."""
        genome = self.check(genome)
        main = self.mesh.vertices[self.slots].astype(np.float64)
        return np.stack([p.end(main[j]) for j, p in enumerate(genome.paths)])

    def motion(self, genome, name: str = "individual", meta: dict | None = None) -> BasicMotion:
        genome = self.check(genome)
        info = {"genome": genome.to_json(), "lines": [ln.name for ln in self.lines],
                "material": dict(self.params.to_json(), **(self.genes_of(genome).to_json()))}
        info.update(meta or {})
        if self.pieces is None:
            return BasicMotion(name=name, indices=self.support, offsets=self.offsets(genome), meta=info)
        indices, offsets, moved = self.pieces.apply(self.support, self.offsets(genome), self.points)
        info["pieces"] = {"moved": moved, "attach": self.pieces.key}
        return BasicMotion(name=name, indices=indices, offsets=offsets, meta=info)

    def extras(self) -> dict:
        """The library's ``extras.mimesys`` entries for this space's lines and material (and bound pieces)."""
        out = {"lines": {ln.name: ln.to_json() for ln in self.lines}, "material": self.params.to_json(),
               "genes": self.bounds.to_json()}
        if self.pieces is not None:
            out["attach"] = self.pieces.to_json()
        return out

    # ------------------------------------------------------------------ vectors (floors, surrogates)
    @property
    def n_genes(self) -> int:
        b = self.bounds
        return int(b.elasticity[0] < b.elasticity[1]) * (2 if b.sides else 1) + int(b.mu[0] < b.mu[1]) \
            + int(b.inner[0] < b.inner[1])

    def vector(self, genome) -> np.ndarray:
        """(3k + g,) float64: the slots' end translations / d_max, then the free material genes
        scaled to [0, 1] in their bounds (e in log)."""
        genome = self.check(genome)
        x = [(self.main_ends(genome) / self.d_max).ravel()]
        if genome.genes is not None:
            x.append(self._gene_unit(self.genes_of(genome)))
        return np.concatenate(x)

    def _gene_unit(self, g: Genes) -> np.ndarray:
        b, out = self.bounds, []
        if b.elasticity[0] < b.elasticity[1]:
            lo, hi = libm.log(b.elasticity)
            out.append((libm.log(g.elasticity) - lo) / (hi - lo))
            if b.sides:
                out.append((libm.log(g.elasticity_below) - lo) / (hi - lo))
        if b.mu[0] < b.mu[1]:
            out.append((g.mu - b.mu[0]) / (b.mu[1] - b.mu[0]))
        if b.inner[0] < b.inner[1]:
            out.append((g.inner - b.inner[0]) / (b.inner[1] - b.inner[0]))
        return np.asarray(out, np.float64)

    def from_vector(self, x: np.ndarray, snap: bool = True) -> MotionGenome:
        """The translation genome of a vector from `vector` (genes snapped to the grid unless snap=False)."""
        x = np.asarray(x, np.float64)
        k = self.k
        T = x[: 3 * k].reshape(k, 3) * self.d_max
        paths = tuple(MainPath("translation", t) for t in T)
        genes = None
        if self.bounds.evolvable:
            genes = self._genes_from_unit(x[3 * k:])
            if snap:
                genes = self.bounds.snap(genes)
        return MotionGenome(tuple(ln.name for ln in self.lines), paths, self.samples, genes)

    def _genes_from_unit(self, u: np.ndarray) -> Genes:
        b, p, i = self.bounds, self.params, 0
        e_up = e_dn = p.elasticity
        mu, inner = p.mu, p.inner
        if b.elasticity[0] < b.elasticity[1]:
            lo, hi = libm.log(b.elasticity)
            e_up = e_dn = float(libm.exp(lo + u[i] * (hi - lo)))
            i += 1
            if b.sides:
                e_dn = float(libm.exp(lo + u[i] * (hi - lo)))
                i += 1
        if b.mu[0] < b.mu[1]:
            mu = float(b.mu[0] + u[i] * (b.mu[1] - b.mu[0]))
            i += 1
        if b.inner[0] < b.inner[1]:
            inner = float(b.inner[0] + u[i] * (b.inner[1] - b.inner[0]))
        return Genes(e_up, e_dn, mu, inner)


def space_from_rig(rig, lines, *, genes: bool | dict | None = None, method: str | None = None) -> MotionSpace:
    """The motion space of `lines` (names, or one comma-separated string) of a loaded rig.

    genes: None — the rig's ``[genes]`` table if it has one, else the fixed material; False — fixed;
    True — the rig's table or, without one, default bounds around its material; a dict — that table.
    """
    if isinstance(lines, str):
        lines = [s.strip() for s in lines.split(",") if s.strip()]
    if not lines:
        raise EvolutionError("no line named (--line L1[,L2,...])")
    params = MaterialParams.of(rig.material)
    table = (rig.raw or {}).get("genes")
    where = str(rig.directory / "rig.toml")
    if genes is False:
        bounds = GeneBounds.fixed(params)
    elif isinstance(genes, dict):
        bounds = GeneBounds.of_toml(genes, params, where)
    elif genes is True and not table:
        bounds = GeneBounds.of_toml(default_genes(params), params, where)
    else:
        bounds = GeneBounds.of_toml(table, params, where)
    active = [line_from_rig(rig, name) for name in lines]
    dists = [line_distances(rig.mesh, ln, method) for ln in active]
    from .attach import pieces_from_rig

    return MotionSpace(rig.mesh, active, dists, params, bounds, rig.symmetry, pieces_from_rig(rig))


def default_genes(params: MaterialParams) -> dict:
    """Bounds around a rig's material when it has no ``[genes]`` table: e from a third to twice
    the rig's (at most 1), µ in [1, 6], inner in [0, 1], two-sided."""
    e = params.elasticity
    return {"elasticity": [e / 3.0, min(2.0 * e, 1.0)], "mu": [1.0, 6.0], "inner": [0.0, 1.0], "sides": True}
