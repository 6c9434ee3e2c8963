"""The simulated user: a stand-in for the animator, for benchmarks and batch libraries.

It is given a target displacement field (V, 3) — e.g. a target OBJ with the mesh's
topology, minus the rest positions — and drives the same operators a person would,
judging each individual by its distance to the target:

    error_rel = ‖motion(1) − target‖ / ‖target‖   over all vertices, weight 1

How it plays (the way the paper's animators worked, §7):

1. **Recognise the kind of motion** the target is, as a person looking at it would:
   which main points stay put, and whether the moving ones move alike ("linked": a
   lift) or as mirror images in the rig's plane ("mirrored": a symmetric smile).
2. **Explore first**: ``explore`` individuals from the random operator (its shape
   priors are the good starting points) — up to twice that while none of them is of the
   target's kind. The best of that kind becomes the individual worked on (else the best
   of all); the best ``keep`` form the population.
3. **Then refine**: mostly *mutate* that individual. Like a person who sees where the
   line is off, it looks at each main point's end against the target there and sets
   the quality so the mean step is about ``step`` times that miss
   (``quality_for_radius``); points that should stay put are pinned (q = 1). A motion of
   the target's kind is varied in kind (linked or mirrored mutation, still points
   pinned); otherwise one main point at a time, the worse ones more often. As the error
   falls the qualities rise by themselves; after a run of failures the step shrinks (a
   person asks for subtler variations) and a success restores it.
4. Now and then (``mate_rate``, ``kind_mate_rate`` for motions of the target's kind) it
   *mates* the individual with another member of the population.

A child replaces the individual worked on when it is better (and still of the kind);
it joins the population when it beats the worst member. The run stops at ``goal`` or
when ``budget`` individuals exist; every individual counts, including those of the
exploration. All randomness comes from the given ``Generator``.

Measured (tests/evolution/test_evo_user.py, 2,562-vertex head, budget 60): targets of
the lift / pull / bulge kinds reach a mean error_rel of 0.093 (9 of 12 ≤ 0.1, 42.7
individuals); free 9-D targets mostly do not reach 0.1 within 60 — a (1+1) search with
uniform random step directions needs about 22 individuals per main point per tenfold
error reduction, even when it knows each point's exact miss.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from runtime.mesh import Mesh, read_obj_positions

from .errors import EvolutionError
from .genome import Genome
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
    best: int
    genome: Genome
    reached: bool
    operators: dict = field(default_factory=dict)
    errors: list = field(default_factory=list)  # best error after each individual

    def to_json(self) -> dict:
        return {
            "individuals": self.individuals,
            "error_rel": self.error_rel,
            "best": self.best,
            "reached": self.reached,
            "operators": self.operators,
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
        mate_rate: float = 0.05,
        link_cos: float = 0.8,
        kind_mate_rate: float = 0.25,
        own_miss: bool = True,
        explore_free: int = 6,
    ):
        target = np.asarray(target, np.float64)
        if target.shape != (material.mesh.n_vertices, 3):
            raise EvolutionError(f"target must have shape ({material.mesh.n_vertices}, 3), got {target.shape}")
        self.material, self.frame, self.rng, self.session = material, frame, rng, session
        self.explore, self.keep, self.goal, self.step, self.mate_rate = explore, keep, goal, step, mate_rate
        self.link_cos = link_cos
        self.kind_mate_rate = kind_mate_rate
        self.own_miss = own_miss
        self.explore_free = explore_free
        self.norm = float(np.linalg.norm(target))
        if not self.norm > 0.0:
            raise EvolutionError("the target does not move any vertex (zero displacement)")
        self._t_support = target[material.support].astype(np.float32)
        self._outside = max(self.norm**2 - float(np.sum(target[material.support] ** 2)), 0.0)
        self._t_line = target[material.line.vertices]  # (n, 3)
        # each line vertex belongs to the region of the main point nearest to it along the line
        arc, main = material.line.arc, material.line.main
        gap = np.abs(arc[:, None] - arc[main][None, :])
        if material.line.closed:
            gap = np.minimum(gap, material.line.length - gap)
        self._region = gap.argmin(axis=1)  # (n,)
        self.population: list[tuple[float, int, Genome]] = []
        self.created = 0
        self.counts = {"random": 0, "mutate": 0, "mate": 0}
        self.errors: list[float] = []

    def error(self, genome: Genome) -> float:
        """error_rel of a genome's motion at weight 1."""
        diff = self.material.end_offsets(genome) - self._t_support
        return float(np.sqrt(float(np.sum(diff.astype(np.float64) ** 2)) + self._outside) / self.norm)

    def misses(self, genome: Genome, vectors: bool = False):
        """(k,) how far (mesh units) each main point ends from the target there.

        The motion is exact at the line vertices, so this is what a person sees of the line
        itself. With ``own_miss=False``: the largest miss among the line vertices nearest
        to each main point. ``vectors=True`` adds (k, 3): the offset still wanted, summed
        over each main point's part of the line.
        """
        ends = self.frame.geometry.line_samples(genome)[:, -1, :]
        diff = self._t_line - ends
        err = np.linalg.norm(diff, axis=1)
        if self.own_miss:
            out = err[self.material.line.main]
        else:
            out = np.zeros(len(genome.paths))
            np.maximum.at(out, self._region, err)
        if not vectors:
            return out
        # with vectors: also the mean offset still wanted in each part, (k, 3)
        vec = np.zeros((len(out), 3))
        np.add.at(vec, self._region, diff)
        return out, vec

    def _parts(self, ends: np.ndarray) -> np.ndarray:
        """(k, 3) mean end offset of each main point's part of the line, from (n, 3) line ends."""
        out = np.zeros((self.material.line.n_main, 3))
        np.add.at(out, self._region, ends)
        return out / np.bincount(self._region, minlength=len(out))[:, None]

    def _target_structure(self) -> tuple[np.ndarray, str | None]:
        """What kind of motion the target is, as a person would see it: which main points
        stay put (k,) bool, and whether the line moves as one ("linked": all main points
        alike) or as mirror images ("mirrored").
        """
        t_main = self._t_line[self.material.line.main]  # (k, 3)
        mag = np.linalg.norm(t_main, axis=1)
        still = mag < 0.05 * mag.max()
        live = np.flatnonzero(~still)
        unit = t_main / np.maximum(mag, 1e-30)[:, None]
        line_mag = np.linalg.norm(self._t_line, axis=1)
        if len(live) >= 2 and (unit[live] @ unit[live].T).min() > 0.97 and mag[live].max() < 1.2 * mag[live].min():
            if np.abs(line_mag - line_mag.mean()).max() < 0.2 * line_mag.mean():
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

    def run(self, budget: int) -> UserResult:
        """Create up to `budget` individuals (stopping at the goal); the best is the result."""
        if budget < 1:
            raise EvolutionError(f"budget must be >= 1 individual, got {budget}")
        self.structure = self._target_structure()
        structured = self.structure[1] is not None or bool(self.structure[0].any())
        # the individual being worked on: the best of the target's kind if one turns up
        parent: tuple[float, int, Genome] | None = None
        limit = min(2 * self.explore if structured else self.explore_free, budget)
        while self.created < limit:
            g, p = random_genome(self.frame, self.rng)
            (ident,) = self._store([(g, "random", p, ())])
            self._offer(ident, g)
            if structured and self._fits(g):
                err = self.error(g)
                if parent is None or err < parent[0]:
                    parent = (err, ident, g)
            if self.created >= (self.explore if structured else self.explore_free) and (parent is not None or not structured):
                break
        in_kind = parent is not None
        if parent is None:
            parent = self.population[0]
        self._sync_population()
        scale, failures = 1.0, 0
        while self.created < budget and self.population[0][0] > self.goal:
            if not in_kind and self.population[0][0] < parent[0]:
                parent = self.population[0]
            p_err, p_id, p_genome = parent
            others = [x for x in self.population if x[1] != p_id and (not in_kind or self._fits(x[2]))]
            if others and self.rng.random() < (self.kind_mate_rate if in_kind else self.mate_rate):
                other = others[int(self.rng.integers(len(others)))]
                child, params = mate([p_genome, other[2]], self.frame, self.rng)
                made = [(child, "mate", params, (p_id, other[1]))]
            else:
                q, link = self._qualities(p_genome, scale)
                child, params = mutate(p_genome, q, self.frame, self.rng, link=link)
                made = [(child, "mutate", params, (p_id,))]
            (ident,) = self._store(made)
            self._offer(ident, child)
            err = self.error(child)
            if err < p_err and (not in_kind or self._fits(child)):
                parent = (err, ident, child)
                scale, failures = 1.0, 0
            else:
                failures += 1
                if failures % 8 == 0:
                    scale *= 0.7
            self._sync_population()
        err, best_id, best = self.population[0]
        return UserResult(self.created, err, best_id, best, err <= self.goal, dict(self.counts), list(self.errors))
