"""Surface (geodesic) and space (Euclidean) distances from the vertices of an Active Line.

The material function (§6.3) uses the surface distance in the Shepard weights and
the space distance in the mollifier. Surface distances are computed once per
(mesh content hash, line, method) and cached in memory and on disk under
``cache_dir()/evolution/``, so reopening a rig costs one file read.

Methods (``method=``):

- ``"heat"`` (default): the heat method, potpourri3d's ``MeshHeatMethodDistanceSolver``
  (its default time step; one factorisation, then one solve per line vertex). Measured
  against ``"exact"`` on the 2,562-vertex test head from every 4th mouth vertex
  (``test_evo_fixes.py`` pins these): the mean error is 0.8 % of the mean distance (1.0 %
  relative per vertex; 0.8 % on the test sphere too, where exact is 0.07 % off the
  analytic geodesic); 1.6 % relative within R = 0.3·d_max, where the material function
  uses them (the largest error there 1.8 % of R); and 13 % (up to 17 %) at the first ring
  of neighbours of the source — the heat method smooths over about an edge, so the
  Shepard weights σ = 1/d^µ of the line's own neighbours are the least accurate (≈ 26 %
  at µ = 2); the line vertices themselves are exact whatever the distances.
- ``"exact"``: MMP exact polyhedral geodesics through ``pygeodesic`` — the test reference
  (hundreds of ms per source: not for 20k-vertex meshes in a hurry).
- ``"dijkstra"``: shortest edge paths, scipy ``csgraph`` (too long: 7 % on average on
  the test head, 8.5 % within R; the error does not shrink under refinement). Used, with
  an ``EvolutionWarning``, when potpourri3d is missing or the heat method fails on the mesh.

Every method solves on the connected component that holds the line (one line is always
inside one component: it is an edge path); vertices of other components are at distance
``inf``, which the material function turns into a Shepard weight of 0, never NaN.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse.csgraph import connected_components, dijkstra

from runtime.mesh import Mesh

from .errors import EvolutionError, EvolutionWarning
from .lines import ActiveLine, edge_graph

__all__ = ["LineDistances", "line_distances", "surface_distances", "space_distances", "default_method", "METHODS"]

METHODS = ("heat", "exact", "dijkstra")
_CACHE_VERSION = 1


@dataclass(frozen=True, eq=False)
class LineDistances:
    """Distances from the n line vertices to all V mesh vertices (mesh units).

    surface : (n, V) float32, geodesic; inf on other components; 0 at each line vertex itself
    space   : (n, V) float32, Euclidean
    method  : which surface method produced `surface`
    """

    surface: np.ndarray
    space: np.ndarray
    method: str


def default_method() -> str:
    """'heat' when potpourri3d imports, else 'dijkstra' (with an EvolutionWarning)."""
    try:
        import potpourri3d  # noqa: F401
    except ImportError:
        warnings.warn(
            "potpourri3d is not installed: surface distances fall back to edge Dijkstra (≈7 % too long); "
            "pip install 'mimesys[evolve]' for the heat method",
            EvolutionWarning,
            stacklevel=3,
        )
        return "dijkstra"
    return "heat"


def space_distances(mesh: Mesh, sources: np.ndarray) -> np.ndarray:
    """(n, V) float32 Euclidean distances from the source vertices to every vertex."""
    v = mesh.vertices.astype(np.float64)
    s = v[np.asarray(sources, np.int64)]
    # coordinate differences, squared and added in a fixed order: exact-rounded arithmetic, so the
    # same bits on every CPU (|s|² + |v|² − 2·s·v through BLAS rounds by its kernel, and cancels)
    d2 = np.zeros((len(s), len(v)))
    for c in range(3):
        diff = s[:, c : c + 1] - v[:, c]
        d2 += diff * diff
    d = np.sqrt(d2)
    d[np.arange(len(s)), np.asarray(sources)] = 0.0
    return d.astype(np.float32)


def _component(mesh: Mesh, vertex: int) -> tuple[np.ndarray, np.ndarray]:
    """(vertex ids of the component holding `vertex`, its faces re-indexed to those ids)."""
    labels = mesh._cache.get("evolution.components")
    if labels is None:
        labels = connected_components(edge_graph(mesh), directed=False)[1]
        mesh._cache["evolution.components"] = labels
    ids = np.flatnonzero(labels == labels[vertex])
    local = np.full(mesh.n_vertices, -1, np.int64)
    local[ids] = np.arange(len(ids))
    f = mesh.faces.astype(np.int64)
    faces = local[f[labels[f[:, 0]] == labels[vertex]]]
    return ids, faces


def surface_distances(mesh: Mesh, sources: np.ndarray, method: str = "heat") -> np.ndarray:
    """(n, V) float64 surface distances from each source vertex; inf off the sources' component.

    All sources must lie on one connected component (true for the vertices of a line).
    """
    sources = np.asarray(sources, np.int64)
    if method not in METHODS:
        raise EvolutionError(f"unknown distance method {method!r} (expected one of {', '.join(METHODS)})")
    out = np.full((len(sources), mesh.n_vertices), np.inf)
    if method == "dijkstra":
        out[:] = dijkstra(edge_graph(mesh), directed=False, indices=sources)
    else:
        ids, faces = _component(mesh, int(sources[0]))
        local = np.full(mesh.n_vertices, -1, np.int64)
        local[ids] = np.arange(len(ids))
        if (local[sources] < 0).any():
            raise EvolutionError(f"{mesh.name}: the sources do not lie on one connected component")
        v = mesh.vertices[ids].astype(np.float64)
        if method == "heat":
            try:
                out[:, ids] = _heat(v, faces, local[sources])
            except ImportError:
                return surface_distances(mesh, sources, default_method())
            except Exception as exc:  # potpourri3d raises RuntimeError/ValueError on bad meshes
                warnings.warn(
                    f"{mesh.name}: the heat method failed ({exc}); using edge Dijkstra distances",
                    EvolutionWarning,
                    stacklevel=2,
                )
                return surface_distances(mesh, sources, "dijkstra")
        else:
            out[:, ids] = _exact(v, faces, local[sources])
    out = np.where(np.isfinite(out), np.maximum(out, 0.0), np.inf)
    out[np.arange(len(sources)), sources] = 0.0
    return out


def _heat(v: np.ndarray, faces: np.ndarray, sources: np.ndarray) -> np.ndarray:
    import potpourri3d as pp3d

    solver = pp3d.MeshHeatMethodDistanceSolver(v, faces)
    return np.stack([solver.compute_distance(int(s)) for s in sources])


def _exact(v: np.ndarray, faces: np.ndarray, sources: np.ndarray) -> np.ndarray:
    from runtime.errors import require

    geodesic = require("pygeodesic.geodesic", "test", "exact geodesic distances")
    algo = geodesic.PyGeodesicAlgorithmExact(v, faces.astype(np.int32))
    rows = []
    for s in sources:
        d, _ = algo.geodesicDistances(np.array([int(s)]), None)
        rows.append(np.asarray(d, np.float64))
    return np.stack(rows)


_SOLVERS = {"heat": "potpourri3d", "exact": "pygeodesic", "dijkstra": "scipy"}


def solver_tag(method: str) -> str:
    """`method` and the version of the library that computes it (a new version may give other
    distances: a cache file of another version is not reused)."""
    from importlib import metadata

    try:
        version = metadata.version(_SOLVERS[method])
    except (KeyError, metadata.PackageNotFoundError):
        version = "0"
    return f"{method}{version}"


def _cache_path(mesh: Mesh, line: ActiveLine, method: str) -> Path:
    from runtime.rig import cache_dir

    return cache_dir() / "evolution" / f"{mesh.content_hash[:24]}-{line.key}-{solver_tag(method)}-v{_CACHE_VERSION}.npz"


def line_distances(mesh: Mesh, line: ActiveLine, method: str | None = None, *, disk_cache: bool = True) -> LineDistances:
    """Surface and space distances from every vertex of `line`, cached per (mesh hash, line, method)."""
    method = method or default_method()
    memo = mesh._cache.setdefault("evolution.distances", {})
    key = (line.key, method)
    if key in memo:
        return memo[key]
    surface = None
    path = _cache_path(mesh, line, method) if disk_cache else None
    if path is not None and path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                if z["surface"].shape == (line.n, mesh.n_vertices) and np.array_equal(z["line"], line.vertices):
                    surface = z["surface"]
        except (OSError, ValueError, KeyError):
            surface = None  # a damaged cache file is recomputed and replaced
    if surface is None:
        surface = surface_distances(mesh, line.vertices, method).astype(np.float32)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f"{path.stem}.tmp{os.getpid()}.npz")
            np.savez(tmp, surface=surface, line=line.vertices)
            os.replace(tmp, path)  # atomic: readers never see half a file
    result = LineDistances(surface=surface, space=space_distances(mesh, line.vertices), method=method)
    memo[key] = result
    return result
