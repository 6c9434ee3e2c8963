"""The studio has the whole genome of `--auto`: several lines per motion, material genes the operators vary
and the sliders set, the two-sided fall-off. Checked against the evolution core (evolution.space)."""

from __future__ import annotations

import numpy as np
import pytest

from evolution.session import Session
from evolution.space import space_from_rig
from evolution.studio.model import Studio, StudioError, session_meta
from evolution.studio.rigedit import save_line
from evolution.synthetic import nearest_vertex
from runtime.rig import load_rig

GENES = '\n[genes]\nelasticity = [0.1, 0.5]\nmu = [1.0, 4.0]\ninner = [0.0, 1.0]\n'


@pytest.fixture
def studio(head_rig, tmp_path):
    (head_rig / "rig.toml").write_text((head_rig / "rig.toml").read_text() + GENES)
    rig = load_rig(head_rig)
    session = Session(tmp_path / "s", meta=session_meta(rig))
    yield Studio(rig, session, seed=11)
    session.close()


def test_a_motion_over_two_lines_is_the_cores_motion_over_their_union(studio):
    """Bug caught: a second line ignored (the motion of the first line only), slots of the lines' shared
    main points doubled, or the studio's union differing from `--auto`'s (MotionSpace over both lines)."""
    studio.set_lines(["mouth", "ring"])
    ids = studio.random()
    core = space_from_rig(studio.rig, ["mouth", "ring"], genes=False)
    assert studio.line == "mouth+ring" and studio.grid() == ids
    g = studio.individual(ids[0]).genome
    assert g.lines == ("mouth", "ring") and len(g.paths) == core.k == 7
    for i, m in zip(ids, studio.motions(ids)):
        np.testing.assert_array_equal(m.offsets, core.motion(studio.individual(i).genome).offsets)
        np.testing.assert_array_equal(m.indices, core.support)
    studio.toggle_line("ring")
    assert studio.lines == ("mouth",) and studio.grid() == []  # the one-line motions are another grid


def test_material_genes_evolve_and_the_sliders_set_them_on_the_grid(studio):
    """Bug caught: genes never varied by mutate, a slider value off the space's grid (a kernel per value),
    the one-sided fall-off (e below ignored), or a slider that rewrites the individual in place."""
    studio.set_genes(True)
    ids = studio.random()
    core = space_from_rig(studio.rig, ["mouth"], genes=True)
    g0 = studio.individual(ids[0]).genome.genes
    assert g0 is not None and g0 == core.bounds.snap(g0)
    studio.select(ids[0])
    studio.qualities[:] = [0.0] * 3
    kids = studio.mutate()
    assert any(studio.individual(k).genome.genes != g0 for k in kids)  # q = 0: the genes step too
    target = kids[1]
    e_grid = list(core.bounds.e_grid())
    below = e_grid[-1]
    new = studio.set_material(target, elasticity_below=below, mu=3.3)
    genes = studio.individual(new).genome.genes
    assert genes.elasticity_below == below and genes.mu in list(core.bounds.mu_grid()) and genes.mu == 3.5
    assert genes.elasticity == studio.individual(target).genome.genes.elasticity
    assert studio.grid()[1] == new and studio.individual(new).parents == (target,)
    assert studio.individual(new).operator == "genes"
    m = studio.motions([new])[0]
    np.testing.assert_array_equal(m.offsets, core.motion(studio.individual(new).genome).offsets)
    # two radii: a wider e below the lines (the core's sides, n × t) reaches vertices the narrow one does not
    narrow = studio.set_material(new, elasticity=e_grid[0], elasticity_below=e_grid[0])
    wide = studio.set_material(narrow, elasticity_below=e_grid[4])
    a, b = (studio.motions([i])[0].dense(studio.mesh.n_vertices) for i in (narrow, wide))
    reached = lambda d: np.linalg.norm(d, axis=1) > 1e-5  # noqa: E731
    assert (reached(b) & ~reached(a)).sum() > 50 and not (reached(a) & ~reached(b)).any()
    np.testing.assert_array_equal(studio.motions([wide])[0].offsets,
                                  core.motion(studio.individual(wide).genome).offsets)
    with pytest.raises(StudioError, match="already there"):
        studio.set_material(new, mu=3.5)


def test_a_motion_without_genes_refuses_the_sliders_and_parents_of_two_versions_do_not_mate(studio, head_mesh):
    """Bug caught: material sliders silently changing the fixed material; parents made on two versions of a
    line mated into a genome that fits neither."""
    ids = studio.random()
    with pytest.raises(StudioError, match="no material genes"):
        studio.set_material(ids[0], mu=3.0)
    save_line(studio.rig, "mouth", [nearest_vertex(head_mesh, p) for p in [(-0.45, -0.28, 0.62), (0.0, -0.3, 0.86),
                                                                         (0.45, -0.28, 0.62)]], False)
    studio.refresh()
    studio.pin(ids[0])
    new = studio.random()
    studio.select(ids[0])
    studio.select(new[0], add=True)
    with pytest.raises(StudioError, match="different versions"):
        studio.mate()
