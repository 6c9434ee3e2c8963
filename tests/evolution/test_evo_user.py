"""The simulated user: convergence towards targets from hidden genomes, determinism, recording."""

from __future__ import annotations

import numpy as np
import pytest

from evolution.errors import EvolutionError
from evolution.operators import random_genome
from evolution.session import Session
from evolution.user import SimulatedUser, target_from_obj
from evolution.synthetic import write_obj


def _runs(material, frame, shapes, seeds, budget=60):
    out = []
    for s in seeds:
        shape = None if shapes is None else shapes[s % len(shapes)]
        hidden, _ = random_genome(frame, np.random.default_rng(100 + s), shape)  # the hidden genome
        target = material.dense(hidden)
        out.append(SimulatedUser(material, frame, target, np.random.default_rng(s)).run(budget))
    return out


def test_reaches_ten_percent_within_60_on_targets_of_the_prior_kinds(mouth_material, mouth_frame):
    # lift / pull / bulge targets: measured mean error_rel 0.093, 9 of 12 reach 0.1, 42.7 individuals
    runs = _runs(mouth_material, mouth_frame, ("lift", "pull", "bulge"), range(12))
    errors = np.array([r.error_rel for r in runs])
    assert errors.mean() <= 0.1
    assert np.mean([r.individuals for r in runs]) <= 60
    assert all(r.individuals <= 60 for r in runs)


def test_all_shape_priors_level(mouth_material, mouth_frame):
    # every prior, free 9-D targets and twists included: measured mean 0.18, median 0.10 at 60.
    # This guards the level reached; free targets are beyond 60 individuals (see the report).
    runs = _runs(mouth_material, mouth_frame, None, range(12))
    errors = np.array([r.error_rel for r in runs])
    assert np.median(errors) <= 0.15 and errors.mean() <= 0.25
    for r in runs:  # the best error never rises, and every individual is counted
        assert all(b <= a + 1e-12 for a, b in zip(r.errors, r.errors[1:]))
        assert r.individuals == sum(r.operators.values()) == len(r.errors)
    assert {"random", "mutate"} <= {op for r in runs for op, n in r.operators.items() if n}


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
