"""The simulated user: a stand-in for the animator, for benchmarks and batch libraries.

It is given a target displacement field (V, 3) — e.g. a target OBJ with the mesh's
topology, minus the rest positions — and drives the same operators a person would.

**What it may see.** Like a person comparing each descendant with the expression they
imagine, it observes, for every individual *it created* (and only those):

- the total error ``error_rel = ‖motion(1) − target‖ / ‖target‖`` over all vertices at
  weight 1, and
- per main point j its *miss* — how far the line is off at that main point (mesh units)
  — and its *region error*, the part of the error in the vertices nearest to that main
  point's part of the line.

It also knows its own individuals (their genomes, hence where their main points end).
It never reads the hidden genome, nor the target field itself outside these errors.

**How it plays** (explore first, then refine, the way the paper's animators worked, §7):

1. *Explore*: ``explore`` individuals from the random operator (its shape priors are
   the good starting points).
2. *Locate*: a person sees where each main point should go; the user infers the same
   from the misses alone: a miss is a distance from a known point (the individual's
   main-point end) to the wanted end, so four or more individuals locate it
   (trilateration, least squares). Region errors against misses give each main point's
   weight in the total error.
3. *Refine*: before every operation it weighs its options by the outcome it expects —
   in its head, from the operators' stated distributions (a mutation step is uniform on
   a sphere of a normally drawn radius; mating weights are uniform on the simplex), not
   by trying them: mutate the best individual at one main point (the others pinned,
   q = 1), at several points independently, linked (the whole line varies together) or
   mirrored; with the radius, i.e. the quality, set from that point's miss; or mate two
   or three members of the population (per-main-point or shared weights). It picks the
   option with the largest expected log-improvement of the best error. Every option it
   carries out creates one individual, which counts.
4. *Explore again* when stuck: if the best error stays high although the main points are
   nearly where they should be (the target is not a translation of the main points: a
   twist), it asks for more random individuals, up to ``explore_cap``.

The run stops at ``goal`` or when ``budget`` individuals exist; every individual counts,
including those of the exploration. All randomness of the operators comes from the given
``Generator``; the user's expectations use a private, fixed-seed one, so a run is
reproducible from its seed.

Measured (tests/evolution/test_evo_user.py and the note of issue 3): see the tests.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from runtime.mesh import Mesh, read_obj_positions

from .errors import EvolutionError
from .genome import Genome
from .material import Material
from .operators import LineFrame, mate, mutate, quality_for_radius, random_genome
from .session import NewIndividual, Session

__all__ = ["SimulatedUser", "UserResult", "target_from_obj"]

_MC = 384  # samples of the user's expectations


def target_from_obj(mesh: Mesh, path: str | Path) -> np.ndarray:
    """(V, 3) float64 target displacement: an OBJ's positions (file order) minus the rest mesh."""
    pos = read_obj_positions(path)
    if pos.shape[0] != mesh.n_vertices:
        raise EvolutionError(
            f"{path}: the target has {pos.shape[0]} vertices but the mesh has {mesh.n_vertices} "
            "(a target must share the mesh's topology and vertex order)"
        )
    return pos.astype(np.float64) - mesh.vertices.astype(np.float64)


@dataclass
class UserResult:
    individuals: int
    error_rel: float
    best: int
    genome: Genome
    reached: bool
    operators: dict = field(default_factory=dict)
    errors: list = field(default_factory=list)  # best error after each individual
    goal: float = 0.1

    @property
    def reached_at(self) -> int | None:
        """How many individuals it took to reach the goal (None if it did not)."""
        return next((i + 1 for i, e in enumerate(self.errors) if e <= self.goal), None)

    def to_json(self) -> dict:
        return {
            "individuals": self.individuals,
            "error_rel": self.error_rel,
            "best": self.best,
            "reached": self.reached,
            "reached_at": self.reached_at,
            "operators": self.operators,
        }


@dataclass(eq=False)
class _Seen:
    """What the user knows of one of its individuals."""

    ident: int
    genome: Genome
    ends: np.ndarray  # (k, 3) where its main points end (mesh units), from its own genome
    total: float  # error_rel
    miss: np.ndarray  # (k,) mesh units
    region2: np.ndarray  # (k,) squared region errors, relative to ‖target‖²
    rigid: bool


class SimulatedUser:
    """Evolves one line towards a target. `session` (optional) records every action."""

    def __init__(
        self,
        material: Material,
        frame: LineFrame,
        target: np.ndarray,
        rng: np.random.Generator,
        *,
        session: Session | None = None,
        goal: float = 0.1,
        explore: int = 5,
        pool: int = 6,
        radii: tuple[float, ...] = (0.5, 0.8, 1.1),
        explore_more: float = 0.3,
        explore_cap: int = 30,
    ):
        target = np.asarray(target, np.float64)
        if target.shape != (material.mesh.n_vertices, 3):
            raise EvolutionError(f"target must have shape ({material.mesh.n_vertices}, 3), got {target.shape}")
        self.material, self.frame, self.rng, self.session = material, frame, rng, session
        self.goal, self.explore, self.pool = goal, explore, pool
        self.radii = tuple(radii)
        self.explore_more, self.explore_cap = explore_more, explore_cap
        self.norm = float(np.linalg.norm(target))
        if not self.norm > 0.0:
            raise EvolutionError("the target does not move any vertex (zero displacement)")
        sup = material.support
        self._t = target[sup].astype(np.float64)
        self._outside = max(self.norm**2 - float(np.sum(self._t**2)), 0.0)
        line = material.line
        self.k = line.n_main
        # the region of a main point: the vertices nearest to its part of the line
        arc, main = line.arc, line.main
        gap = np.abs(arc[:, None] - arc[main][None, :])
        if line.closed:
            gap = np.minimum(gap, line.length - gap)
        pos = material.mesh.vertices.astype(np.float64)
        nearest = cKDTree(pos[line.vertices]).query(pos[sup])[1]
        self._region = gap.argmin(axis=1)[nearest]  # (m,)
        self._main_rows = np.searchsorted(sup, line.vertices[main])
        self.seen: list[_Seen] = []
        self.created = 0
        self.counts = {"random": 0, "mutate": 0, "mate": 0}
        self.errors: list[float] = []
        self._misfit = 0.0
        think = np.random.default_rng(0x5EED)  # the user's imagination: fixed, not the operators' RNG
        c = think.uniform(-1.0, 1.0, (_MC, self.k))
        phi = think.uniform(0.0, 2 * np.pi, (_MC, self.k))
        s = np.sqrt(1.0 - c**2)
        self._u = np.stack([s * np.cos(phi), s * np.sin(phi), c], axis=-1)  # (MC, k, 3) uniform directions
        self._z = np.abs(think.normal(1.0, 0.25, (_MC, self.k)))  # radius factors
        self._dir = {P: think.dirichlet(np.ones(P), size=(_MC, self.k)) for P in range(2, 5)}

    # ------------------------------------------------------------------ observing
    def error(self, genome: Genome) -> float:
        """error_rel of a genome's motion at weight 1."""
        diff = self.material.end_offsets(genome).astype(np.float64) - self._t
        return float(np.sqrt(float(np.sum(diff**2)) + self._outside) / self.norm)

    def _observe(self, ident: int, genome: Genome) -> _Seen:
        diff = self.material.end_offsets(genome).astype(np.float64) - self._t
        sq = np.einsum("ij,ij->i", diff, diff)
        region2 = np.bincount(self._region, weights=sq, minlength=self.k) / self.norm**2
        total = float(np.sqrt(float(sq.sum()) + self._outside) / self.norm)
        miss = np.linalg.norm(diff[self._main_rows], axis=1)
        main = self.frame.geometry.main_rest
        ends = np.stack([p.end(main[j]) for j, p in enumerate(genome.paths)])
        s = _Seen(ident, genome, ends, total, miss, region2, any(p.kind == "rigid" for p in genome.paths))
        self.seen.append(s)
        self.errors.append(min(self.errors[-1], total) if self.errors else total)
        return s

    def _store(self, genome: Genome, op: str, params: dict, parents: tuple[int, ...]) -> _Seen:
        if self.session is not None:
            (ident,) = self.session.add([NewIndividual(genome, op, params, parents)])
        else:
            ident = self.created + 1
        self.created += 1
        self.counts[op] += 1
        return self._observe(ident, genome)

    def _ranked(self) -> list[_Seen]:
        return sorted(self.seen, key=lambda s: (s.total, s.ident))

    def _sync_population(self) -> None:
        if self.session is not None:
            ids = [s.ident for s in self._ranked()[: self.pool]]
            if ids != self.session.population:
                self.session.set_population(ids)

    # ------------------------------------------------------------------ understanding
    def _locate(self) -> tuple[np.ndarray | None, np.ndarray]:
        """(k, 3) where each main point should end (None where not yet determined), from the misses.

        |x_i − t|² = miss_i² for the known ends x_i: differences of these are linear in t.
        """
        out = np.full((self.k, 3), np.nan)
        X = np.stack([s.ends for s in self.seen])  # (N, k, 3)
        m2 = np.stack([s.miss for s in self.seen]) ** 2  # (N, k)
        scale = self.frame.d_max
        for j in range(self.k):
            x = X[:, j] / scale
            b = (np.sum(x * x, axis=1) - m2[:, j] / scale**2)
            A = 2.0 * (x - x.mean(axis=0))
            rhs = b - b.mean()
            sol, _, rank, sv = np.linalg.lstsq(A, rhs, rcond=None)
            if rank < 3 or sv[-1] < 1e-4 * sv[0]:
                continue
            t = sol
            for _ in range(3):  # Gauss–Newton on the distances themselves
                d = np.linalg.norm(x - t, axis=1)
                J = (t - x) / np.maximum(d, 1e-12)[:, None]
                r = d - np.sqrt(m2[:, j]) / scale
                step = np.linalg.lstsq(J, -r, rcond=None)[0]
                t = t + step
            out[j] = t * scale
        ok = np.isfinite(out).all(axis=1)
        return out, ok

    def _metric(self, t: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """(k, k) M with error_rel² ≈ Σ_jl M_jl (x_j − t_j)·(x_l − t_l) / ‖target‖² + const, fitted to
        what it has seen (least squares over its individuals; diagonal from the misses alone while
        the wanted ends are not all located)."""
        k = self.k
        seen = [s for s in self.seen if not s.rigid] or self.seen
        e2 = np.array([s.total**2 for s in seen]) * self.norm**2
        if ok.all() and len(seen) >= 2 * k + 2:
            D = np.stack([s.ends for s in seen]) - t[None]  # (N, k, 3)
            pairs = [(j, l) for j in range(k) for l in range(j, k)]
            A = np.stack([np.einsum("nc,nc->n", D[:, j], D[:, l]) * (1.0 if j == l else 2.0) for j, l in pairs], axis=1)
        else:
            m2 = np.stack([s.miss for s in seen]) ** 2
            pairs = [(j, j) for j in range(k)]
            A = m2
        A = np.concatenate([A, np.ones((len(e2), 1))], axis=1)
        # a weak prior (every point alike) keeps the fit sane while few individuals exist
        scale = float(np.mean(A[:, :-1][A[:, :-1] > 0])) if np.any(A[:, :-1] > 0) else 1.0
        ridge = 1e-3 * len(e2)
        prior = np.array([1.0 if j == l else 0.0 for j, l in pairs] + [0.0])
        prior_y = float(np.median(e2) / max(scale * k, 1e-300))
        A_aug = np.concatenate([A / scale, np.sqrt(ridge) * np.eye(len(prior))], axis=0)
        y_aug = np.concatenate([e2 / scale, np.sqrt(ridge) * prior * prior_y])
        coef = np.linalg.lstsq(A_aug, y_aug, rcond=None)[0]
        M = np.zeros((k, k))
        for (j, l), c in zip(pairs, coef[:-1]):
            M[j, l] = M[l, j] = c
        w, V = np.linalg.eigh(M)  # keep it a metric
        M = (V * np.maximum(w, 1e-3 * max(w.max(), 1e-30))) @ V.T
        self._misfit = float(np.sqrt(max(coef[-1], 0.0)) / self.norm)  # what translations cannot explain
        return M / self.norm**2

    # ------------------------------------------------------------------ expecting
    def _gain(self, child_q: np.ndarray, best_q: float, best: _Seen) -> float:
        """Expected log-improvement of the best error for children of model error child_q (MC,)."""
        e2 = best.total**2
        child = np.maximum(e2 + child_q - best_q, 1e-6 * e2)
        return float(np.mean(np.maximum(0.0, 0.5 * np.log(e2 / child))))

    @staticmethod
    def _q(M: np.ndarray, D: np.ndarray) -> np.ndarray:
        """Σ_jl M_jl D_j·D_l for offsets D (..., k, 3)."""
        return np.einsum("...jc,jl,...lc->...", D, M, D)

    def _mutation_options(self, best: _Seen, M: np.ndarray, t: np.ndarray, located: bool):
        k, m, d_max = self.k, best.miss, self.frame.d_max
        out = []
        if located:
            delta = best.ends - t  # (k, 3) how far off each main point is
            best_q = float(self._q(M, delta))
            share = np.diag(M) * np.sum(delta**2, axis=1)
        else:
            best_q = float(np.sum(np.diag(M) * m**2))
            share = np.diag(M) * m**2
        live = [j for j in range(k) if share[j] > 1e-3 * share.sum()]
        for rho in self.radii:
            # one or two points, independently, the others pinned
            for size in (1, 2):
                for S in itertools.combinations(live, size):
                    S = list(S)
                    q = np.ones(k)
                    q[S] = [quality_for_radius(rho * m[j], d_max) for j in S]
                    r = rho * m[S] * self._z[:, S]  # (MC, |S|)
                    if located:
                        D = np.broadcast_to(delta, (_MC, k, 3)).copy()
                        D[:, S] += r[:, :, None] * self._u[:, S]
                        child_q = self._q(M, D)
                    else:
                        c = self._u[:, S, 2]
                        new = np.tile(m**2, (_MC, 1))
                        new[:, S] = m[S] ** 2 + r**2 - 2 * r * m[S] * c
                        child_q = new @ np.diag(M)
                    out.append((self._gain(child_q, best_q, best), "mutate", (q, None)))
            if located and len(live) >= 2:
                # linked: one direction, one radius for all moving points
                mean_d = float(np.mean(m[live]))
                q = np.ones(k)
                q[live] = quality_for_radius(rho * mean_d, d_max)
                r = rho * mean_d * self._z[:, 0]
                D = np.broadcast_to(delta, (_MC, k, 3)).copy()
                D[:, live] += (r[:, None] * self._u[:, 0])[:, None, :]
                out.append((self._gain(self._q(M, D), best_q, best), "mutate", (q, "linked")))
                if self.frame.rig_plane:
                    out.append(self._mirrored(best, M, delta, best_q, rho))
        return out

    def _mirrored(self, best: _Seen, M, delta, best_q, rho):
        k, n, pairs = self.k, self.frame.normal, self.frame.pairs
        d = best.miss
        q = np.array([quality_for_radius(rho * 0.5 * (d[j] + d[pairs[j]]), self.frame.d_max) for j in range(k)])
        D = np.broadcast_to(delta, (_MC, k, 3)).copy()
        for j in range(k):
            pj = int(pairs[j])
            r = (rho * 0.5 * (d[j] + d[pj]) * self._z[:, j])[:, None]
            u = self._u[:, j]
            if pj > j:
                D[:, j] += r * u
                D[:, pj] += r * (u - 2.0 * (u @ n)[:, None] * n)
            elif pj == j:  # a point on the plane steps in the plane
                v = u - (u @ n)[:, None] * n
                D[:, j] += r * v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-30)
        return (self._gain(self._q(M, D), best_q, best), "mutate", (q, "mirrored"))

    def _mate_options(self, best: _Seen, M, t, pool: list[_Seen]):
        out = []
        best_q = float(self._q(M, best.ends - t))
        for P in (2, 3):
            W = self._dir[P]  # (MC, k, P)
            for S in itertools.combinations(range(len(pool)), P):
                X = np.stack([pool[i].ends for i in S])  # (P, k, 3)
                for mode in ("per_point", "shared"):
                    w = W if mode == "per_point" else np.broadcast_to(W[:, :1, :], W.shape)
                    child = np.einsum("mkp,pkc->mkc", w, X)
                    out.append((self._gain(self._q(M, child - t), best_q, best), "mate", ([pool[i] for i in S], mode)))
        return out

    # ------------------------------------------------------------------ playing
    def run(self, budget: int) -> UserResult:
        """Create up to `budget` individuals (stopping at the goal); the best is the result."""
        if budget < 1:
            raise EvolutionError(f"budget must be >= 1 individual, got {budget}")
        randoms = 0
        while self.created < min(self.explore, budget):
            g, p = random_genome(self.frame, self.rng)
            self._store(g, "random", p, ())
            randoms += 1
        self._sync_population()
        while self.created < budget and self.errors[-1] > self.goal:
            ranked = self._ranked()
            t, ok = self._locate()
            located = bool(ok.all())
            M = self._metric(t, ok)
            moving = [s for s in ranked if not s.rigid]
            # translations of the main points explain the target: work on those (a rigid individual's
            # line between its main points follows its rotation, which the misses do not show)
            translating = located and len(moving) >= 2 and self._misfit < 0.5 * moving[0].total
            if not translating and ranked[0].total > self.explore_more and randoms < self.explore_cap \
                    and (self.rng.random() < 0.5 or not any(s.rigid for s in ranked[: self.pool])):
                # nothing explains the target yet (a twist?): look for other starting points
                g, p = random_genome(self.frame, self.rng)
                self._store(g, "random", p, ())
                randoms += 1
                self._sync_population()
                continue
            if not translating and any(s.rigid for s in ranked[:2]):
                # a rigid motion is the best lead: vary it by mating it with the others, as a whole
                rigid = [s for s in ranked if s.rigid]
                lead = rigid[0]
                others = [s for s in ranked[: self.pool + 2] if s is not lead]
                other = others[int(self.rng.integers(len(others)))]
                child, params = mate([lead.genome, other.genome], self.frame, self.rng, weights="shared")
                self._store(child, "mate", params, (lead.ident, other.ident))
                self._sync_population()
                continue
            best = moving[0] if translating else ranked[0]
            options = self._mutation_options(best, M, t, located)
            if located:
                options += self._mate_options(best, M, t, (moving if translating else ranked)[: self.pool])
            gain, op, what = max(options, key=lambda o: o[0])
            if op == "mate":
                parents, mode = what
                child, params = mate([s.genome for s in parents], self.frame, self.rng, weights=mode)
                self._store(child, "mate", params, tuple(s.ident for s in parents))
            else:
                q, link = what
                child, params = mutate(best.genome, q, self.frame, self.rng, link=link)
                self._store(child, "mutate", params, (best.ident,))
            self._sync_population()
        b = self._ranked()[0]
        return UserResult(self.created, b.total, b.ident, b.genome, b.total <= self.goal, dict(self.counts),
                          list(self.errors), self.goal)
