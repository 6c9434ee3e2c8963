"""The genome: path types, JSON, and interpolation of main-point paths along the line."""

from __future__ import annotations

import numpy as np
import pytest

from evolution.errors import EvolutionError
from evolution.genome import Genome, LineGeometry, MainPath, rotate


def _geo(head_mesh, mouth):
    return LineGeometry.of(head_mesh, mouth)


def test_json_round_trip_and_validation():
    g = Genome("mouth", (MainPath("translation", (0.1, 0, 0)), MainPath("rigid", (0, 0.1, 0), (0, 0, 0.3), (1, 2, 3)),
                         MainPath()), samples=3)
    assert Genome.loads(g.dumps()) == g
    assert "shape" not in g.dumps()  # provenance is not genome
    with pytest.raises(EvolutionError, match="path type"):
        MainPath("spline")
    with pytest.raises(EvolutionError, match="3 .*4 .*paths"):
        Genome("mouth", (MainPath(),) * 2)
    with pytest.raises(EvolutionError, match="not valid JSON"):
        Genome.loads("{")


def test_interpolation_is_exact_at_main_points_and_reproduces_linear_data(head_mesh, mouth):
    geo = _geo(head_mesh, mouth)
    y = np.array([[0.0], [0.5], [1.0]])
    out = geo.interpolate(y)[:, 0]
    assert np.allclose(out[mouth.main], y[:, 0])
    ramp = mouth.arc / mouth.length  # linear in arc length
    exact_ramp = geo.interpolate(ramp[mouth.main][:, None])[:, 0]
    assert np.allclose(exact_ramp, ramp, atol=1e-12)
    assert np.allclose(geo.interpolate(np.ones((3, 2))), 1.0)


def test_interpolation_never_overshoots(head_mesh, mouth, rng):
    geo = _geo(head_mesh, mouth)
    for _ in range(50):
        y = rng.normal(size=(3, 4))
        out = geo.interpolate(y)
        assert (out <= y.max(axis=0) + 1e-12).all() and (out >= y.min(axis=0) - 1e-12).all()
    pull = geo.interpolate(np.array([[1.0], [0.0], [0.0]]))[:, 0]
    assert (pull[mouth.main[1]:] == 0).all()  # a one-end pull leaves the far half still


def test_samples_follow_the_path_formulas(head_mesh, mouth):
    geo = _geo(head_mesh, mouth)
    T = np.array([0.02, 0.05, -0.01])
    g = Genome("mouth", (MainPath("translation", T),) * 3, samples=4)
    s = geo.line_samples(g)
    assert s.shape == (mouth.n, 4, 3)
    assert np.allclose(s, (np.arange(1, 5) / 4)[None, :, None] * T)
    # one rigid path for all main points moves the whole line rigidly: p(t) = R(tω)(v−c) + c + tT − v
    omega, c = np.array([0.0, 0.0, 0.7]), geo.rest.mean(axis=0)
    g = Genome("mouth", (MainPath("rigid", T, omega, c),) * 3, samples=4)
    s = geo.line_samples(g)
    for j, t in enumerate(np.arange(1, 5) / 4):
        expect = rotate(t * omega, geo.rest - c) + c + t * T - geo.rest
        assert np.allclose(s[:, j], expect, atol=1e-12)
    moved = geo.rest + s[:, -1]
    gaps = np.linalg.norm(np.diff(moved, axis=0), axis=1)
    assert np.allclose(gaps, np.linalg.norm(np.diff(geo.rest, axis=0), axis=1))


def test_mirrored_path_of_a_rotation_is_the_reflected_motion():
    n, o = np.array([1.0, 0.0, 0.0]), np.zeros(3)
    p = MainPath("rigid", (0.1, 0.2, 0.0), (0.3, -0.2, 0.5), (0.2, 0.1, 0.0))
    m = p.mirrored(n, o)
    v = np.array([0.4, -0.1, 0.3])
    M = np.diag([-1.0, 1.0, 1.0])
    assert np.allclose(m.end(M @ v), M @ p.end(v))


def test_closed_line_interpolation_is_periodic_and_exact_at_main_points():
    from evolution.lines import trace_line
    from evolution.synthetic import geodesic_sphere, nearest_vertex

    mesh = geodesic_sphere(10)
    anchors = [nearest_vertex(mesh, p) for p in [(1, 0, 0.3), (0, 1, 0.3), (-1, 0, 0.3), (0, -1, 0.3)]]
    line = trace_line(mesh, "loop", anchors, closed=True)
    geo = LineGeometry.of(mesh, line)
    y = np.array([[0.0], [1.0], [0.5], [-0.2]])
    out = geo.interpolate(y)[:, 0]
    assert np.allclose(out[line.main], y[:, 0])
    assert out.max() <= 1.0 + 1e-12 and out.min() >= -0.2 - 1e-12
    # across the closing edge the values join up like anywhere else on the loop
    steps = np.abs(np.diff(np.concatenate([out, out[:1]])))
    assert steps[-1] <= 2 * np.median(steps) + 0.2
