"""The perceptual simulated user (issue 12): it sees the target only as pictures.

Bugs these catch: a user that reads the target's vertices (signature, weakref), a JND or
blur that leaks sub-threshold differences, regions that do not point where the motion is
wrong, a user that ignores the target (it must reach its own target, not another), a run
that returns a motion that looks worse than rest, runs that are not reproducible from
their seed, a surrogate that does not learn a bowl or lets unshown candidates count.
"""

from __future__ import annotations

import gc
import inspect
import weakref

import numpy as np
import pytest

from evolution.errors import EvolutionError
from evolution.genome import MainPath
from evolution.material import MaterialParams
from evolution.perceive import Perception, Perceiver, Views
from evolution.perceptual import PerceptualUser, evaluate_run
from evolution.session import Session
from evolution.space import MotionSpace
from evolution.surrogate import Surrogate

from tests.evolution.conftest import SYMMETRY

LIFT = (0.0, 0.12, 0.03)  # mesh units: 4 % of d_max, up and a little forward
EXACT = Perception(pixel_noise=0.0, judgement_noise=0.0)


@pytest.fixture(scope="module")
def space(head_mesh, mouth, mouth_distances):
    return MotionSpace(head_mesh, [mouth], [mouth_distances], MaterialParams(), symmetry=SYMMETRY)


@pytest.fixture(scope="module")
def perceiver(space, gl_ctx):
    p = Perceiver(space, ctx=gl_ctx)
    yield p
    p.release()


def _lift(space, v=LIFT):
    return space.rest().with_paths(tuple(MainPath("translation", v) for _ in range(space.k)))


def _pull(space, j, v):
    paths = [MainPath() for _ in range(space.k)]
    paths[j] = MainPath("translation", v)
    return space.rest().with_paths(tuple(paths))


def _run(space, perceiver, target, seed, budget=60, **kw):
    user = PerceptualUser(space, perceiver.picture(target), perceiver, np.random.default_rng(seed), **kw)
    result = user.run(budget)
    return user, result, evaluate_run(space, target, result)


# ----------------------------------------------------------------------------- honesty


def test_user_takes_the_target_only_as_views(space, perceiver):
    params = list(inspect.signature(PerceptualUser.__init__).parameters)
    assert params[:5] == ["self", "space", "target_views", "perceiver", "rng"]
    assert not [p for p in params if p in ("target", "displacement", "vertices")]
    target = space.dense(_lift(space))
    with pytest.raises(EvolutionError, match="rendered views"):
        PerceptualUser(space, target, perceiver, np.random.default_rng(0))


def test_target_array_is_gone_before_the_run(space, perceiver):
    target = space.dense(_lift(space))
    gone = weakref.ref(target)
    views = perceiver.picture(target)
    assert not np.shares_memory(views.images, target)
    del target
    gc.collect()
    assert gone() is None, "something still holds the target's vertex array"
    user = PerceptualUser(space, views, perceiver, np.random.default_rng(0))
    result = user.run(30)
    # the harness recomputes the target (the same genome gives the same array) to score the run
    errors = evaluate_run(space, space.dense(_lift(space)), result)
    assert errors.at(30) < 0.9


# ----------------------------------------------------------------------------- perception


def test_jnd_hides_small_differences_and_blur_keeps_uniform_ones():
    a = Views(np.full((1, 32, 32, 3), 0.5, np.float32))
    rng = np.random.default_rng(0)
    p = Perception(blur=1.0, jnd=0.02, pixel_noise=0.0, judgement_noise=0.0)
    below = Views(np.full((1, 32, 32, 3), 0.51, np.float32))
    above = Views(np.full((1, 32, 32, 3), 0.55, np.float32))
    assert p.look(below, a, rng).total == 0.0
    # uniform 0.05 difference: blur keeps it, JND takes 0.02 off, ×100 → 3.0
    assert p.look(above, a, rng).total == pytest.approx(3.0, abs=1e-4)
    # a single-pixel difference of 0.05 blurred by sd 1 px peaks at 0.05/(2π) < JND: not seen
    dot = np.full((1, 32, 32, 3), 0.5, np.float32)
    dot[0, 16, 16] = 0.55
    assert p.look(Views(dot), a, rng).total == 0.0
    assert Perception(blur=0.0, jnd=0.02, pixel_noise=0, judgement_noise=0).look(Views(dot), a, rng).total > 0


def test_regions_point_at_the_main_point_that_is_wrong(space, perceiver):
    rng = np.random.default_rng(0)
    target = perceiver.picture(space.dense(_lift(space)))
    lifted = _lift(space)
    for j in range(space.k):
        paths = list(lifted.paths)
        paths[j] = MainPath()  # this point stays at rest, the others are where they should be
        seen = perceiver.show(lifted.with_paths(tuple(paths)))
        look = EXACT.look(seen, target, rng, perceiver.windows(seen.points))
        assert int(np.argmax(look.regions)) == j
    exact = perceiver.show(lifted)
    assert EXACT.look(exact, target, rng, perceiver.windows(exact.points)).total == 0.0


def test_sliding_skin_is_seen_with_stripes(space, perceiver, gl_ctx):
    """A slide along the surface (sideways, in x) is what plain toon shading hides."""
    slide = space.dense(_lift(space, (0.04, 0.0, 0.0)))
    with Perceiver(space, ctx=gl_ctx, texture="plain") as plain:
        d_plain = EXACT.look(plain.picture(slide), plain.rest(), np.random.default_rng(0)).total
    d_stripes = EXACT.look(perceiver.picture(slide), perceiver.rest(), np.random.default_rng(0)).total
    assert d_stripes > 2.0 * d_plain


# ----------------------------------------------------------------------------- behaviour


def test_reaches_a_lift_and_not_by_chance(space, perceiver):
    target = space.dense(_lift(space))
    other = space.dense(_pull(space, 0, (-0.1, -0.08, 0.0)))
    final = []
    for seed in (0, 1, 2):
        _, result, errors = _run(space, perceiver, target, seed)
        assert result.individuals == 60
        final.append(errors.at(60))
        # the same run's choices scored against another target: it followed what it was shown
        assert evaluate_run(space, other, result).at(60) > 0.9
    assert max(final) < 0.7 and np.mean(final) < 0.5


def test_noise_degrades_gracefully(space, perceiver):
    """4× the noise: about as good (measured 0.41 against 0.39 over these seeds); 8×: worse, still below rest."""
    target = space.dense(_lift(space))
    views = perceiver.picture(target)
    means = {}
    for factor in (4.0, 8.0):
        final = []
        for seed in (0, 1, 2):
            user = PerceptualUser(space, views, perceiver, np.random.default_rng(seed))
            user.perception = perceiver.perception.noisier(factor)
            result = user.run(60)
            assert all(s <= user.s_rest for s in result.seen)  # what it keeps never looks worse than rest
            final.append(evaluate_run(space, target, result).at(60))
        means[factor] = float(np.mean(final))
    assert means[4.0] < 0.6
    assert means[8.0] < 0.95


def test_never_keeps_what_looks_worse_than_rest(space, perceiver):
    """Wanting the rest pose, every motion looks worse: it keeps the rest pose."""
    user = PerceptualUser(space, perceiver.rest(), perceiver, np.random.default_rng(0))
    result = user.run(20)
    assert result.best is None and result.choices == [None] * 20
    assert result.genome == space.rest()
    assert all(s <= user.s_rest for s in result.seen)


def test_deterministic_from_the_seed(space, perceiver):
    target = space.dense(_lift(space))
    a = _run(space, perceiver, target, 7, budget=25)[1]
    b = _run(space, perceiver, target, 7, budget=25)[1]
    c = _run(space, perceiver, target, 8, budget=25)[1]
    dump = lambda r: [r.genomes[i].dumps() for i in sorted(r.genomes)]  # noqa: E731
    assert a.choices == b.choices and dump(a) == dump(b)
    assert dump(a) != dump(c)


def test_session_records_individuals_and_ratings(space, perceiver, tmp_path):
    target = space.dense(_lift(space))
    with Session(tmp_path / "s") as session:
        _, result, _ = _run(space, perceiver, target, 0, budget=15, session=session)
        assert session.count() == 15
        ratings = session.ratings()
        assert sorted(ratings) == sorted(result.genomes)
        assert all(0.0 < r < 1.0 for r in ratings.values())
        assert session.population and session.population[0] in result.genomes


# ----------------------------------------------------------------------------- surrogate


def test_surrogate_learns_a_bowl():
    rng = np.random.default_rng(0)
    centre = np.array([0.3, -0.2, 0.1])
    x = rng.uniform(-1, 1, (40, 3))
    s = np.linalg.norm(x - centre, axis=1) + 0.05
    sur = Surrogate(8)
    assert not sur.ready
    for xi, si in zip(x, s):
        sur.observe(xi, 1.0 / (1.0 + si))  # the user's rating of dissimilarity s (rest: s = 1)
    assert sur.ready
    cands = np.array([centre + d for d in ([0.9, 0, 0], [0, 0.6, 0], [0.05, 0.02, 0], [0, 0, -0.8])])
    mu, sd = sur.predict(cands)
    assert int(np.argmin(mu)) == 2 and sur.choose(cands) == 2
    assert np.all(sd >= 0)


def test_surrogate_shows_only_the_chosen_candidates(space, perceiver, tmp_path):
    target = space.dense(_lift(space))
    with Session(tmp_path / "s") as session:
        _, result, errors = _run(space, perceiver, target, 0, budget=40, session=session, surrogate=Surrogate(12))
        assert session.count() == result.individuals == 40
    assert result.candidates >= 12 * (40 - 8 - 6)  # screened from the 7th rating on
    assert errors.at(40) < 0.8
