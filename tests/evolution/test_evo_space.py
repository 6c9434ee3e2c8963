"""Motion spaces: several lines, material genes, two-sided elasticity; and the least-squares floor.

The golden reference here is written from the paper's equations (6)–(8) and the module's
stated rules (sides from n × t, one data point per shared vertex), dense and in float64,
without any of evolution.space's or evolution.material's code paths (kernels, float32,
sorted prefixes, the Q·s trick).
"""

from __future__ import annotations

import numpy as np
import pytest

from evolution.distances import line_distances
from evolution.errors import EvolutionError
from evolution.floor import error_rel, floor, reference
from evolution.genome import MainPath
from evolution.lines import trace_line
from evolution.material import Material, MaterialParams
from evolution.space import GeneBounds, Genes, MotionGenome, MotionSpace, load_genome
from evolution.synthetic import mirror_map, nearest_vertex

SYM = {"axis": "x", "center": 0.0}
UPPER = [(-0.5, -0.3, 0.6), (0.0, -0.25, 0.88), (0.5, -0.3, 0.6)]
LOWER = [(-0.5, -0.3, 0.6), (0.0, -0.42, 0.82), (0.5, -0.3, 0.6)]
CHEEK = [(-0.62, -0.05, 0.5), (-0.5, 0.05, 0.62), (-0.35, 0.1, 0.74)]


@pytest.fixture(scope="module")
def lips(head_mesh):
    ids = lambda pts: [nearest_vertex(head_mesh, p) for p in pts]  # noqa: E731
    up = trace_line(head_mesh, "lip_upper", ids(UPPER))
    lo = trace_line(head_mesh, "lip_lower", ids(LOWER))
    ch = trace_line(head_mesh, "cheek_l", ids(CHEEK))
    return up, lo, ch


def _space(mesh, lines, bounds=None, params=MaterialParams()):
    return MotionSpace(mesh, lines, [line_distances(mesh, ln, "heat") for ln in lines], params, bounds, SYM)


GENES = GeneBounds((0.1, 0.5), (1.0, 4.0), (0.0, 1.0), sides=True)


def _golden(mesh, lines, genome, genes):
    """Dense float64 eq. (6)–(8) over the union of the lines, two radii by side."""
    v = mesh.vertices.astype(np.float64)
    normals = mesh.normals.astype(np.float64)
    pts, vals, bins = [], [], []
    k = 0
    slot = {}
    for ln in lines:  # slots: main vertices, shared once (first line's order)
        for mv in ln.main_vertices.tolist():
            slot.setdefault(mv, len(slot))
    for ln in lines:
        from evolution.genome import Genome, LineGeometry

        g = Genome(ln.name, tuple(genome.paths[slot[int(m)]] for m in ln.main_vertices), genome.samples)
        c = LineGeometry.of(mesh, ln).line_samples(g)[:, -1, :]
        p = v[ln.vertices]
        t = (np.roll(p, -1, 0) - np.roll(p, 1, 0)) if ln.closed else np.gradient(p, axis=0)
        b = np.cross(normals[ln.vertices], t)
        b /= np.linalg.norm(b, axis=1, keepdims=True)
        if np.sum(b[:, 1]) < 0:  # open lines: "above" is +y on average
            b = -b
        for i, vid in enumerate(ln.vertices.tolist()):
            pts.append(vid)
            vals.append(c[i])
            bins.append(b[i])
        k += 1
    pts = np.array(pts)
    vals, bins = np.array(vals), np.array(bins)
    # one data point per vertex: the mean of its lines' values (and the first line's binormal)
    uniq = list(dict.fromkeys(pts.tolist()))
    U = np.array([vals[pts == u].mean(axis=0) for u in uniq])
    B = np.array([bins[np.flatnonzero(pts == u)[0]] for u in uniq])
    dist = {ln.name: line_distances(mesh, ln, "heat") for ln in lines}
    rows_s, rows_r = [], []
    for u in uniq:
        for ln in lines:
            hit = np.flatnonzero(ln.vertices == u)
            if hit.size:
                rows_s.append(dist[ln.name].surface[hit[0]].astype(np.float64))
                rows_r.append(dist[ln.name].space[hit[0]].astype(np.float64))
                break
    d, r = np.array(rows_s).T, np.array(rows_r).T  # (V, n)
    side = ((v[:, None, :] - v[uniq][None]) * B[None]).sum(-1) >= 0
    mu = genes.mu
    with np.errstate(divide="ignore"):
        sig = np.where(np.isfinite(d), d**-mu, 0.0)
    z = d <= 0
    at = z.any(1)
    sig[at] = z[at]
    tot = sig.sum(1, keepdims=True)
    w = np.divide(sig, tot, out=np.zeros_like(sig), where=tot > 0)
    R = np.where(side, genes.elasticity, genes.elasticity_below) * mesh.d_max
    a = np.minimum(genes.inner * np.linalg.norm(U, axis=1)[None], R * (1 - 1e-6))
    lam = np.where(r <= a, 1.0, np.clip(1 - (r - a) / (R - a), 0, 1) ** mu)
    return (w * lam) @ U, np.array(uniq), U, r


def _random_motion(space, rng, genes):
    g, _ = space.random(rng, "free")
    return g.with_genes(genes)


def test_two_sided_union_matches_the_float64_equations(head_mesh, lips):
    """Catches: a wrong side kernel (sides swapped, the other side's pairs left in), a_i from the wrong
    radius, Shepard over one line instead of the union, shared corners counted twice."""
    up, lo, _ = lips
    space = _space(head_mesh, [up, lo], GENES)
    eg = GENES.e_grid()
    rng = np.random.default_rng(3)
    for e_up, e_dn, mu, inner in [(eg[8], eg[2], 2.0, 0.5), (eg[1], eg[9], 3.0, 0.0), (eg[5], eg[5], 1.0, 0.9)]:
        genes = Genes(float(e_up), float(e_dn), mu, inner)
        g = _random_motion(space, rng, genes)
        want, *_ = _golden(head_mesh, [up, lo], g, genes)
        got = space.dense(g)
        assert np.abs(got - want).max() < 2e-6 * head_mesh.d_max, (e_up, e_dn)
        assert np.abs(want).max() > 1e-3 * head_mesh.d_max  # the motion moves something
        # the float64 reference of evolution.floor is the same equations
        assert np.abs(reference(space, g) - want).max() < 1e-9 * head_mesh.d_max


def test_exact_at_every_line_point_and_zero_beyond_the_larger_radius(head_mesh, lips):
    """Catches: a union that averages the shared corner with its neighbours, λ_i(v_i) ≠ 1, or support
    leaking past max(e_above, e_below)·d_max."""
    up, lo, ch = lips
    space = _space(head_mesh, [up, lo, ch], GENES)
    eg = GENES.e_grid()
    genes = Genes(float(eg[6]), float(eg[3]), 2.0, 0.7)
    g = _random_motion(space, np.random.default_rng(5), genes)
    want, pts, U, r = _golden(head_mesh, [up, lo, ch], g, genes)
    got = space.dense(g)
    assert np.abs(got[pts] - U).max() < 1e-6 * head_mesh.d_max
    far = r.min(axis=1) > genes.elasticity * head_mesh.d_max
    assert far.sum() > 100 and not got[far].any()
    # the two lips share their corners: one slot each, so 3 + 3 − 2 main points
    assert space.k == 4 + 3


def test_one_line_fixed_material_is_the_papers_material(head_mesh, mouth, mouth_distances, mouth_frame):
    """Catches: the space changing the one-line path (a different union order, duplicate handling)."""
    from evolution.operators import random_genome

    params = MaterialParams()
    space = MotionSpace(head_mesh, [mouth], [mouth_distances], params, None, SYM)
    mat = Material(head_mesh, mouth, mouth_distances, params)
    rng = np.random.default_rng(9)
    for shape in ("free", "twist", "mirror"):
        g, _ = random_genome(mouth_frame, rng, shape)
        np.testing.assert_array_equal(space.offsets(g), mat.offsets(g))
    assert space.rest().genes is None  # no [genes]: the paper's fixed material, nothing evolves


def test_operators_keep_genes_on_the_grid_and_respect_qualities(head_mesh, lips):
    """Catches: genes leaving their bounds or grid, q = 1 still moving a slot or a gene, a mate of two
    copies drifting, the union mirror prior not mirror-symmetric."""
    up, lo, _ = lips
    space = _space(head_mesh, [up, lo], GENES)
    rng = np.random.default_rng(11)
    eg, mg = GENES.e_grid(), GENES.mu_grid()
    g, _ = space.random(rng)
    for _ in range(60):
        g, _ = space.mutate(g, rng.uniform(0, 0.9, space.k), rng)
        assert g.genes.elasticity in eg and g.genes.elasticity_below in eg and g.genes.mu in mg
        assert 0.0 <= g.genes.inner <= 1.0
    same, _ = space.mutate(g, np.ones(space.k), rng)
    assert same.paths == g.paths and same.genes == g.genes
    child, _ = space.mate([g, g], rng)
    np.testing.assert_allclose(space.main_ends(child), space.main_ends(g), atol=1e-12)
    assert child.genes == g.genes
    sym, params = space.random(rng, "mirror")
    assert params["plane"] == "rig"
    ends = space.main_ends(sym)
    m = space.slot_frame.pairs
    mirrored = ends[m] * np.array([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(mirrored, ends, atol=1e-12)
    # and the motion itself is mirror-symmetric (the rig plane pairs every slot)
    mm = mirror_map(head_mesh, 0)
    d = space.dense(sym)
    np.testing.assert_allclose(d[mm] * np.array([-1, 1, 1]), d, atol=2e-5 * head_mesh.d_max)


def test_motion_genome_json_round_trip_and_dispatch(head_mesh, lips, mouth_frame):
    """Catches: genes or lines lost in storage, a one-line genome read as a motion (or back)."""
    from evolution.operators import random_genome

    up, lo, _ = lips
    space = _space(head_mesh, [up, lo], GENES)
    g, _ = space.random(np.random.default_rng(2))
    back = load_genome(g.dumps())
    assert isinstance(back, MotionGenome) and back == g
    one, _ = random_genome(mouth_frame, np.random.default_rng(2))
    assert load_genome(one.dumps()) == one
    with pytest.raises(EvolutionError, match="does not fit"):
        space.check(MotionGenome(("lip_upper",), (MainPath(),) * 3))


def test_gene_bounds_from_toml_are_checked():
    p = MaterialParams()
    b = GeneBounds.of_toml({"elasticity": [0.05, 0.4], "mu": 2.0}, p)
    assert b.sides and b.mu == (2.0, 2.0) and b.inner == (p.inner, p.inner)
    with pytest.raises(EvolutionError, match="unknown \\[genes\\] key 'elastic'"):
        GeneBounds.of_toml({"elastic": [0.1, 0.2]}, p)
    with pytest.raises(EvolutionError, match="elasticity"):
        GeneBounds.of_toml({"elasticity": [0.5, 0.1]}, p)


def test_floor_is_zero_for_a_motion_of_the_space_and_orders_the_forms(head_mesh, lips):
    """Catches: a floor optimiser that does not converge (it must find a genome the target was made
    from), and the form comparison the issue asks for: a richer space never has a higher floor on
    a target of the narrower one."""
    up, lo, _ = lips
    space = _space(head_mesh, [up, lo], GENES)
    eg = GENES.e_grid()
    genes = Genes(float(eg[7]), float(eg[3]), 2.0, 0.3)
    g = space.random(np.random.default_rng(4), "free")[0].with_genes(genes)
    target = space.dense(g)
    res = floor(space, target)
    assert res.error < 1e-3
    assert error_rel(space, res.genome, target) == pytest.approx(res.error)
    # that target seen by the paper's one line with a fixed material: clearly worse
    fixed = _space(head_mesh, [up], None)
    assert floor(fixed, target).error > 10 * max(res.error, 1e-3)


def test_material_on_a_small_mesh_with_steep_columns(head_mesh, mouth):
    """Catches: the sorted-prefix search of evolution.material giving negative counts (a crash) for
    columns excluded with a = −1 when the mesh is small (d_max + 2R < 1, e.g. a face in metres)."""
    from runtime.mesh import Mesh

    small = Mesh((head_mesh.vertices * 0.1).astype(np.float32), head_mesh.faces, name="small head")
    d = line_distances(small, mouth, "heat")
    params = MaterialParams(elasticity=0.1, mu=2.0, inner=1.0)
    mat = Material(small, mouth, d, params)
    R = params.elasticity * small.d_max
    assert small.d_max + 2 * R < 1.0
    c = np.zeros((mouth.n, 1, 3))
    c[:, 0, 1] = 0.1 * R  # small ends: a_i = 0.1·R
    c[5, 0, 1] = 0.99 * R  # one steep column (a_i near R) that is not the first
    off = mat.end_offsets(c)
    # independent float64: λ_i = 1 inside a_i, eq. (8) outside
    c1 = c[:, -1, :]
    r = d.space[:, mat.support].T.astype(np.float64)
    s = d.surface[:, mat.support].T.astype(np.float64)
    with np.errstate(divide="ignore"):
        sig = s**-2.0
    z = s <= 0
    sig[z.any(1)] = z[z.any(1)]
    w = sig / sig.sum(1, keepdims=True)
    a = np.minimum(params.inner * np.linalg.norm(c1, axis=1), R * (1 - 1e-6))
    lam = np.where(r <= a, 1.0, np.clip(1 - (r - a) / (R - a), 0, 1) ** 2)
    np.testing.assert_allclose(off, (w * lam) @ c1, atol=1e-6 * small.d_max)


def test_rig_genes_table_is_used_and_checked(head_mesh, mouth_anchors, tmp_path):
    """Catches: a rig's [genes] table ignored by space_from_rig, or a bad table passing `rig check`."""
    from evolution.space import space_from_rig
    from evolution.synthetic import write_rig
    from runtime.rig import load_rig
    from runtime.rigcheck import check_rig

    rig_dir = write_rig(tmp_path / "r", head_mesh, {"mouth": (mouth_anchors, False)}, symmetry=SYM)
    toml = rig_dir / "rig.toml"
    base = toml.read_text()
    toml.write_text(base + "\n[genes]\nelasticity = [0.1, 0.4]\nsides = false\n")
    rig = load_rig(rig_dir)
    space = space_from_rig(rig, "mouth")
    assert space.bounds.elasticity == (0.1, 0.4) and not space.bounds.sides and space.rest().genes is not None
    assert space_from_rig(rig, "mouth", genes=False).rest().genes is None
    assert check_rig(rig_dir)[0] == []
    toml.write_text(base + "\n[genes]\nelasticity = [0.4, 0.1]\n")
    problems, _ = check_rig(rig_dir)
    assert any("elasticity" in p for p in problems)


def test_step_gene_moves_one_gene_one_cell(head_mesh, lips):
    """Catches: a slider step that moves other genes or the paths, skips grid cells, leaves the
    bounds, or accepts a gene the space holds fixed."""
    up, lo, _ = lips
    space = _space(head_mesh, [up, lo], GENES)
    eg = list(GENES.e_grid())
    g = space.rest().with_genes(Genes(eg[3], eg[5], 2.0, 0.5))
    up1, p = space.step_gene(g, "elasticity", +1)
    assert up1.genes == Genes(eg[4], eg[5], 2.0, 0.5) and up1.paths == g.paths and p["step"] == 1
    dn, _ = space.step_gene(g, "elasticity_below", -1)
    assert dn.genes == Genes(eg[3], eg[4], 2.0, 0.5)
    mu, _ = space.step_gene(g, "mu", +1)
    assert mu.genes.mu == 2.5
    inner, _ = space.step_gene(g, "inner", -1)
    assert inner.genes.inner == pytest.approx(0.4)
    top = space.rest().with_genes(Genes(eg[-1], eg[0], 4.0, 1.0))
    assert space.step_gene(top, "elasticity", +1)[0].genes.elasticity == eg[-1]
    assert space.step_gene(top, "inner", +1)[0].genes.inner == 1.0
    fixed = _space(head_mesh, [up, lo], GeneBounds((0.3, 0.3), (1.0, 4.0), (0.5, 0.5), sides=False))
    assert fixed.free_genes() == ("mu",)
    with pytest.raises(EvolutionError, match="not a free gene"):
        fixed.step_gene(fixed.rest(), "elasticity", 1)


def test_the_harness_never_returns_worse_than_rest(head_mesh, lips, monkeypatch):
    """Catches: `evolve --auto` handing back a motion that measures worse than no motion, because
    the user kept what looked (or was) better than rest by its own judgement."""
    from evolution.perceptual import PerceptualResult
    from evolution import search

    up, lo, _ = lips
    space = _space(head_mesh, [up, lo], None)
    rng = np.random.default_rng(0)
    bad, _ = space.random(rng, "lift")
    target = -space.dense(bad)  # the opposite motion: `bad` measures error_rel 2

    class Stubborn:  # a user that keeps `bad` whatever it sees
        def __init__(self, *a, **k):
            pass

        def run(self, budget):
            return PerceptualResult(1, 1, bad, [1], {1: bad}, [], {"random": 1}, 0)

    monkeypatch.setattr(search, "OracleUser", Stubborn)
    run = search.run_search(space, target, "oracle", 1, 0)
    assert run.errors.error_rel == 1.0 and run.result.best is None and run.user_choice == 1
    assert run.result.genome == space.rest() and run.errors.errors == [1.0]


def test_the_oracle_stops_at_its_goal_and_beats_rest(head_mesh, lips):
    """Catches: --goal ignored over several lines (the run always spends its budget), or an oracle
    that does not improve on rest for a target its own space holds."""
    from evolution.search import run_search

    up, lo, _ = lips
    space = _space(head_mesh, [up, lo], None)
    target = space.dense(space.random(np.random.default_rng(8), "lift")[0])
    run = run_search(space, target, "oracle", 200, 0, goal=0.3)
    assert run.errors.error_rel <= 0.3 and run.result.individuals < 200
    assert run.errors.errors[-1] == run.errors.error_rel and len(run.errors.errors) == run.result.individuals
