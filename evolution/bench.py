"""``mimesys bench material``: Basic Motions per second, operator + material function.

Distances are computed (or read from the cache) before the clock starts, as in a
session. The loop is what a session does: a population of random individuals, then
operations random / mutate / mate in turn, each making ``batch`` descendants (the
studio's row of descendants, default 8) turned into ``BasicMotion``s by one
``Material.motions`` call; ``motions_per_s_one_at_a_time`` is the same with batch 1. Beside it,
scipy's ``RBFInterpolator`` (thin-plate spline) over the same data points (the line
vertices) and values (their 3·S polyline samples), evaluated on the same support.

Without a rig the mesh is the synthetic 20,252-vertex ellipsoid head of
``evolution.synthetic`` with a 'mouth' line across its front.
"""

from __future__ import annotations

import time

import numpy as np

from .distances import line_distances
from .lines import ActiveLine, line_from_rig, trace_line
from .material import Material, MaterialParams, single_threaded_blas
from .operators import LineFrame, mate, mutate, random_genome

__all__ = ["bench_material", "synthetic_case"]


def synthetic_case(frequency: int = 45):
    """(mesh, line, symmetry) of the synthetic head: 10·f² + 2 vertices, a mouth line across the front."""
    from .synthetic import head, nearest_vertex

    mesh = head(frequency)
    anchors = [nearest_vertex(mesh, p) for p in [(-0.5, -0.3, 0.6), (0.0, -0.35, 0.85), (0.5, -0.3, 0.6)]]
    return mesh, trace_line(mesh, "mouth", anchors), {"axis": "x", "center": 0.0}


def _motion_rate(material: Material, frame: LineFrame, rng: np.random.Generator, n: int, batch: int) -> float:
    """Motions per second: operations of `batch` descendants each (random / mutate / mate in turn)."""
    population = [random_genome(frame, rng)[0] for _ in range(8)]
    made = 0
    start = time.perf_counter()
    step = 0
    while made < n:
        op = step % 3
        if op == 0:
            children = [random_genome(frame, rng)[0] for _ in range(batch)]
        elif op == 1:
            parent = population[step % 8]
            children = [mutate(parent, rng.uniform(0.3, 0.9, frame.k), frame, rng)[0] for _ in range(batch)]
        else:
            a, b = population[step % 8], population[(step + 3) % 8]
            children = [mate([a, b], frame, rng)[0] for _ in range(batch)]
        if batch == 1:
            material.motion(children[0])
        else:
            material.motions(children)
        made += batch
        step += 1
    return made / (time.perf_counter() - start)


def _rbf_rate(material: Material, frame: LineFrame, rng: np.random.Generator, n: int) -> float | None:
    from scipy.interpolate import RBFInterpolator

    centres = material.geometry.rest
    targets = material.mesh.vertices[material.support].astype(np.float64)
    start = time.perf_counter()
    for _ in range(n):
        g, _ = random_genome(frame, rng)
        c = material.coefficients(g)
        values = c.reshape(len(c), -1)
        try:
            RBFInterpolator(centres, values, kernel="thin_plate_spline")(targets)
        except np.linalg.LinAlgError:  # coplanar line points: the degree-1 polynomial is singular
            return None
    return n / (time.perf_counter() - start)


def bench_material(
    mesh=None,
    line: ActiveLine | None = None,
    *,
    params: MaterialParams | None = None,
    symmetry: dict | None = None,
    motions: int = 3000,
    rbf_motions: int = 40,
    seed: int = 0,
    method: str | None = None,
    batch: int = 8,
) -> dict:
    """Run the benchmark; returns the JSON-able result (see module docstring)."""
    name = "synthetic head"
    if mesh is None:
        mesh, line, symmetry = synthetic_case()
    else:
        name = mesh.name
    params = params or MaterialParams()
    t0 = time.perf_counter()
    distances = line_distances(mesh, line, method)
    t1 = time.perf_counter()
    material = Material(mesh, line, distances, params)
    t2 = time.perf_counter()
    frame = LineFrame.of(mesh, line, params.samples, symmetry)
    rng = np.random.default_rng(seed)
    with single_threaded_blas() as limited:
        _motion_rate(material, frame, rng, min(200, motions), batch)  # warm-up: caches, allocator
        rate = _motion_rate(material, frame, rng, motions, batch)
        single = _motion_rate(material, frame, rng, max(motions // 4, 1), 1)
        rbf = _rbf_rate(material, frame, rng, rbf_motions)
    return {
        "mesh": name,
        "vertices": mesh.n_vertices,
        "line": line.name,
        "line_points": line.n,
        "support": material.n_support,
        "elasticity": params.elasticity,
        "mu": params.mu,
        "inner": params.inner,
        "samples": params.samples,
        "motions": motions,
        "batch": batch,
        "motions_per_s": round(rate, 1),
        "motions_per_s_one_at_a_time": round(single, 1),
        "rbf_motions_per_s": None if rbf is None else round(rbf, 2),
        "speedup_vs_rbf": None if rbf is None else round(rate / rbf, 1),
        "target_motions_per_s": 1000,
        "distance_method": distances.method,
        "distances_s": round(t1 - t0, 4),
        "material_setup_s": round(t2 - t1, 4),
        "blas_single_thread": bool(limited),
    }


def bench_rig(rig_spec: str, line_name: str | None, **kw) -> dict:
    """The benchmark on a rig's line (the only line when there is one and none is named)."""
    from runtime.rig import load_rig

    from .errors import EvolutionError

    rig = load_rig(rig_spec)
    if line_name is None:
        if len(rig.lines) != 1:
            raise EvolutionError(f"{rig.directory / 'rig.toml'}: name a line with --line ({', '.join(sorted(rig.lines)) or 'none'})")
        line_name = next(iter(rig.lines))
    line = line_from_rig(rig, line_name)
    return bench_material(rig.mesh, line, params=MaterialParams.of(rig.material), symmetry=rig.symmetry, **kw)
