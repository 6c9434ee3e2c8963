"""The simulated user: convergence towards targets from hidden genomes, determinism, recording."""

from __future__ import annotations

import numpy as np
import pytest

from evolution.errors import EvolutionError
from evolution.operators import SHAPES, random_genome
from evolution.session import Session
from evolution.synthetic import write_obj
from evolution.user import SimulatedUser, target_from_obj


def _runs(material, frame, shapes, seeds, budget=60, goal=0.0):
    """One run per seed on a target from a hidden genome drawn by the random operator (of the
    given shape, cycling, or of the operator's own choice where shapes is None); goal 0 uses
    the whole budget, so error_rel is the error at `budget` individuals."""
    out = []
    for s in seeds:
        shape = None if shapes is None else shapes[s % len(shapes)]
        hidden, _ = random_genome(frame, np.random.default_rng(100 + s), shape)  # the hidden genome
        target = material.dense(hidden)
        out.append(SimulatedUser(material, frame, target, np.random.default_rng(s), goal=goal).run(budget))
    return out


def _check_run(r, budget=60):
    assert r.individuals <= budget and r.individuals == sum(r.operators.values()) == len(r.errors)
    assert all(b <= a + 1e-12 for a, b in zip(r.errors, r.errors[1:]))  # the best error never rises
    assert r.errors[-1] == pytest.approx(r.error_rel)


def test_reaches_ten_percent_within_60_on_targets_the_random_operator_draws(mouth_material, mouth_frame):
    # The Done-when: hidden genomes from the random operator (its shape priors at their
    # probabilities), 40 seeds, budget 60. Measured: mean error_rel 0.024, median 0.004,
    # 36 of 40 reach 0.1; seeds 0-19 alone: mean 0.022, 18 of 20 (seeds 40-79: 0.039).
    runs = _runs(mouth_material, mouth_frame, None, range(40))
    errors = np.array([r.error_rel for r in runs])
    assert errors.mean() <= 0.05 and errors[:20].mean() <= 0.05  # robust on either seed set
    assert np.median(errors) <= 0.02 and np.mean(errors <= 0.1) >= 0.85
    for r in runs:
        _check_run(r)
    assert {"random", "mutate", "mate"} <= {op for r in runs for op, n in r.operators.items() if n}


def test_every_shape_kind(mouth_material, mouth_frame):
    # 10 seeds of each of the six shape priors, budget 60. Measured: mean 0.042 over all 60
    # (lift 0.010, bulge 0.013, pull 0.008, mirror 0.067, free 0.152, twist 0.003), 50 of 60
    # reach 0.1; with 20 seeds per kind: mirror 0.049, free 0.154 (the operators' own limit:
    # uniform sphere steps in 9-D), twist 0.002 (table in the note of issue 3).
    kinds = list(SHAPES)
    runs = {k: _runs(mouth_material, mouth_frame, (k,), range(10)) for k in kinds}
    errors = {k: np.array([r.error_rel for r in rs]) for k, rs in runs.items()}
    every = np.concatenate(list(errors.values()))
    assert every.mean() <= 0.07 and np.mean(every <= 0.1) >= 0.75
    for k in ("lift", "bulge", "pull"):  # 3-D problems once the user has seen the kind
        assert errors[k].mean() <= 0.04 and np.mean(errors[k] <= 0.1) >= 0.9, k
    assert errors["mirror"].mean() <= 0.12
    assert errors["free"].mean() <= 0.22
    assert errors["twist"].mean() <= 0.02 and np.all(errors["twist"] <= 0.1)  # 1-D once seen as a turn
    for rs in runs.values():
        for r in rs:
            _check_run(r)


def test_the_structured_kinds_reach_it_nearly_always(mouth_material, mouth_frame):
    # lift / pull / bulge targets, 12 seeds: measured mean 0.008, 12 of 12 reach 0.1
    runs = _runs(mouth_material, mouth_frame, ("lift", "pull", "bulge"), range(12))
    errors = np.array([r.error_rel for r in runs])
    assert errors.mean() <= 0.03 and np.sum(errors <= 0.1) >= 11


def test_takes_a_twist_for_a_twist_and_only_a_twist(mouth_material, mouth_frame):
    # A twist about the chord is mirror-symmetric at its main points; the user tells it from a
    # symmetric translation by whether one turn of the line lands the main points on the located
    # wanted ends, and then closes in on the angle by blending twists that bracket it.
    for seed in range(4):
        hidden, _ = random_genome(mouth_frame, np.random.default_rng(100 + seed), "twist")
        user = SimulatedUser(mouth_material, mouth_frame, mouth_material.dense(hidden), np.random.default_rng(seed))
        r = user.run(60)
        # the hidden turn about the axis of the user's own twists (read here for the check only)
        angle = float(np.dot(hidden.paths[0].omega, user._twist_frame()[0]))
        assert user.twist_angle == pytest.approx(angle, abs=1e-6)
        assert r.reached and r.individuals <= 30
        assert all(p.kind == "rigid" for p in r.genome.paths)
        assert r.operators["mutate"] == 0  # turns are blended, never mutated
    for shape in ("mirror", "free"):
        hidden, _ = random_genome(mouth_frame, np.random.default_rng(101), shape)
        user = SimulatedUser(mouth_material, mouth_frame, mouth_material.dense(hidden), np.random.default_rng(1))
        user.run(12)
        assert user._checked_twist and user.twist_angle is None, shape


def test_stops_at_the_goal_and_says_when(mouth_material, mouth_frame):
    full = _runs(mouth_material, mouth_frame, ("bulge",), range(3))
    stop = _runs(mouth_material, mouth_frame, ("bulge",), range(3), goal=0.1)
    for f, s in zip(full, stop):
        f.goal = 0.1
        if f.reached_at is not None:  # the same run up to the goal, then it stops
            assert s.reached and s.individuals == f.reached_at == s.reached_at
            assert s.errors == f.errors[: s.individuals]
        else:
            assert not s.reached and s.individuals == 60


def test_locates_the_wanted_main_point_ends_from_the_misses_alone(mouth_material, mouth_frame):
    hidden, _ = random_genome(mouth_frame, np.random.default_rng(7), "free")
    user = SimulatedUser(mouth_material, mouth_frame, mouth_material.dense(hidden), np.random.default_rng(0))
    user.run(8)
    t, ok = user.locate()
    want = np.stack([p.end(r) for p, r in zip(hidden.paths, mouth_frame.geometry.main_rest)])
    assert ok.all() and np.allclose(t, want, atol=1e-5 * mouth_frame.d_max)
    # it saw nothing but its own individuals' errors: a fresh user knows nothing yet
    fresh = SimulatedUser(mouth_material, mouth_frame, mouth_material.dense(hidden), np.random.default_rng(0))
    assert not fresh.locate()[1].any()


def test_deterministic_and_recorded_in_the_session(tmp_path, mouth_material, mouth_frame):
    hidden, _ = random_genome(mouth_frame, np.random.default_rng(3), "lift")
    target = mouth_material.dense(hidden)
    plain = SimulatedUser(mouth_material, mouth_frame, target, np.random.default_rng(9)).run(30)
    with Session(tmp_path) as s:
        rec = SimulatedUser(mouth_material, mouth_frame, target, np.random.default_rng(9), session=s).run(30)
        assert s.count() == rec.individuals
        assert s.individual(rec.best).genome == rec.genome
        assert rec.best in s.population
    assert (plain.individuals, plain.error_rel, plain.genome) == (rec.individuals, rec.error_rel, rec.genome)


def test_error_is_relative_over_all_vertices(mouth_material, mouth_frame):
    g, _ = random_genome(mouth_frame, np.random.default_rng(1), "free")
    target = mouth_material.dense(g)
    user = SimulatedUser(mouth_material, mouth_frame, target, np.random.default_rng(0))
    assert user.error(g) == pytest.approx(0.0, abs=1e-6)
    other, _ = random_genome(mouth_frame, np.random.default_rng(2), "free")
    want = np.linalg.norm(mouth_material.dense(other) - target) / np.linalg.norm(target)
    assert user.error(other) == pytest.approx(want, rel=1e-5)
    with pytest.raises(EvolutionError, match="zero displacement"):
        SimulatedUser(mouth_material, mouth_frame, 0 * target, np.random.default_rng(0))


def test_target_obj_must_match_the_mesh(tmp_path, head_mesh):
    write_obj(tmp_path / "t.obj", head_mesh.vertices[:-1])
    with pytest.raises(EvolutionError, match="vertices but the mesh has"):
        target_from_obj(head_mesh, tmp_path / "t.obj")
    write_obj(tmp_path / "ok.obj", head_mesh.vertices + 0.5)
    assert np.allclose(target_from_obj(head_mesh, tmp_path / "ok.obj"), 0.5)
