"""The material function against a float64 plain-loop reference of equations (4)–(8)."""

from __future__ import annotations

import math

import numpy as np


from evolution.distances import line_distances
from evolution.genome import Genome, MainPath
from evolution.lines import trace_line
from evolution.material import Material, MaterialParams
from evolution.operators import SHAPES, mate, mutate, random_genome
from evolution.synthetic import mirror_map, nearest_vertex, two_spheres


def reference(material: Material, genome: Genome) -> np.ndarray:
    """(V, S, 3) float64: eqs (4)–(8) written out, one vertex and one data point at a time."""
    mesh, line, prm = material.mesh, material.line, material.params
    dist = line_distances(mesh, line, "heat")
    c = material.coefficients(genome)  # (n, S, 3) float64: eq. (4)'s c_i
    n, S, _ = c.shape
    R = prm.elasticity * mesh.d_max
    mu = prm.mu
    out = np.zeros((mesh.n_vertices, S, 3))
    for x in range(mesh.n_vertices):
        d = [float(dist.surface[i, x]) for i in range(n)]  # surface: Shepard weights
        r = [float(dist.space[i, x]) for i in range(n)]  # space: mollifier
        if any(di == 0.0 for di in d):  # at a data point the Shepard limit is that point
            w = [1.0 if di == 0.0 else 0.0 for di in d]
        else:
            sigma = [0.0 if math.isinf(di) else 1.0 / di**mu for di in d]  # eq. (7)
            total = sum(sigma)
            w = [s / total if total > 0 else 0.0 for s in sigma]
        for i in range(n):
            a = min(prm.inner * math.sqrt(sum(float(v) ** 2 for v in c[i, -1])), R * (1 - 1e-6))
            if r[i] <= a:  # eq. (8)
                lam = 1.0
            elif r[i] <= R:
                lam = (1.0 - (r[i] - a) / (R - a)) ** mu
            else:
                lam = 0.0
            out[x] += w[i] * lam * c[i]  # eq. (6)
    return out


def _genomes(frame, rng, n=6):
    out = [random_genome(frame, rng, shape)[0] for shape in SHAPES]
    for _ in range(n):
        g = out[int(rng.integers(len(out)))]
        out.append(mutate(g, rng.uniform(0, 1, frame.k), frame, rng)[0])
        out.append(mate([out[-1], out[int(rng.integers(len(out)))]], frame, rng)[0])
    return out


def test_fast_material_equals_the_float64_reference(mouth_material, mouth_frame, rng):
    mat = mouth_material
    tol = 1e-6 * mat.mesh.d_max
    genomes = _genomes(mouth_frame, rng, n=2)
    assert any(p.kind == "rigid" for g in genomes for p in g.paths)
    for g in genomes:
        ref = reference(mat, g)
        fast = np.zeros_like(ref)
        fast[mat.support] = mat.offsets(g).transpose(1, 0, 2)
        assert np.abs(fast - ref).max() <= tol, g


def test_large_inner_radius_takes_the_dense_path_and_still_matches(head_mesh, mouth, mouth_distances, mouth_frame):
    mat = Material(head_mesh, mouth, mouth_distances, MaterialParams(inner=20.0))
    T = 0.05 * head_mesh.d_max * np.array([0.0, 1.0, 0.0])
    g = Genome("mouth", (MainPath("translation", T),) * 3)
    ref = reference(mat, g)
    fast = np.zeros_like(ref)
    fast[mat.support] = mat.offsets(g).transpose(1, 0, 2)
    assert np.abs(fast - ref).max() <= 1e-6 * head_mesh.d_max


def test_batch_equals_one_at_a_time(mouth_material, mouth_frame, rng):
    genomes = _genomes(mouth_frame, rng, n=3)
    for one, many in zip([mouth_material.offsets(g) for g in genomes], mouth_material.offsets_many(genomes)):
        assert np.array_equal(one, many)


def test_exact_at_data_points(mouth_material, mouth_frame, rng):
    mat = mouth_material
    where = np.searchsorted(mat.support, mat.line.vertices)
    assert np.array_equal(mat.support[where], mat.line.vertices)  # line vertices are in the support
    for g in _genomes(mouth_frame, rng, n=2):
        got = mat.offsets(g)[:, where].transpose(1, 0, 2)
        assert np.abs(got - mat.coefficients(g)).max() <= 1e-6 * mat.mesh.d_max


def test_zero_beyond_R_and_the_support_is_where_lambda_is_positive(mouth_material, mouth_distances, mouth_frame, rng):
    mat = mouth_material
    nearest = mouth_distances.space.min(axis=0)
    assert np.array_equal(mat.support, np.flatnonzero(nearest < mat.R))
    g = random_genome(mouth_frame, rng, "lift")[0]
    dense = mat.motion(g).dense(mat.mesh.n_vertices)
    assert (dense[nearest >= mat.R] == 0).all()
    assert np.abs(dense[nearest < 0.5 * mat.R]).max() > 0  # and it does move what is near
    # the motion is a BasicMotion with S samples on that support
    m = mat.motion(g, name="lift_1")
    assert m.segments == 4 and np.array_equal(m.indices, mat.support) and m.meta["genome"] == g.to_json()


def test_mirrored_motion_of_a_symmetric_mesh_is_symmetric(mouth_material, mouth_frame, rng):
    mat, mesh = mouth_material, mouth_material.mesh
    mm = mirror_map(mesh)
    assert np.array_equal(mm[mat.line.vertices][::-1], mat.line.vertices)  # the line is its own mirror image
    assert mouth_frame.rig_plane and list(mouth_frame.pairs) == [2, 1, 0]
    M = np.array([-1.0, 1.0, 1.0])
    for _ in range(5):
        g, params = random_genome(mouth_frame, rng, "mirror")
        assert params["plane"] == "rig"
        full = np.zeros((mesh.n_vertices, 4, 3))
        full[mat.support] = mat.offsets(g).transpose(1, 0, 2)
        assert np.abs(full[mm] * M - full).max() <= 1e-5 * mesh.d_max
        assert np.abs(full).max() > 1e-3 * mesh.d_max  # not trivially symmetric


def test_other_components_get_zero_weight_never_nan():
    mesh = two_spheres(6, gap=0.2)  # close in space, infinitely far on the surface
    anchors = [nearest_vertex(mesh, p) for p in [(-0.3, 0.6, 0.6), (-0.1, 0.0, 0.5), (-0.3, -0.6, 0.6)]]
    line = trace_line(mesh, "edge", anchors)
    mat = Material(mesh, line, line_distances(mesh, line, "heat", disk_cache=False), MaterialParams(elasticity=0.5))
    g = Genome("edge", (MainPath("translation", (0.2, 0.0, 0.0)),) * 3)
    dense = mat.motion(g).dense(mesh.n_vertices)
    assert np.isfinite(dense).all()
    right = mesh.vertices[:, 0] > 0
    space_near = line_distances(mesh, line, "heat", disk_cache=False).space.min(axis=0) < mat.R
    assert (right & space_near).any()  # within R in space ...
    assert (dense[right] == 0).all()  # ... but on another component: untouched
    assert not np.isin(np.flatnonzero(right), mat.support).any()


# --------------------------------------------------------------------------- property test
from hypothesis import given, settings, strategies as st  # noqa: E402

from evolution.synthetic import head  # noqa: E402

_SMALL = {}


def _small_material():
    if not _SMALL:
        mesh = head(8)
        anchors = [nearest_vertex(mesh, p) for p in [(-0.5, -0.3, 0.6), (0.0, -0.35, 0.85), (0.5, -0.3, 0.6)]]
        line = trace_line(mesh, "mouth", anchors)
        for e in (0.15, 0.3, 0.6):
            _SMALL[e] = Material(mesh, line, line_distances(mesh, line, "heat", disk_cache=False),
                                 MaterialParams(elasticity=e, mu=2.0, inner=0.5, samples=3))
    return _SMALL


_vec = st.tuples(*[st.floats(-0.3, 0.3, allow_nan=False)] * 3)
_path = st.one_of(
    st.builds(lambda t: MainPath("translation", t), _vec),
    st.builds(lambda t, w, c: MainPath("rigid", t, w, c), _vec, st.tuples(*[st.floats(-1.0, 1.0)] * 3), _vec),
)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(paths=st.tuples(_path, _path, _path), e=st.sampled_from([0.15, 0.3, 0.6]))
def test_property_fast_equals_reference_on_arbitrary_genomes(paths, e):
    mat = _small_material()[e]
    g = Genome("mouth", paths, samples=3)
    ref = reference(mat, g)
    fast = np.zeros_like(ref)
    fast[mat.support] = mat.offsets(g).transpose(1, 0, 2)
    assert np.abs(fast - ref).max() <= 1e-6 * mat.mesh.d_max
