"""Running a simulated user on a motion space, and measuring it: the harness of `evolve --auto`
and of ``bench/search.py``.

Two users play on any `MotionSpace` (one line or several, fixed material or genes):

- ``perceptual`` (`evolution.perceptual`, the default): judges rendered views only.
- ``oracle`` (`OracleUser` here): an upper bound no person reaches. It reads the exact
  error_rel of each individual it makes and the exact vector from each main point's end
  to where the target puts it. It explores ``explore`` random individuals, then refines
  the best: in a space with material genes, now and then (``gene_rate``) a mutation of the
  material alone (all slots pinned, each gene stepped with probability ½); else a mutation whose per-slot qualities make the step ``step`` × that slot's miss
  (``operators.quality_for_radius``), now and then (``mate_rate``) a per-point mating with
  another of the ``keep`` best; a child replaces the lead when it is better; the step
  shrinks by 0.7 after every 8 failures in a row and comes back on a success. It keeps
  the rest pose when nothing beats it.
  (For one line with the paper's fixed material, ``evolve --user oracle`` runs the richer
  `evolution.user.SimulatedUser` instead: trilateration, twist fits — the earlier oracle.)

The harness holds the target. It hands the perceptual user only pictures
(`perceive.Perceiver.picture`), computes error_rel of each user's choice after every
individual (`RunErrors`), and the least-squares floor of the space (`evolution.floor`).
It never returns worse than the rest pose: a choice that measures above error_rel 1 (the
perceptual user keeps what *looks* better than rest) is replaced by the rest pose, and
the errors it reports after each individual are capped at 1 the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import EvolutionError
from .operators import quality_for_radius
from .perceptual import PerceptualResult, RunErrors, evaluate_run
from .session import NewIndividual, Session

__all__ = ["OracleUser", "run_search", "SearchRun", "USERS"]

USERS = ("perceptual", "oracle")


class OracleUser:
    """The upper-bound user on a MotionSpace (see the module docstring). target: (V, 3) float64."""

    def __init__(self, space, target: np.ndarray, rng: np.random.Generator, *, session: Session | None = None,
                 explore: int = 6, keep: int = 4, step: float = 0.75, mate_rate: float = 0.05,
                 gene_rate: float = 0.25, goal: float = 0.0):
        target = np.asarray(target, np.float64)
        if target.shape != (space.mesh.n_vertices, 3):
            raise EvolutionError(f"target must have shape ({space.mesh.n_vertices}, 3), got {target.shape}")
        self.space, self.rng, self.session = space, rng, session
        self.norm = float(np.linalg.norm(target))
        if not self.norm > 0:
            raise EvolutionError("the target does not move any vertex (zero displacement)")
        self._t_sup = target[space.support]
        self._outside = max(self.norm**2 - float(np.sum(self._t_sup**2)), 0.0)
        self._t_main = target[space.slots]
        self.explore, self.keep, self.step, self.mate_rate = explore, keep, step, mate_rate
        self.goal = float(goal)  # it stops once its best is at or below this error_rel
        self.gene_rate = gene_rate if space.bounds.evolvable else 0.0
        self.created = 0
        self.counts = {"random": 0, "mutate": 0, "mate": 0}

    def error(self, genome) -> float:
        diff = self.space.end_offsets(genome).astype(np.float64) - self._t_sup
        return float(np.sqrt(float(np.sum(diff**2)) + self._outside) / self.norm)

    def _make(self, genome, op, params, parents, choices, genomes, pop):
        if self.session is not None:
            (ident,) = self.session.add([NewIndividual(genome, op, params, parents)])
        else:
            ident = self.created + 1
        self.created += 1
        self.counts[op] += 1
        err = self.error(genome)
        genomes[ident] = genome
        pop.append((err, ident, genome))
        pop.sort(key=lambda x: (x[0], x[1]))
        del pop[self.keep:]
        choices.append(pop[0][1] if pop[0][1] != 0 else None)
        return err, ident

    def run(self, budget: int) -> PerceptualResult:
        if budget < 1:
            raise EvolutionError(f"budget must be >= 1 individual, got {budget}")
        sp, rng = self.space, self.rng
        choices, genomes, pop = [], {}, []
        rest = sp.rest()
        pop.append((1.0, 0, rest))  # the rest pose (id 0, not an individual) is always there to start from
        while self.created < min(self.explore, budget):
            g, p = sp.random(rng)
            self._make(g, "random", p, (), choices, genomes, pop)
        scale, failures = 1.0, 0
        genes_free = sp.free_genes() if self.gene_rate > 0 else ()
        self._gene, self._dir = 0, {g: 1 for g in genes_free}
        if not genes_free:
            self.gene_rate = 0.0
        while self.created < budget and pop[0][0] > self.goal:
            lead_err, lead_id, lead = pop[0]
            others = pop[1:]
            if others and rng.random() < self.mate_rate:
                other = others[int(rng.integers(len(others)))]
                child, params = sp.mate([lead, other[2]], rng)
                parents = tuple(i for i in (lead_id, other[1]) if i)
                err, ident = self._make(child, "mate", params, parents, choices, genomes, pop)
            elif rng.random() < self.gene_rate:  # the material only: one gene one step, as at a slider
                gene = genes_free[self._gene % len(genes_free)]
                child, params = sp.step_gene(lead, gene, self._dir[gene])
                err, ident = self._make(child, "mutate", params, (lead_id,) if lead_id else (), choices,
                                        genomes, pop)
                if err >= lead_err:  # not better: the other way next time, and the next gene
                    self._dir[gene] = -self._dir[gene]
                    self._gene += 1
            else:
                miss = np.linalg.norm(self._t_main - sp.main_ends(lead), axis=1)
                q = np.array([quality_for_radius(self.step * scale * m, sp.d_max) for m in miss])
                child, params = sp.mutate(lead, q, rng)
                err, ident = self._make(child, "mutate", params, (lead_id,) if lead_id else (), choices,
                                        genomes, pop)
            if err < lead_err:
                scale, failures = 1.0, 0
            else:
                failures += 1
                if failures % 8 == 0:
                    scale *= 0.7
            if self.session is not None:
                ids = [i for _, i, _ in pop if i]
                if ids != self.session.population:
                    self.session.set_population(ids)
        best = choices[-1]
        genome = genomes[best] if best is not None else sp.rest()
        return PerceptualResult(self.created, best, genome, choices, genomes, [], dict(self.counts), 0)


@dataclass
class SearchRun:
    """One user's run on one space and target, as the harness measured it."""

    user: str
    result: PerceptualResult
    errors: RunErrors
    seconds: float = 0.0
    user_choice: int | None = None  # what the user kept, where the harness returned rest instead

    def at(self, n: int) -> float:
        return self.errors.at(n)

    def to_json(self) -> dict:
        out = self.result.to_json()
        out.update(user=self.user, error_rel=self.errors.error_rel, rest=self.result.best is None,
                   user_choice=self.user_choice,
                   errors_at={str(n): self.errors.at(n) for n in (20, 36, 60)}, seconds=round(self.seconds, 2))
        return out


def run_search(space, target: np.ndarray, user: str = "perceptual", budget: int = 60, seed: int = 0, *,
               session: Session | None = None, surrogate: bool = True, perceiver=None, goal: float = 0.0,
               **options) -> SearchRun:
    """Run `user` on `space` towards `target` (V, 3) for `budget` individuals; the harness's measures.

    The perceptual user gets only the target's rendered views (the harness renders them here and
    keeps the array to itself); `perceiver` may be passed to reuse one GL context across runs.
    `goal`: the oracle stops once it reaches this error_rel; the perceptual user cannot know
    its true error and runs its budget.
    """
    import time

    if user not in USERS:
        raise EvolutionError(f"unknown user {user!r} (expected {' or '.join(USERS)})")
    target = np.asarray(target, np.float64)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    if user == "oracle":
        result = OracleUser(space, target, rng, session=session, goal=goal, **options).run(budget)
    else:
        from .perceive import Perceiver
        from .perceptual import PerceptualUser
        from .surrogate import Surrogate

        own = perceiver is None
        screen = Perceiver(space) if own else perceiver
        try:
            views = screen.picture(target)
            result = PerceptualUser(space, views, screen, rng, session=session,
                                    surrogate=Surrogate() if surrogate else None, **options).run(budget)
        finally:
            if own:
                screen.release()
    errors = evaluate_run(space, target, result)
    # never worse than rest: the perceptual user keeps what *looks* better than rest, which can
    # measure worse; the harness holds the target and returns the rest pose instead (and says so)
    kept = result.best
    if errors.error_rel > 1.0:
        result.best, result.genome = None, space.rest()
    errors = RunErrors([min(e, 1.0) for e in errors.errors], min(errors.error_rel, 1.0))
    run = SearchRun(user, result, errors, time.perf_counter() - t0)
    run.user_choice = kept
    return run
