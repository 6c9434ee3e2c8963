"""Issue 12, point 5: numbers the docstrings state, measured on the test head and pinned.

Each test measures a figure independently (float64, from its definition) and checks both
the band it lies in and that the docstring states it — the docstrings said "≈ 0.3 %" off
exact for the heat method, "λ stays continuous" when a_i ≥ R, and 20 % symmetric random
motions; the measurements say 0.8 % (13 % at the first ring), a step at R, and 30-35 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from evolution import distances as dist
from evolution import material as material_module
from evolution import operators
from evolution.lines import edge_graph, trace_line
from evolution.operators import SHAPES, LineFrame, random_genome
from evolution.synthetic import mirror_map, nearest_vertex

SYMMETRY = {"axis": "x", "center": 0.0}


def _flat(text: str) -> str:
    return " ".join(text.split())


def test_heat_distances_are_as_far_off_exact_as_the_docstring_says(head_mesh, mouth):
    pytest.importorskip("pygeodesic")
    sources = mouth.vertices[::4]
    exact = dist.surface_distances(head_mesh, sources, "exact")
    heat = dist.surface_distances(head_mesh, sources, "heat")
    err = np.abs(heat - exact)
    off = exact > 0
    R = 0.3 * head_mesh.d_max
    near = off & (exact < R)
    ring = np.zeros_like(off)
    graph = edge_graph(head_mesh)
    for i, s in enumerate(sources):
        ring[i, graph[int(s)].indices] = True
    mean = err.mean() / exact.mean()
    within = (err[near] / exact[near]).mean()
    first = (err[ring] / exact[ring]).mean()
    # measured: 0.81 %, 1.60 %, 12.9 % (max 17 %); dijkstra 7.1 % too long
    assert 0.006 < mean < 0.010 and 0.013 < within < 0.019 and 0.10 < first < 0.16
    assert err[near].max() < 0.02 * R
    dijkstra = dist.surface_distances(head_mesh, sources, "dijkstra")
    too_long = ((dijkstra - exact)[off] / exact[off]).mean()
    assert 0.06 < too_long < 0.08
    doc = _flat(dist.__doc__)
    for stated in ("0.8 % of the mean distance", "1.6 % relative within R", "13 % (up to 17 %) at the first ring",
                   "7 % on average"):
        assert stated in doc, stated
    assert "0.3 %" not in doc


def _shepard(distances, i):
    """(V,) float64 Shepard weight w_i = σ_i / Σ σ_k, σ = 1/d², from the distances alone (0 where undefined)."""
    d = distances.surface.astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        sigma = d**-2.0
        w = sigma[i] / sigma.sum(axis=0)
    return np.nan_to_num(w, nan=0.0, posinf=0.0)


def test_lambda_is_a_step_at_R_once_a_reaches_R(head_mesh, mouth, mouth_distances, mouth_material):
    # one data point moves (the middle main vertex), every other stays: f = w_i·λ_i·c_i, so
    # λ_i = f·c_i / (|c_i|² w_i) where w_i is large enough to read it
    mat, n, i = mouth_material, mouth.n, int(mouth.main[1])
    R = mat.R
    r = mouth_distances.space.astype(np.float64)[i]
    w = _shepard(mouth_distances, i)
    edge = float(np.linalg.norm(np.diff(head_mesh.vertices[head_mesh.edges].astype(np.float64), axis=1), axis=2).mean())
    band = (w > 1e-2) & (r < R) & (r > R - edge)  # vertices within one edge inside R
    outside = (w > 1e-2) & (r > R)
    assert band.sum() > 20

    def lam(size):
        T = np.array([0.3, 1.0, 0.2])
        T *= size * R / np.linalg.norm(T)
        c = np.zeros((n, 4, 3))
        c[i] = np.outer(np.arange(1, 5) / 4, T)
        f = np.zeros((head_mesh.n_vertices, 3))
        f[mat.support] = mat.end_offsets(c)
        return (f @ T) / (T @ T) / np.where(w > 1e-2, w, 1.0)

    # a_i = inner·|c_i(1)| = R/2: eq. (8) falls off to ≈ 0 an edge short of R (measured 0.019)
    soft = lam(1.0)
    a = 0.5 * R
    want = np.where(r <= a, 1.0, (np.clip(R - r, 0.0, None) / (R - a)) ** 2)
    assert np.abs(soft - want)[w > 1e-2].max() < 1e-5 and soft[band].max() < 0.03
    # a_i = 1.5 R (capped): λ_i = 1 right up to R and 0 beyond it — a jump of 1 across the edge at R
    hard = lam(3.0)
    assert hard[band].min() > 1.0 - 1e-5 and np.abs(hard[outside]).max() == 0.0
    doc = _flat(material_module.__doc__)
    assert "a step at r_i = R" in doc and "λ stays continuous" not in doc


def _symmetric_shares(mesh, line, n=4000):
    """Share of random motions whose line samples are mirror images of themselves (exactly, and
    within 5 % of their size), overall and per shape; the vertex mirror map from the mesh itself."""
    mm = mirror_map(mesh)
    frame = LineFrame.of(mesh, line, 4, SYMMETRY)
    pos = {int(u): j for j, u in enumerate(line.vertices)}
    twin = np.array([pos[int(mm[u])] for u in line.vertices])
    flip = np.array([-1.0, 1.0, 1.0])
    rng = np.random.default_rng(0)
    exact, near, per = 0, 0, {s: [0, 0] for s in SHAPES}
    for _ in range(n):
        g, params = random_genome(frame, rng)
        x = frame.geometry.line_samples(g)
        rel = np.linalg.norm(x[twin] * flip - x) / np.linalg.norm(x)
        exact += rel < 1e-9
        near += rel < 0.05
        per[params["shape"]][0] += rel < 1e-9
        per[params["shape"]][1] += 1
    return exact / n, near / n, {s: a / max(b, 1) for s, (a, b) in per.items()}


def test_the_share_of_symmetric_random_motions_is_what_the_docstring_says(head_mesh, mouth):
    # open line (the mouth): mirror + twist = 30 %; measured 30.5 % exact, 31.1 % within 5 %
    exact, near, per = _symmetric_shares(head_mesh, mouth)
    assert abs(exact - (SHAPES["mirror"] + SHAPES["twist"])) < 0.02 and exact <= near < exact + 0.02
    assert per["mirror"] == per["twist"] == 1.0 and per["free"] == per["lift"] == per["pull"] == per["bulge"] == 0.0
    # closed line (a ring round the head, starting on the plane): mirror + bulge = 35 %; measured 35.0 %
    mm = mirror_map(head_mesh)
    front, left, back = (nearest_vertex(head_mesh, p) for p in ((0, -0.3, 0.9), (-0.8, -0.3, 0.0), (0, -0.3, -0.9)))
    ring = trace_line(head_mesh, "ring", [front, left, back, int(mm[left])], True, SYMMETRY)
    exact, near, per = _symmetric_shares(head_mesh, ring)
    assert abs(exact - (SHAPES["mirror"] + SHAPES["bulge"])) < 0.02 and exact <= near < exact + 0.02
    assert per["mirror"] == per["bulge"] == 1.0 and per["twist"] == per["lift"] == 0.0
    doc = _flat(operators.__doc__)
    assert "30 % of an open line's random motions are symmetric" in doc and "35 % of a closed line's" in doc
