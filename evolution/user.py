"""The simulated user: a stand-in for the animator, for benchmarks and batch libraries.

It is given a target displacement field (V, 3) — e.g. a target OBJ with the mesh's
topology, minus the rest positions — and drives the same operators a person would.

**What it may see.** Like a person comparing each descendant with the expression they
imagine, it observes, for the individuals *it created* and only those, their total error

    error_rel = ‖motion(1) − target‖ / ‖target‖   over all vertices, weight 1

and their *miss* at each main point (how far the line ends from where it should there —
the motion is exact at line vertices, so this is the error a person sees at that point).
It knows its own individuals' genomes, hence where their main points end. It never reads
the hidden genome, nor the target anywhere but through these errors (``error``,
``_miss``), and it creates individuals only through the operators (random with a shape
prior, mutate with qualities and a link, mate with parents and a weight mode); every one
counts towards the budget.

How it plays (the way the paper's animators worked, §7):

1. **Explore first**: ``explore`` individuals from the random operator.
2. **See what kind of motion the target is**, as a person looking at it would. A miss is
   the distance from a known point (the individual's main-point end) to the wanted end,
   so four or more individuals whose ends are not in one plane *locate* the wanted end of
   each main point (trilateration, ``locate``). From those: which main points stay put,
   and whether the moving ones move alike ("linked": a lift) or as mirror images in the
   rig's plane ("mirrored": a symmetric smile). It then asks the random operator for
   that shape (lift, bulge, pull, mirror — ``ask_shapes``) until one turns up that is
   no worse than no motion at all (error ≤ ``start_ok``; at most ``start_cap``
   individuals in all by then); the best of the target's kind becomes the individual
   worked on. (Refining from a start worse than the rest pose costs more than it gains: a
   symmetric target a sixth the size of a random mirror prior is ~3 away from it.)
3. **Is it a turn?** (``twists``, with ``ask_shapes``) A target that is neither still anywhere nor linked may
   be a whole-line twist — and a twist about the line's chord is mirror-symmetric, so it
   looks "mirrored" by its main points alone. The user asks for one random twist if it
   has none (one individual), which tells it how the operator's twists turn the line
   (axis and pivot, from that individual's own genome), and checks whether turning the
   main points by one angle about that axis lands them on the located wanted ends
   (``_twist_fit``, within 2 %). If so it has the target's angle θ, and it closes in on it
   (``_twist_step``): of its whole-line twists it mates the two that bracket θ most tightly
   (shared weights: the child turns by a uniform angle between its parents', about the
   same axis and pivot — still a twist), or asks for another twist while none bracket θ.
   Each blend shrinks the bracket; the error falls about tenfold in 5–8 individuals.
   Mutating a rotation would tilt its axis and move the pivot (the line's ends far more
   than the twist itself), so for twists it does not mutate.
4. **Then refine**: mostly *mutate* that individual. It sets each point's quality so the
   mean step is ``step`` times that point's miss (``quality_for_radius``); points that
   should stay put are pinned (q = 1); a motion of the target's kind is varied in kind
   (linked or mirrored mutation); otherwise one main point at a time, the worse ones more
   often. As the error falls the qualities rise by themselves; after a run of failures
   the step shrinks (a person asks for subtler variations) and a success restores it.
   Now and then (``mate_rate``) it *mates* the individual with another member of the
   population, with per-main-point weights (``mate_weights``). Once the wanted ends are
   located it does not explore at random any more (a random individual is far from ends it
   already knows).
5. **Without the twist check** (``twists=False``, the earlier strategy): when the main
   points are nearly where they should be but the error stays high (``explore_more``) it
   takes the line for turning, asks for random twists and blends the ones it finds; when
   it is lost (above ``explore_lost`` for ``patience`` individuals) it explores too.

A child replaces the individual worked on when it is better (and still of the kind); it
joins the population (the best ``keep``) when it beats the worst member. The run stops at
``goal`` or when ``budget`` individuals exist. All randomness comes from the given
``Generator``, so a run is reproducible from its seed.

Measured (2,562-vertex head, mouth line, budget 60, error at 60; the table in the note of
issue 3): targets drawn as the random operator draws them, mean error_rel 0.022 over seeds
0–19 and 0.024 over 0–39 (median 0.001 / 0.004; 90 % reach 0.1), 0.039 over 40–79. Per kind
(20 seeds): twist 0.002 (all reach 0.1, in ~15 individuals), lift 0.008, bulge 0.009,
pull 0.008 (95–100 % reach it), mirror 0.060 (80 %), free 9-D 0.154 (20 %). Free targets
are the limit of the operators themselves: a mutation step is uniform on a sphere, so even
a user who knows each point's exact miss needs ~19 individuals per main point per tenfold
error reduction (expected log-progress of a uniform sphere step at the best radius, 0.8 ×
the miss: 0.12 per individual), ~58 for the three points of a free line. (Blending near
misses that err on different sides does not beat that: planned Dirichlet blends gained
what was expected at the main points but little in the error, which weighs the middle of
the line ~3× its ends, and made free and mirror targets worse — measured, not kept.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from runtime.mesh import Mesh, read_obj_positions

from .errors import EvolutionError
from .genome import Genome, MainPath, rotate
from .material import Material
from .operators import LineFrame, mate, mutate, quality_for_radius, random_genome
from .session import NewIndividual, Session

__all__ = ["SimulatedUser", "UserResult", "target_from_obj"]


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
    best: int | None
    genome: Genome
    reached: bool
    operators: dict = field(default_factory=dict)
    errors: list = field(default_factory=list)  # best error after each individual
    goal: float = 0.1
    rest: bool = False  # no individual beat the rest pose: `genome` is the zero genome, `best` None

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
            "rest": self.rest,
        }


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
        explore: int = 6,
        keep: int = 4,
        goal: float = 0.1,
        step: float = 0.75,
        mate_rate: float = 0.02,
        link_cos: float = 0.8,
        kind_mate_rate: float = 0.0,
        explore_more: float = 0.4,
        explore_lost: float = 0.6,
        explore_cap: int = 30,
        patience: int = 8,
        mate_weights: str = "per_point",
        ask_shapes: bool = True,
        twists: bool = True,
        start_ok: float = 0.9,
        start_cap: int = 12,
    ):
        target = np.asarray(target, np.float64)
        if target.shape != (material.mesh.n_vertices, 3):
            raise EvolutionError(f"target must have shape ({material.mesh.n_vertices}, 3), got {target.shape}")
        self.material, self.frame, self.rng, self.session = material, frame, rng, session
        self.explore, self.keep, self.goal, self.step, self.mate_rate = explore, keep, goal, step, mate_rate
        self.link_cos = link_cos
        self.kind_mate_rate = kind_mate_rate
        self.explore_more, self.explore_cap, self.patience = explore_more, explore_cap, patience
        self.explore_lost = explore_lost
        self.mate_weights = mate_weights
        self.ask_shapes = ask_shapes
        self.twists = twists
        self.start_ok, self.start_cap = start_ok, start_cap
        self.norm = float(np.linalg.norm(target))
        if not self.norm > 0.0:
            raise EvolutionError("the target does not move any vertex (zero displacement)")
        self._t_support = target[material.support].astype(np.float32)
        self._outside = max(self.norm**2 - float(np.sum(target[material.support] ** 2)), 0.0)
        self._t_main = target[material.line.vertices[material.line.main]]  # (k, 3): only for the misses
        self._seen_ends: list[np.ndarray] = []  # (k, 3) main-point ends of each individual it created
        self._seen_miss: list[np.ndarray] = []  # (k,) its misses
        self._rigid: list[tuple[float, int, Genome]] = []  # the rigid individuals it created
        self._twisted = False  # whether it has seen that translations of the main points do not suffice
        self._made: list[tuple[float, int, Genome]] = []  # every individual it created, with its error
        self.twist_angle: float | None = None  # the target's turn, once it has taken it for a twist
        self._checked_twist = False  # whether it has checked if the target is a twist
        self.population: list[tuple[float, int, Genome]] = []
        self.created = 0
        self.counts = {"random": 0, "mutate": 0, "mate": 0}
        self.errors: list[float] = []

    def error(self, genome: Genome) -> float:
        """error_rel of a genome's motion at weight 1."""
        diff = self.material.end_offsets(genome) - self._t_support
        return float(np.sqrt(float(np.sum(diff.astype(np.float64) ** 2)) + self._outside) / self.norm)

    def _ends(self, genome: Genome) -> np.ndarray:
        """(k, 3) where the genome's main points end (mesh units): known from the genome itself."""
        main = self.frame.geometry.main_rest
        return np.stack([p.end(main[j]) for j, p in enumerate(genome.paths)])

    def _miss(self, genome: Genome) -> np.ndarray:
        """(k,) how far (mesh units) each main point of an individual ends from where it should.

        The motion is exact at the line vertices, so this is the error a person sees at each
        main point; it is looked at only for individuals the user created (``_offer``).
        """
        return np.linalg.norm(self._t_main - self._ends(genome), axis=1)

    def misses(self, genome: Genome, vectors: bool = False):
        """(k,) the misses of one of its individuals; ``vectors=True`` adds (k, 3) the offsets still
        wanted — where it has located the wanted ends (``locate``), else zeros."""
        ends = self._ends(genome)
        miss = self._miss(genome)
        if not vectors:
            return miss
        t, ok = self.locate()
        vec = np.where(ok[:, None], t - ends, 0.0)
        return miss, vec

    def locate(self) -> tuple[np.ndarray, np.ndarray]:
        """(k, 3) where each main point should end, and (k,) bool where that is determined.

        Only from what it has seen: a miss is the distance from a known point (an individual's
        main-point end) to the wanted end, so four or more individuals with main-point ends not in
        one plane locate it (trilateration: differences of |x_i − t|² = miss_i² are linear in t;
        least squares, then a few Gauss–Newton steps on the distances).
        """
        n_seen = len(self._seen_ends)
        cached = getattr(self, "_located", None)
        if cached is not None and cached[0] == n_seen:
            return cached[1].copy(), cached[2].copy()
        out, ok = self._locate()
        self._located = (n_seen, out, ok)
        return out.copy(), ok.copy()

    def _locate(self) -> tuple[np.ndarray, np.ndarray]:
        k = self.material.line.n_main
        out = np.zeros((k, 3))
        ok = np.zeros(k, bool)
        if len(self._seen_ends) < 4:
            return out, ok
        X = np.stack(self._seen_ends) / self.frame.d_max  # (N, k, 3)
        m = np.stack(self._seen_miss) / self.frame.d_max  # (N, k)
        for j in range(k):
            x, mj = X[:, j], m[:, j]
            b = np.sum(x * x, axis=1) - mj**2
            A = 2.0 * (x - x.mean(axis=0))
            sol, _, rank, sv = np.linalg.lstsq(A, b - b.mean(), rcond=None)
            if rank < 3 or sv[-1] < 1e-3 * sv[0]:
                continue
            t = sol
            for _ in range(3):
                d = np.linalg.norm(x - t, axis=1)
                J = (t - x) / np.maximum(d, 1e-12)[:, None]
                t = t + np.linalg.lstsq(J, mj - d, rcond=None)[0]
            if np.max(np.abs(np.linalg.norm(x - t, axis=1) - mj)) < 1e-4:
                out[j], ok[j] = t * self.frame.d_max, True
        return out, ok

    def _target_structure(self) -> tuple[np.ndarray, str | None]:
        """What kind of motion the target is, as a person would see it: which main points
        stay put (k,) bool, and whether the line moves as one ("linked": all main points
        alike) or as mirror images ("mirrored") — from the located wanted ends; nothing
        while they are not all located.
        """
        k = self.material.line.n_main
        t_main, ok = self.locate()
        if not ok.all():
            return np.zeros(k, bool), None
        mag = np.linalg.norm(t_main, axis=1)
        still = mag < 0.05 * mag.max()
        live = np.flatnonzero(~still)
        unit = t_main / np.maximum(mag, 1e-30)[:, None]
        if len(live) >= 2 and (unit[live] @ unit[live].T).min() > 0.97 and mag[live].max() < 1.2 * mag[live].min():
            return still, "linked"
        if self.frame.rig_plane and len(live) >= 2:
            n, pairs = self.frame.normal, self.frame.pairs
            mirrored = t_main[pairs] - 2.0 * (t_main[pairs] @ n)[:, None] * n
            if np.linalg.norm(mirrored - t_main, axis=1).max() < 0.1 * mag.max():
                return still, "mirrored"
        return still, None

    def _fits(self, genome: Genome) -> bool:
        """Whether `genome` is of the target's kind (same still points, same linking)."""
        still, link = self.structure
        if any(p.kind != "translation" for p in genome.paths):
            return False
        if any(any(p.T) for p, s in zip(genome.paths, still) if s):
            return False
        if link == "linked":
            return len({p for p, s in zip(genome.paths, still) if not s}) == 1
        if link == "mirrored":
            from .operators import mirror_symmetric

            sym = mirror_symmetric(genome, self.frame)
            a = np.array([p.T for p in genome.paths])
            b = np.array([p.T for p in sym.paths])
            return bool(np.abs(a - b).max() < 1e-9 * self.frame.d_max)
        return bool(still.any())

    def _qualities(self, genome: Genome, scale: float) -> tuple[np.ndarray, str | None]:
        """Qualities (k,) and link for the next mutation of `genome`, from what is off where.

        If every part of the line is off the same way, vary the whole line together
        ("linked"); if the parts are off as mirror images, vary it symmetrically
        ("mirrored"); otherwise vary one part, the worse parts more often.
        """
        miss, vec = self.misses(genome, vectors=True)
        k = len(miss)
        unit = vec / np.maximum(np.linalg.norm(vec, axis=1, keepdims=True), 1e-30)
        d_max = self.frame.d_max
        still, link = self.structure
        if self._fits(genome) and (link or still.any()):
            # vary the motion in kind: still parts pinned, linked parts together, mirrored parts mirrored
            live = np.flatnonzero(~still)
            if link == "linked":
                q = np.where(still, 1.0, quality_for_radius(self.step * scale * miss[live].mean(), d_max))
                return q, "linked"
            if link == "mirrored":
                pairs = self.frame.pairs
                q = np.array([quality_for_radius(self.step * scale * 0.5 * (miss[j] + miss[pairs[j]]), d_max) for j in range(k)])
                # one pair (or the point on the plane) at a time
                groups = sorted({tuple(sorted((j, int(pairs[j])))) for j in live})
                weights = np.array([miss[list(g)].max() ** 2 for g in groups])
                pick = groups[self._pick(weights)]
                q = np.where(np.isin(np.arange(k), pick), q, 1.0)
                return q, "mirrored"
            j = int(live[self._pick(miss[live] ** 2)])
            q = np.ones(k)
            q[j] = quality_for_radius(self.step * scale * miss[j], d_max)
            return q, None
        if np.min(unit @ unit.T) > self.link_cos:
            return np.full(k, quality_for_radius(self.step * scale * miss.mean(), d_max)), "linked"
        n, pairs = self.frame.normal, self.frame.pairs
        mirrored = unit[pairs] - 2.0 * (unit[pairs] @ n)[:, None] * n
        if self.frame.rig_plane and np.min(np.sum(mirrored * unit, axis=1)) > self.link_cos:
            q = np.array([quality_for_radius(self.step * scale * 0.5 * (miss[j] + miss[pairs[j]]), d_max) for j in range(k)])
            return q, "mirrored"
        j = self._pick(miss**2)
        q = np.ones(k)
        q[j] = quality_for_radius(self.step * scale * miss[j], d_max)
        return q, None

    def _pick(self, weights: np.ndarray) -> int:
        """An index drawn with probability ∝ weights (uniform when they are all 0)."""
        total = float(np.sum(weights))
        p = weights / total if total > 0 else np.full(len(weights), 1.0 / len(weights))
        return int(self.rng.choice(len(weights), p=p))

    def _store(self, made: list[tuple[Genome, str, dict, tuple[int, ...]]]) -> list[int]:
        if self.session is not None:
            ids = self.session.add([NewIndividual(g, op, p, parents) for g, op, p, parents in made])
        else:
            ids = list(range(self.created + 1, self.created + 1 + len(made)))
        self.created += len(made)
        for _, op, _, _ in made:
            self.counts[op] += 1
        return ids

    def _offer(self, ident: int, genome: Genome) -> bool:
        err = self.error(genome)
        self._seen_ends.append(self._ends(genome))
        self._seen_miss.append(self._miss(genome))
        if any(p.kind == "rigid" for p in genome.paths):
            self._rigid.append((err, ident, genome))
        self._made.append((err, ident, genome))
        better = len(self.population) < self.keep or err < self.population[-1][0]
        improved = not self.population or err < self.population[0][0]
        if better:
            self.population.append((err, ident, genome))
            self.population.sort(key=lambda x: (x[0], x[1]))
            del self.population[self.keep :]
        self.errors.append(self.population[0][0])
        return improved

    def _sync_population(self) -> None:
        if self.session is not None:
            ids = [i for _, i, _ in self.population]
            if ids != self.session.population:
                self.session.set_population(ids)

    def _wanted_shape(self) -> str | None:
        """The shape prior matching the kind of motion the target was taken for (``ask_shapes``)."""
        still, link = self.structure
        k = len(still)
        if link == "linked":
            return "lift"
        if link == "mirrored":
            return "mirror"
        if not self.material.line.closed and still.sum() == k - 1:
            return "bulge" if not still[k // 2] else "pull"
        return None

    def _lead(self, current):
        """The individual to work on outside the target's kind: the best translation motion, unless a
        rigid one is clearly better (mutating a rotation moves the line's ends a lot, so a rigid lead
        is only worth it when the target looks like one)."""
        rigid = [x for x in self.population if any(p.kind == "rigid" for p in x[2].paths)]
        moving = [x for x in self.population if x not in rigid]
        if current is not None:
            (rigid if any(p.kind == "rigid" for p in current[2].paths) else moving).append(current)
        rigid.sort(key=lambda x: (x[0], x[1]))
        moving.sort(key=lambda x: (x[0], x[1]))
        if moving and (not rigid or rigid[0][0] >= 0.7 * moving[0][0]):
            return moving[0]
        return rigid[0]

    # ------------------------------------------------------------------ twists

    @staticmethod
    def _whole_twist(genome: Genome) -> tuple[np.ndarray, np.ndarray] | None:
        """(ω, pivot) if `genome` turns the whole line rigidly (every main point the same rotation,
        no translation), else None — read off its own genome."""
        p0 = genome.paths[0]
        if p0.kind != "rigid" or any(p0.T) or not any(p0.omega):
            return None
        for p in genome.paths[1:]:
            if p.kind != "rigid" or any(p.T) or not np.allclose(p.omega, p0.omega, rtol=0, atol=1e-12) \
                    or not np.allclose(p.pivot, p0.pivot, rtol=0, atol=1e-9):
                return None
        return np.array(p0.omega), np.array(p0.pivot)

    def _twist_frame(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(unit axis, pivot) of the first whole-line twist it created (None before it has one)."""
        for _, _, g in self._made:
            tw = self._whole_twist(g)
            if tw is not None:
                return tw[0] / np.linalg.norm(tw[0]), tw[1]
        return None

    def _twists(self) -> list[tuple[float, float, int, Genome]]:
        """(signed angle, error, id, genome) of its whole-line twists about the first one's axis."""
        fr = self._twist_frame()
        out = []
        if fr is None:
            return out
        axis, pivot = fr
        for err, ident, g in self._made:
            tw = self._whole_twist(g)
            if tw is None or not np.allclose(tw[1], pivot, rtol=0, atol=1e-9 * self.frame.d_max):
                continue
            a = float(tw[0] @ axis)
            if np.linalg.norm(tw[0] - a * axis) <= 1e-9 * max(abs(a), 1e-12):
                out.append((a, err, ident, g))
        return out

    def _twist_fit(self) -> float | None:
        """The angle of a whole-line twist (about its own twists' axis and pivot) whose main-point ends
        are the located wanted ends, if one fits them (within 2 % of their size); else None.

        A person sees the line turn; the user sees it as: the wanted ends (``locate``) lie where turning
        the line by one angle about that axis takes the main points."""
        fr = self._twist_frame()
        t, ok = self.locate()
        if fr is None or not ok.all():
            return None
        axis, pivot = fr
        v = self.frame.geometry.main_rest

        def resid(phi):
            phi = np.atleast_1d(phi)[:, None, None]
            ends = rotate(phi * axis, (v - pivot)[None]) + pivot - v[None]
            return np.sum((ends - t[None]) ** 2, axis=(1, 2))

        grid = np.linspace(-np.pi, np.pi, 2001)
        r = resid(grid)
        i = int(np.argmin(r))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        for _ in range(60):  # golden-section refinement
            a, b = lo + 0.382 * (hi - lo), lo + 0.618 * (hi - lo)
            if resid(a)[0] < resid(b)[0]:
                hi = b
            else:
                lo = a
        phi = 0.5 * (lo + hi)
        size = float(np.linalg.norm(t))
        if size > 0 and np.sqrt(resid(phi)[0]) < 0.02 * size:
            return float(phi)
        return None

    def _check_twist(self, budget: int, explore_one) -> None:
        """Whether the target is a turn of the whole line (sets ``twist_angle``). Only a target whose
        wanted ends are neither still nor linked can be one; to know how its twists turn, it asks the
        random operator for a twist first if it has none yet (one individual)."""
        if not (self.twists and self.ask_shapes) or self.twist_angle is not None:
            return
        still, link = self.structure
        if link == "linked" or still.any() or not self.locate()[1].all():
            return
        if self._twist_frame() is None:
            if self.created >= budget:
                return
            explore_one("twist")
        self.twist_angle = self._twist_fit()
        self._checked_twist = True  # it has looked: a turn or not, it knows

    def _twist_step(self, theta: float) -> None:
        """One individual towards a twist by `theta`: mate the two twists that bracket it most tightly
        (shared weights: the child turns by a uniform angle between theirs), else ask for a twist."""
        tw = self._twists()
        below = [x for x in tw if x[0] <= theta]
        above = [x for x in tw if x[0] >= theta]
        best, pair = np.inf, None
        for a in below:
            for b in above:
                if b[0] - a[0] <= 0:
                    continue
                e = ((theta - a[0]) ** 2 + (b[0] - theta) ** 2) / (2.0 * (b[0] - a[0]))
                if e < best:
                    best, pair = e, (a, b)
        if pair is None:
            g, p = random_genome(self.frame, self.rng, "twist")
            (ident,) = self._store([(g, "random", p, ())])
            self._offer(ident, g)
            return
        a, b = pair
        child, params = mate([a[3], b[3]], self.frame, self.rng, weights="shared")
        (ident,) = self._store([(child, "mate", params, (a[2], b[2]))])
        self._offer(ident, child)

    def run(self, budget: int) -> UserResult:
        """Create up to `budget` individuals (stopping at the goal); the best is the result."""
        if budget < 1:
            raise EvolutionError(f"budget must be >= 1 individual, got {budget}")
        self.structure = (np.zeros(self.material.line.n_main, bool), None)
        randoms = 0

        def explore_one(shape=None):
            nonlocal randoms
            g, p = random_genome(self.frame, self.rng, shape if self.ask_shapes else None)
            (ident,) = self._store([(g, "random", p, ())])
            self._offer(ident, g)
            randoms += 1
            return ident, g

        # explore: a few random individuals; then see what kind of motion the target is, and
        # explore on (up to twice as long) while none of that kind has turned up
        while self.created < min(self.explore, budget):
            explore_one()
        self.structure = self._target_structure()
        self._check_twist(budget, explore_one)
        structured = self.structure[1] is not None or bool(self.structure[0].any())
        parent: tuple[float, int, Genome] | None = None
        if structured and self.twist_angle is None:
            fitting = sorted((x for x in self._made if self._fits(x[2])), key=lambda x: (x[0], x[1]))
            parent = fitting[0] if fitting else None
            # one of the kind that is not worse than no motion at all (error 1) is a start worth refining
            while (parent is None or parent[0] > self.start_ok) and self.created < min(self.start_cap, budget):
                ident, g = explore_one(self._wanted_shape())
                if self._fits(g):
                    err = self.error(g)
                    if parent is None or err < parent[0]:
                        parent = (err, ident, g)
        in_kind = parent is not None
        if parent is None:
            parent = self._lead(None)
        self._sync_population()
        scale, failures, since = 1.0, 0, 0
        located = bool(self.locate()[1].all())
        while self.created < budget and self.population[0][0] > self.goal:
            if not located:
                # not located yet (too few distinct main-point ends so far): look again
                located = bool(self.locate()[1].all())
                if located:
                    self.structure = self._target_structure()
                    self._check_twist(budget, explore_one)
                    structured = self.structure[1] is not None or bool(self.structure[0].any())
                    fitting = [x for x in self.population if self._fits(x[2])] if structured else []
                    if fitting:
                        parent, in_kind = fitting[0], True
            if self.twist_angle is not None:
                # the target turns the line: close in on its angle by blending bracketing twists
                self._twist_step(self.twist_angle)
                self._sync_population()
                continue
            if not in_kind and self.population[0][0] < parent[0]:
                parent = self._lead(parent)
            lead = self.population[0]
            if in_kind and any(pt.kind == "rigid" for pt in lead[2].paths) and lead[0] < 0.7 * parent[0] \
                    and not self._checked_twist:
                # a rigid motion (a twist) beats everything of the kind it took the target for
                parent, in_kind = lead, False
            # far off although the main points are nearly where they should be: no translation of
            # the main points explains the target (a twist?); ask for new starting points now and
            # then, as a person would
            t_main, ok = self.locate()
            twisted = False
            if ok.all() and parent[0] > self.explore_more and not self.twists:
                rel = float(np.linalg.norm(self.misses(parent[2])) / max(np.linalg.norm(t_main), 1e-30))
                twisted = rel < 0.5 * parent[0] and not any(pt.kind == "rigid" for pt in parent[2].paths)
                self._twisted = self._twisted or twisted
            lost = parent[0] > self.explore_lost and since >= self.patience and not (self.twists and located)
            if (twisted or lost) and randoms < self.explore_cap and self.rng.random() < 0.5:
                ident, g = explore_one("twist" if twisted else None)
                err = self.error(g)
                if err < parent[0] and not in_kind:
                    parent = (err, ident, g)
                    since = 0
                self._sync_population()
                continue
            p_err, p_id, p_genome = parent
            p_rigid = any(pt.kind == "rigid" for pt in p_genome.paths)
            if p_rigid and not in_kind and (self._twisted or p_err > 1.0):
                # a rotation leads: varying it by mutation moves the line's ends far more than a twist
                # does, so (like a person) ask for more twists and blend the rotations found (mating
                # rotations as a whole keeps them rotations of the whole line)
                rigid = sorted(self._rigid, key=lambda x: (x[0], x[1]))
                mates = [x for x in rigid if x[1] != p_id]
                if randoms < self.explore_cap and (not mates or self.rng.random() < 0.35):
                    ident, g = explore_one("twist")
                    err = self.error(g)
                    if err < parent[0]:
                        parent = (err, ident, g)
                    self._sync_population()
                    continue
                if mates:
                    other = mates[int(self.rng.integers(min(len(mates), 3)))]
                    child, params = mate([p_genome, other[2]], self.frame, self.rng, weights="shared")
                    (ident,) = self._store([(child, "mate", params, (p_id, other[1]))])
                    self._offer(ident, child)
                    err = self.error(child)
                    if err < p_err:
                        parent = (err, ident, child)
                    self._sync_population()
                    continue
            others = [x for x in self.population if x[1] != p_id and (not in_kind or self._fits(x[2]))]
            if others and self.rng.random() < (self.kind_mate_rate if in_kind else self.mate_rate):
                other = others[int(self.rng.integers(len(others)))]
                shared = in_kind or any(pt.kind == "rigid" for pt in p_genome.paths)
                child, params = mate([p_genome, other[2]], self.frame, self.rng,
                                     weights="shared" if shared else self.mate_weights)
                made = [(child, "mate", params, (p_id, other[1]))]
            else:
                q, link = self._qualities(p_genome, scale)
                child, params = mutate(p_genome, q, self.frame, self.rng, link=link)
                made = [(child, "mutate", params, (p_id,))]
            (ident,) = self._store(made)
            self._offer(ident, child)
            err = self.error(child)
            since += 1
            if err < p_err and (not in_kind or self._fits(child)):
                if err < 0.8 * p_err:
                    since = 0
                parent = (err, ident, child)
                scale, failures = 1.0, 0
            else:
                failures += 1
                if failures % 8 == 0:
                    scale *= 0.7
            self._sync_population()
        err, best_id, best = self.population[0]
        # never worse than the rest pose (error_rel 1, which needs no individual): the result is then the
        # zero genome, flagged ``rest``, with no individual id; the best-so-far curve counts rest too
        rest = err > 1.0
        if rest:
            err, best_id = 1.0, None
            best = Genome(best.line, tuple(MainPath() for _ in best.paths), best.samples)
        return UserResult(self.created, err, best_id, best, err <= self.goal, dict(self.counts),
                          [min(e, 1.0) for e in self.errors], self.goal, rest)
