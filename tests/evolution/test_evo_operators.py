"""Operators: shape-prior frequencies, mutation by quality, mating by convex weights, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from evolution.errors import EvolutionError
from evolution.genome import Genome, MainPath
from evolution.operators import (
    MUTATE_RADIUS,
    SHAPES,
    mate,
    mirror_symmetric,
    mutate,
    quality_for_radius,
    random_genome,
)


def test_random_shapes_come_at_their_stated_probabilities(mouth_frame):
    rng = np.random.default_rng(7)
    n = 4000
    seen = {s: 0 for s in SHAPES}
    for _ in range(n):
        seen[random_genome(mouth_frame, rng)[1]["shape"]] += 1
    for shape, p in SHAPES.items():
        assert abs(seen[shape] / n - p) < 4 * np.sqrt(p * (1 - p) / n), shape
    assert SHAPES["mirror"] == 0.20 and sum(SHAPES.values()) == pytest.approx(1.0)


def test_shape_priors_have_their_shapes(mouth_frame, rng):
    d_max = mouth_frame.d_max
    lift = random_genome(mouth_frame, rng, "lift")[0]
    assert len({p.T for p in lift.paths}) == 1
    bulge = random_genome(mouth_frame, rng, "bulge")[0]
    assert bulge.paths[0].T == bulge.paths[2].T == (0.0, 0.0, 0.0) and any(bulge.paths[1].T)
    pull, params = random_genome(mouth_frame, rng, "pull")
    assert sum(any(p.T) for p in pull.paths) == 1 and params["point"] in (0, 2)
    twist = random_genome(mouth_frame, rng, "twist")[0]
    assert all(p.kind == "rigid" for p in twist.paths)
    mirror = random_genome(mouth_frame, rng, "mirror")[0]
    assert mirror_symmetric(mirror, mouth_frame) == mirror
    for shape in SHAPES:
        g = random_genome(mouth_frame, rng, shape)[0]
        size = max(np.linalg.norm(p.end(r)) for p, r in zip(g.paths, mouth_frame.geometry.main_rest))
        assert 0.005 * d_max < size < 0.3 * d_max  # magnitudes relative to d_max
    with pytest.raises(EvolutionError, match="unknown shape prior"):
        random_genome(mouth_frame, rng, "wobble")


def test_operators_are_deterministic_for_a_seed(mouth_frame):
    def run(seed):
        rng = np.random.default_rng(seed)
        a = random_genome(mouth_frame, rng)[0]
        b = mutate(a, 0.4, mouth_frame, rng)[0]
        return mate([a, b], mouth_frame, rng)[0]

    assert run(3) == run(3) and run(3) != run(4)


def test_mutation_radius_grows_as_quality_falls_and_q1_pins(mouth_frame):
    rng = np.random.default_rng(11)
    g = random_genome(mouth_frame, rng, "free")[0]
    means = []
    for q in (0.9, 0.6, 0.2):
        steps = []
        for _ in range(300):
            child, params = mutate(g, [q, 1.0, q], mouth_frame, rng)
            assert child.paths[1] == g.paths[1]  # q = 1 pins the main point exactly
            step = np.linalg.norm(np.subtract(child.paths[0].T, g.paths[0].T))
            assert step == pytest.approx(params["radii"][0] * mouth_frame.d_max)  # on the sphere of that radius
            steps.append(step)
        means.append(np.mean(steps))
        assert np.mean(steps) == pytest.approx(MUTATE_RADIUS * (1 - q) ** 2 * mouth_frame.d_max, rel=0.1)
    assert means[0] < means[1] < means[2]
    assert quality_for_radius(means[1], mouth_frame.d_max) == pytest.approx(0.6, abs=0.05)


def test_mutation_directions_are_uniform_on_the_sphere(mouth_frame):
    rng = np.random.default_rng(5)
    g = Genome("mouth", (MainPath(),) * 3)
    dirs = []
    for _ in range(3000):
        child = mutate(g, [0.5, 1.0, 1.0], mouth_frame, rng)[0]
        t = np.array(child.paths[0].T)
        dirs.append(t / np.linalg.norm(t))
    dirs = np.array(dirs)
    assert np.abs(dirs.mean(axis=0)).max() < 0.05
    assert np.allclose(np.cov(dirs.T), np.eye(3) / 3, atol=0.03)


def test_linked_and_mirrored_mutations(mouth_frame, rng):
    lift = random_genome(mouth_frame, rng, "lift")[0]
    child = mutate(lift, 0.5, mouth_frame, rng, link="linked")[0]
    assert len({p.T for p in child.paths}) == 1 and child != lift
    sym = random_genome(mouth_frame, rng, "mirror")[0]
    child = mutate(sym, 0.5, mouth_frame, rng, link="mirrored")[0]
    again = mirror_symmetric(child, mouth_frame)  # symmetrising a symmetric genome changes nothing
    assert np.allclose([p.T for p in again.paths], [p.T for p in child.paths], atol=1e-15)
    assert child != sym


def test_mate_is_a_random_convex_combination_of_the_parents(mouth_frame, rng):
    parents = [random_genome(mouth_frame, rng, "free")[0] for _ in range(3)]
    # shared: one weight per parent for every main point
    child, params = mate(parents, mouth_frame, rng, weights="shared")
    w = np.array(params["weights"])
    assert params["mode"] == "shared"
    assert w.shape == (3,) and np.isclose(w.sum(), 1) and (w >= 0).all()
    for k in range(3):
        expect = sum(w[j] * np.array(parents[j].paths[k].T) for j in range(3))
        assert np.allclose(child.paths[k].T, expect)
    # parents of one kind give a child of that kind
    lifts = [random_genome(mouth_frame, rng, "lift")[0] for _ in range(2)]
    assert len({p.T for p in mate(lifts, mouth_frame, rng, weights="shared")[0].paths}) == 1
    twists = [random_genome(mouth_frame, rng, "twist")[0] for _ in range(2)]
    kid = mate(twists, mouth_frame, rng, weights="shared")[0]
    assert all(p.kind == "rigid" for p in kid.paths) and len(set(kid.paths)) == 1
    with pytest.raises(EvolutionError, match="at least 2 parents"):
        mate(parents[:1], mouth_frame, rng)
    with pytest.raises(EvolutionError, match="per_point"):
        mate(parents, mouth_frame, rng, weights="mixed")


def test_mate_per_point_draws_its_own_convex_weights_at_every_main_point(mouth_frame, rng):
    parents = [random_genome(mouth_frame, rng, "free")[0] for _ in range(2)]
    child, params = mate(parents, mouth_frame, rng)  # the default
    w = np.array(params["weights"])
    assert params["mode"] == "per_point" and w.shape == (3, 2)
    assert np.allclose(w.sum(axis=1), 1) and (w >= 0).all()
    for k in range(3):
        expect = w[k, 0] * np.array(parents[0].paths[k].T) + w[k, 1] * np.array(parents[1].paths[k].T)
        assert np.allclose(child.paths[k].T, expect)
    # independent and uniform on the simplex: for two parents, each point's weight is U(0, 1)
    draws = np.array([mate(parents, mouth_frame, rng)[1]["weights"] for _ in range(2000)])[:, :, 0]
    assert np.abs(draws.mean(axis=0) - 0.5).max() < 0.03
    assert np.abs(draws.var(axis=0) - 1 / 12).max() < 0.01
    assert np.abs(np.corrcoef(draws.T)[np.triu_indices(3, 1)]).max() < 0.1
    # the child of "the good left end" and "the good right end" can have both
    left = parents[0].with_paths([parents[0].paths[0], MainPath(), MainPath()])
    right = parents[1].with_paths([MainPath(), MainPath(), parents[1].paths[2]])
    kids = [mate([left, right], mouth_frame, rng)[0] for _ in range(400)]
    both = [np.linalg.norm(np.subtract(c.paths[0].T, left.paths[0].T)) < 0.2 * np.linalg.norm(left.paths[0].T)
            and np.linalg.norm(np.subtract(c.paths[2].T, right.paths[2].T)) < 0.2 * np.linalg.norm(right.paths[2].T)
            for c in kids]
    assert 0.01 < np.mean(both) < 0.1  # 0.2 · 0.2 = 4 % of children; never with shared weights
    shared = [mate([left, right], mouth_frame, rng, weights="shared")[0] for _ in range(400)]
    assert not any(np.linalg.norm(np.subtract(c.paths[0].T, left.paths[0].T)) < 0.2 * np.linalg.norm(left.paths[0].T)
                   and np.linalg.norm(np.subtract(c.paths[2].T, right.paths[2].T)) < 0.2 * np.linalg.norm(right.paths[2].T)
                   for c in shared)
