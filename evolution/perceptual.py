"""The perceptual simulated user: it steers the evolution by looking at pictures, as a person does.

The ``--user oracle`` user (``user.py``) reads exact distances to the target's vertices; no
person can. This one is handed the target only as pictures (``perceive.Views``: the
rendered views of the expression it has in mind) and sees its own individuals only as the
studio shows them (``Perceiver.show``: their pictures and where their main points are
drawn). It knows what it clicked — its individuals' genomes and the operators' records —
but never a vertex array, and it judges only through ``Perception.look``: how different a
picture looks from the wanted one overall and near each main point, with perceptual noise
and a just-noticeable difference.

How it plays (the paper's §7: choose parents, an operator, per-main-point qualities):

1. **Rest is always on screen.** It looks at the rest pose against the target first; the
   rest pose stays an option it can keep, so it never returns a motion it sees as worse.
2. **Explore**: ``explore`` individuals from the random operator (its own draw of shape
   priors); the best-looking becomes the individual worked on (the *lead*).
3. **Work on the lead.** Each step it chooses an operator "arm" the way a person settles
   on what works: Thompson sampling over the arms' successes and failures so far
   (Beta(1 + s, 1 + f), old outcomes decayed by ``forget``):
   ``mutate`` (all main points, own directions), ``linked`` (all points one direction — a
   lift), ``mirrored`` (a symmetric variation), ``point`` (one main point, chosen in
   proportion to how wrong its region looks), ``mate`` (the lead with another member of
   the population, per-point weights), ``random`` (a new start) and, in a space with
   material genes, ``material`` (the fall-off only, as a person at a slider: one gene one
   step, ``space.step_gene``; a step that does not look better turns that gene's
   direction round and moves on to the next gene). Measured on the sculpted and real
   targets over several lines with genes (3 seeds, error at 60, `bench/search.py`'s
   cases): with the material arm 0.63 / 0.54 / 0.90 on the one-sided brow raise, mouth
   open and arm wave against 0.77 / 0.68 / 0.94 without it; worse on the brow raise
   (0.79 against 0.69) and the cube (0.95 / 0.86 against 0.82 / 0.85): a gain on
   average, not everywhere.
   With ``from_rest`` the rest pose can be the individual worked on as well (a person
   who starts from nothing); measured, it helped over several lines (mouth open 0.51
   against 0.71) and hurt on one line (brow raise 0.87 against 0.83), so it is off by
   default.
   *Qualities* come from the regions: the step wanted at point j is σ·ρ_j, ρ_j = the
   region's seen wrongness over the worst region's, so a point that looks right is left
   nearly alone (pinned, q = 1, when it looks no more wrong than ``pin`` of the worst);
   ``quality_for_radius`` turns the step into the operator's q.
   *Step size* σ: a person asks for subtler variations after failures and bolder ones
   after successes — σ grows by ``grow`` on a success and shrinks by ``shrink`` on a failure
   (the 1/5th-success rule of evolution strategies); it starts at the lead's main-point
   ends' mean length times how wrong the lead looks relative to rest.
4. **Judging a child**: it looks at the child and, again, at the lead (fresh noise each
   look) and takes the child when it looks clearly better (``Perception.better``). Every
   individual is rated (rating = s_rest / (s_rest + s), s its seen dissimilarity: rest
   rates 0.5, a perfect match 1); the session keeps the ratings and the population (the
   best ``keep`` it has seen).

With a ``surrogate`` (``surrogate.py``) each step's operator makes ``Surrogate.candidates``
children internally and only the one the surrogate predicts the user will like best is
shown (and counts). Everything random comes from the given Generator, so a run is
reproducible from its seed.

The harness, not the user, measures the result: ``evaluate_run(space, target, result)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import EvolutionError
from .operators import quality_for_radius
from .perceive import Perceiver, Views
from .session import NewIndividual, Session

__all__ = ["ARMS", "PerceptualUser", "PerceptualResult", "RunErrors", "evaluate_run"]

ARMS = ("mutate", "linked", "mirrored", "point", "mate", "random", "material")
REST_STEP = 0.04  # × d_max: the first step from the rest pose (about a random motion's size)


@dataclass
class _Seen:
    ident: int
    genome: object
    views: Views
    s: float  # the last seen dissimilarity to the target
    regions: np.ndarray  # (k,) the last seen wrongness near each main point


@dataclass
class PerceptualResult:
    """What a perceptual run leaves: the individuals it made and what it chose after each.

    best    : the id of the individual it keeps, or None when it keeps the rest pose
    genome  : that individual's genome (``space.rest()`` for the rest pose)
    choices : (individuals,) the id it would keep after each individual (None: rest)
    genomes : id → genome of every individual it showed
    seen    : (individuals,) the seen dissimilarity of its choice after each individual
    """

    individuals: int
    best: int | None
    genome: object
    choices: list = field(default_factory=list)
    genomes: dict = field(default_factory=dict)
    seen: list = field(default_factory=list)
    operators: dict = field(default_factory=dict)
    candidates: int = 0  # children made internally for the surrogate (not shown)

    def to_json(self) -> dict:
        return {"individuals": self.individuals, "best": self.best, "operators": dict(self.operators),
                "candidates": self.candidates}


class PerceptualUser:
    """Evolves motions of `space` towards what `target_views` show, judging only pictures.

    space        : a MotionSpace (operators, ``rest``, ``main_ends``; its vertex arrays are for
                   the perceiver to draw, this class never reads them)
    target_views : the target's pictures (``Perceiver.picture`` of it, by the harness)
    perceiver    : the studio's screen (``Perceiver``) and the person's perception
    rng          : numpy Generator, all randomness
    session      : optional Session that records every individual, rating and population
    surrogate    : optional ``Surrogate`` that screens candidate children before they are shown
    """

    def __init__(self, space, target_views: Views, perceiver: Perceiver, rng: np.random.Generator, *,
                 session: Session | None = None, surrogate=None, explore: int = 8, keep: int = 6,
                 grow: float = 1.3, shrink: float = 0.9, pin: float = 0.1, forget: float = 0.97,
                 arms=ARMS, shapes=None, from_rest: bool = False):
        if not isinstance(target_views, Views):
            raise EvolutionError(f"perceptual user: the target must be given as rendered views (perceive.Views), "
                                 f"got {type(target_views).__name__}")
        if target_views.images.shape[0] != len(perceiver.cameras):
            raise EvolutionError(f"perceptual user: the target has {target_views.images.shape[0]} views, the "
                                 f"perceiver draws {len(perceiver.cameras)}")
        bad = [a for a in arms if a not in ARMS]
        if bad or not arms:
            raise EvolutionError(f"perceptual user: unknown arm {bad[0] if bad else None!r} (expected some of {ARMS})")
        self.space, self.target, self.screen, self.rng = space, target_views, perceiver, rng
        self.perception = perceiver.perception
        self.session, self.surrogate = session, surrogate
        self.explore, self.keep = int(explore), int(keep)
        self.grow, self.shrink, self.pin, self.forget = grow, shrink, pin, forget
        self.arms = tuple(arms)
        self.shapes = shapes
        self.from_rest = bool(from_rest)
        bounds = getattr(space, "bounds", None)
        self._free = tuple(space.free_genes()) if bounds is not None and bounds.evolvable else ()
        self._genes = bool(self._free)
        self._gene, self._dir = 0, {g: 1 for g in self._free}
        self.k = int(space.k)
        self.d_max = float(space.d_max)
        self._wins = {a: 0.0 for a in self.arms}
        self._losses = {a: 0.0 for a in self.arms}
        self._disabled: set[str] = set()
        self.population: list[_Seen] = []
        self.genomes: dict[int, object] = {}
        self.counts = {"random": 0, "mutate": 0, "mate": 0}
        self.choices: list = []
        self.seen: list = []
        self.created = 0
        self.candidates = 0
        self._next_id = 1

    # ------------------------------------------------------------------ seeing
    def _look(self, views: Views) -> tuple[float, np.ndarray]:
        got = self.perception.look(views, self.target, self.rng, self.screen.windows(views.points))
        return got.total, got.regions

    def rating(self, s: float) -> float:
        """The user's rating of an individual it sees as s away from the target (rest: 0.5, perfect: 1)."""
        return float(self.s_rest / (self.s_rest + max(s, 0.0))) if self.s_rest > 0 else 1.0

    # ------------------------------------------------------------------ making individuals
    def _show(self, make, operator: str, parents: tuple[int, ...]) -> _Seen:
        """Make one individual with `make(rng) -> (genome, params)` (several, when a surrogate
        screens them), show it, look at it, rate it, record it; it counts towards the budget."""
        n = 1
        if self.surrogate is not None and self.surrogate.ready:
            n = max(int(self.surrogate.candidates), 1)
        made = [make(self.rng) for _ in range(n)]
        pick = 0
        if n > 1:
            pick = int(self.surrogate.choose([self.space.vector(g) for g, _ in made]))
            self.candidates += n
        genome, params = made[pick]
        if self.session is not None:
            (ident,) = self.session.add([NewIndividual(genome, operator, params, parents)])
        else:
            ident = self._next_id
        self._next_id = ident + 1
        self.genomes[ident] = genome
        self.created += 1
        self.counts[operator] += 1
        views = self.screen.show(genome)
        s, regions = self._look(views)
        seen = _Seen(ident, genome, views, s, regions)
        r = self.rating(s)
        if self.session is not None:
            self.session.rate(ident, r)
        if self.surrogate is not None:
            self.surrogate.observe(self.space.vector(genome), r)
        return seen

    def _admit(self, seen: _Seen) -> None:
        """Keep the best `keep` individuals seen (by their last look)."""
        self.population.append(seen)
        self.population.sort(key=lambda x: (x.s, x.ident))
        rest = [x for x in self.population if x.ident == 0]
        del self.population[self.keep:]
        if rest and rest[0] not in self.population:  # the rest pose never leaves the screen
            self.population.append(rest[0])
        if self.session is not None:
            ids = [x.ident for x in self.population if x.ident != 0]
            if ids != self.session.population:
                self.session.set_population(ids)

    def _record(self) -> None:
        """After each individual: what it would keep now (rest unless something looks better)."""
        lead = self.population[0] if self.population else None
        if lead is not None and lead.ident != 0 and self.perception.better(lead.s, self.s_rest):
            self.choices.append(lead.ident)
            self.seen.append(lead.s)
        else:
            self.choices.append(None)
            self.seen.append(self.s_rest)

    # ------------------------------------------------------------------ choosing
    def _arm(self) -> str:
        live = [a for a in self.arms if a not in self._disabled and (a != "mate" or len(self.population) >= 2)
                and (a != "material" or self._genes)]
        draws = [self.rng.beta(1.0 + self._wins[a], 1.0 + self._losses[a]) for a in live]
        return live[int(np.argmax(draws))]

    def _outcome(self, arm: str, success: bool) -> None:
        for a in self.arms:
            self._wins[a] *= self.forget
            self._losses[a] *= self.forget
        if success:
            self._wins[arm] += 1.0
        else:
            self._losses[arm] += 1.0

    def _qualities(self, lead: _Seen, sigma: float, arm: str) -> np.ndarray:
        """(k,) qualities for a mutation of `lead`: step σ·ρ_j where ρ_j is region j's seen wrongness
        over the worst one's; regions that look right are pinned (q = 1)."""
        reg = np.maximum(np.asarray(lead.regions, np.float64), 0.0)
        if not self._still.all():
            reg = np.where(self._still, 0.0, reg)
        worst = float(reg.max()) if reg.size else 0.0
        rho = reg / worst if worst > 0 else np.ones(self.k)
        if arm == "point":
            j = int(self.rng.choice(self.k, p=rho / rho.sum())) if rho.sum() > 0 else int(self.rng.integers(self.k))
            rho = np.where(np.arange(self.k) == j, 1.0, 0.0)
        elif arm == "linked":
            rho = np.where(rho >= self.pin, 1.0, 0.0)  # one step for the whole line
        q = np.array([quality_for_radius(sigma * r, self.d_max) if r >= self.pin else 1.0 for r in rho])
        if np.all(q >= 1.0):
            q[int(np.argmax(rho))] = quality_for_radius(sigma, self.d_max)
        return q

    def _sigma0(self, lead: _Seen) -> float:
        ends = np.asarray(self.space.main_ends(lead.genome), np.float64)
        size = float(np.linalg.norm(ends, axis=1).mean())
        if size == 0.0:  # the rest pose: a first step of a typical random motion's size
            return REST_STEP * self.d_max
        ratio = min(lead.s / self.s_rest, 1.0) if self.s_rest > 0 else 1.0
        return max(size * ratio, 0.005 * self.d_max)

    # ------------------------------------------------------------------ the run
    def run(self, budget: int) -> PerceptualResult:
        """Show up to `budget` individuals; the result is what it keeps (never worse-looking than rest)."""
        if budget < 1:
            raise EvolutionError(f"budget must be >= 1 individual, got {budget}")
        space = self.space
        rest_views = self.screen.rest()
        self.s_rest, self._rest_regions = self._look(rest_views)

        def random_make(rng):
            shape = None
            if self.shapes:
                shape = self.shapes[int(rng.integers(len(self.shapes)))]
            return space.random(rng, shape)

        if self.from_rest:  # the rest pose is on screen too: it can be worked on like any individual
            self.population.append(_Seen(0, space.rest(), rest_views, self.s_rest, self._rest_regions))
        while self.created < min(self.explore, budget):
            seen = self._show(random_make, "random", ())
            self._admit(seen)
            self._record()
        # the rest pose's regions show which main points the target moves: a region that looks
        # right at rest is a point that stays put (pinned in every mutation while others look wrong)
        self._still = self._rest_regions < self.pin * float(self._rest_regions.max()) \
            if self._rest_regions.size and self._rest_regions.max() > 0 else np.zeros(self.k, bool)
        start = self._sigma0(self.population[0]) if self.population else 0.05 * self.d_max
        sigma = {a: start for a in self.arms}
        while self.created < budget:
            lead = self.population[0]
            arm = self._arm()
            try:
                if arm == "random":
                    child = self._show(random_make, "random", ())
                elif arm == "mate":
                    others = [x for x in self.population[1:]]
                    other = others[int(self.rng.integers(len(others)))]
                    child = self._show(lambda rng: space.mate([lead.genome, other.genome], rng, weights="per_point"),
                                       "mate", tuple(i for i in (lead.ident, other.ident) if i))
                elif arm == "material":  # the fall-off only, as at a slider: one gene one step
                    gene = self._free[self._gene % len(self._free)]
                    child = self._show(lambda rng: space.step_gene(lead.genome, gene, self._dir[gene]),
                                       "mutate", (lead.ident,) if lead.ident else ())
                else:
                    q = self._qualities(lead, sigma[arm], arm)
                    link = arm if arm in ("linked", "mirrored") else None
                    child = self._show(lambda rng: space.mutate(lead.genome, q, rng, link=link), "mutate",
                                       (lead.ident,) if lead.ident else ())
            except EvolutionError:
                if arm in ("linked", "mirrored"):  # a space without that link: stop asking for it
                    self._disabled.add(arm)
                    continue
                raise
            # look at the lead again beside the child: each look is fresh
            lead.s, lead.regions = self._look(lead.views)
            self.population.sort(key=lambda x: (x.s, x.ident))
            success = self.perception.better(child.s, lead.s)
            self._outcome(arm, success)
            if arm == "material" and not success:  # not better: the other way next time, and the next gene
                self._dir[gene] = -self._dir[gene]
                self._gene += 1
            if arm in sigma and arm not in ("random", "mate", "material"):
                sigma[arm] *= self.grow if success else self.shrink
            self._admit(child)
            if success and arm in ("random", "mate"):  # a new lead from elsewhere: steps to its size
                for a in sigma:
                    sigma[a] = max(sigma[a], self._sigma0(child))
            self._record()
        keep = self.choices[-1]
        genome = self.genomes[keep] if keep is not None else space.rest()
        return PerceptualResult(self.created, keep, genome, list(self.choices), dict(self.genomes), list(self.seen),
                                dict(self.counts), self.candidates)


@dataclass
class RunErrors:
    """The harness's measure of a run: error_rel of the user's choice after each individual."""

    errors: list
    error_rel: float
    rest_error: float = 1.0

    def at(self, n: int) -> float:
        """error_rel of the choice after n individuals (the last one if the run was shorter)."""
        if not self.errors:
            return self.rest_error
        return float(self.errors[min(n, len(self.errors)) - 1])

    def reached_at(self, goal: float) -> int | None:
        return next((i + 1 for i, e in enumerate(self.errors) if e <= goal), None)


def evaluate_run(space, target: np.ndarray, result: PerceptualResult) -> RunErrors:
    """error_rel = ‖dense(choice) − target‖ / ‖target‖ after each individual (rest: 1).

    The harness's side: it holds the target (V, 3) float64; the user never does.
    """
    t = np.asarray(target, np.float64)
    norm = float(np.linalg.norm(t))
    if not norm > 0.0:
        raise EvolutionError("evaluate_run: the target does not move any vertex")
    from .floor import error_rel

    cache: dict = {None: 1.0}
    errors = []
    for ident in result.choices:
        if ident not in cache:
            cache[ident] = error_rel(space, result.genomes[ident], t)
        errors.append(cache[ident])
    final = cache.get(result.best)
    if final is None:
        final = error_rel(space, result.genome, t)
    return RunErrors(errors, final)

