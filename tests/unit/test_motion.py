"""The motion model against its definitions (docs/architecture.md, "The motion model")."""

import numpy as np
import pytest

from runtime.errors import LibraryError
from runtime.motion import BasicMotion, Library, parse_target_name, segment_weights, target_name
from tests.helpers import random_library, reference_displacement, sphere


def _polyline(points: np.ndarray, w: float) -> np.ndarray:
    """The polyline through points (S+1, n) at parameters 0, 1/S, .., 1, evaluated at w by
    np.interp inside [0, 1] and by the end segments' lines outside (written without
    segment weights)."""
    s = points.shape[0] - 1
    knots = np.linspace(0.0, 1.0, s + 1)
    if w < 0:
        return points[0] + (points[1] - points[0]) * (w * s)
    if w > 1:
        return points[s] + (points[s] - points[s - 1]) * ((w - 1) * s)
    return np.array([np.interp(w, knots, points[:, c]) for c in range(points.shape[1])])


def test_segment_weights_sum_the_increments_to_the_polyline():
    """Catches segment weights that do not reproduce the polyline (a wrong clamp, an end
    segment that stops instead of extrapolating, an off-by-one segment)."""
    rng = np.random.default_rng(2)
    for s in (1, 2, 3, 5):
        samples = rng.normal(size=(s, 4))
        points = np.concatenate([np.zeros((1, 4)), samples])
        increments = np.diff(points, axis=0)
        for w in np.concatenate([np.linspace(-1.3, 2.4, 37), np.arange(s + 1) / s]):
            got = segment_weights(w, s) @ increments
            np.testing.assert_allclose(got, _polyline(points, w), rtol=0, atol=1e-12)


def test_increment_sum_equals_polyline_interpolation():
    mesh = sphere(2)
    lib = random_library(mesh, 8, seed=3)
    rng = np.random.default_rng(5)
    for _ in range(20):
        w = rng.uniform(-1.5, 2.5, len(lib))
        ref = reference_displacement(lib, w)
        assert np.allclose(lib.displacement(w), ref, rtol=0, atol=1e-12)


def test_polyline_samples_are_hit_exactly_at_j_over_s():
    m = BasicMotion("m", [0, 3], np.arange(4 * 2 * 3, dtype=np.float32).reshape(4, 2, 3))
    for j in range(1, 5):
        assert np.array_equal(m.evaluate(j / 4), m.offsets[j - 1].astype(np.float64))
    assert np.array_equal(m.evaluate(0.0), np.zeros((2, 3)))


def test_clamp_applies_to_the_weight():
    m = BasicMotion("m", [1], [[[1.0, 0, 0]]], clamp=(-0.5, 1.5))
    assert m.evaluate(3.0)[0, 0] == pytest.approx(1.5)
    assert m.evaluate(-2.0)[0, 0] == pytest.approx(-0.5)


def test_target_names_round_trip():
    assert target_name("jaw_open", 1, 1) == "jaw_open"
    assert target_name("jaw_open", 2, 4) == "jaw_open#2/4"
    assert parse_target_name("jaw_open#2/4") == ("jaw_open", 2, 4)
    assert parse_target_name("mouthSmile_L") == ("mouthSmile_L", 1, 1)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(name="a b", indices=[0], offsets=[[[0, 0, 0]]]), "motion name"),
        (dict(name="m", indices=[2, 1], offsets=np.zeros((1, 2, 3))), "strictly increasing"),
        (dict(name="m", indices=[0], offsets=np.zeros((1, 2, 3))), "shape (S, 1, 3)"),
        (dict(name="m", indices=[0], offsets=[[[np.nan, 0, 0]]]), "NaN or inf"),
        (dict(name="m", indices=[0], offsets=[[[0, 0, 0]]], clamp=(1, 0)), "clamp"),
    ],
)
def test_bad_motions_are_rejected_with_a_message(kwargs, message):
    with pytest.raises(LibraryError, match=message.replace("(", r"\(").replace(")", r"\)")):
        BasicMotion(**kwargs)


def test_library_rejects_duplicates_and_out_of_range_support():
    lib = Library(4, [BasicMotion("a", [0], [[[1, 0, 0]]])])
    with pytest.raises(LibraryError, match="duplicate motion name 'a'"):
        lib.add(BasicMotion("a", [1], [[[1, 0, 0]]]))
    with pytest.raises(LibraryError, match="out of range for a mesh of 4 vertices"):
        lib.add(BasicMotion("b", [4], [[[1, 0, 0]]]))
    assert lib.names == ["a"] and lib["a"].support == 1
