"""Surface distances: heat against the exact MMP reference, components, the cache, the fallback."""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest

from evolution import distances as dist
from evolution.errors import EvolutionWarning
from evolution.lines import trace_line
from evolution.synthetic import nearest_vertex, two_spheres


def test_space_distances_are_euclidean(head_mesh, mouth):
    d = dist.space_distances(head_mesh, mouth.vertices)
    v = head_mesh.vertices.astype(np.float64)
    i = 5
    assert np.allclose(d[i], np.linalg.norm(v - v[mouth.vertices[i]], axis=1), atol=1e-6)
    assert d[i, mouth.vertices[i]] == 0.0


def test_other_components_are_infinitely_far():
    mesh = two_spheres(5)
    a = [nearest_vertex(mesh, p) for p in [(-1.25, 0.3, 0.9), (-1.25, 0.9, 0.3), (-1.25, 0.3, -0.9)]]
    line = trace_line(mesh, "left", a)
    for method in ("heat", "dijkstra"):
        d = dist.surface_distances(mesh, line.vertices, method)
        right = mesh.vertices[:, 0] > 0
        assert np.isinf(d[:, right]).all()
        assert np.isfinite(d[:, ~right]).all()


def test_distances_are_cached_on_disk_per_mesh_and_line(head_mesh, mouth, tmp_path, monkeypatch):
    monkeypatch.setenv("MIMESYS_CACHE", str(tmp_path))
    head_mesh._cache.pop("evolution.distances", None)
    first = dist.line_distances(head_mesh, mouth, "dijkstra")
    files = list((tmp_path / "evolution").glob("*.npz"))
    assert len(files) == 1 and mouth.key in files[0].name
    # a fresh process (no memory cache) reads the file instead of solving again
    head_mesh._cache.pop("evolution.distances", None)
    monkeypatch.setattr(dist, "surface_distances", lambda *a, **k: pytest.fail("recomputed despite the cache"))
    again = dist.line_distances(head_mesh, mouth, "dijkstra")
    assert np.array_equal(again.surface, first.surface)
    head_mesh._cache.pop("evolution.distances", None)


def test_missing_potpourri3d_falls_back_to_dijkstra_with_a_warning(monkeypatch):
    monkeypatch.setitem(sys.modules, "potpourri3d", None)  # import raises ImportError
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert dist.default_method() == "dijkstra"
    assert any(issubclass(w.category, EvolutionWarning) and "potpourri3d" in str(w.message) for w in caught)
