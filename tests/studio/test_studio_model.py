"""The studio's operations over a real session and the evolution core (no window, no GL)."""

from __future__ import annotations

import numpy as np
import pytest

from evolution.distances import line_distances
from evolution.genome import Genome
from evolution.lines import line_from_rig
from evolution.material import Material, MaterialParams
from evolution.session import Session
from evolution.studio.model import Studio, StudioError, session_meta
from runtime.library import read_library, read_library_file
from runtime.rig import load_rig


@pytest.fixture
def studio(head_rig, tmp_path):
    rig = load_rig(head_rig)
    session = Session(tmp_path / "session", meta=session_meta(rig, MaterialParams.of(rig.material)))
    yield Studio(rig, session, seed=3)
    session.close()


def _end(studio, genome, vertex) -> np.ndarray:
    """p(1) of one vertex under the material function: the evolution core, not the studio."""
    rig = studio.rig
    line = line_from_rig(rig, genome.line)
    mat = Material(rig.mesh, line, line_distances(rig.mesh, line), MaterialParams.of(rig.material))
    return mat.dense(Genome(genome.line, genome.paths, genome.samples))[vertex]


def test_random_fills_the_grid_from_the_enabled_priors_only(studio):
    """Bug caught: disabled shape priors still drawn (the toggles did nothing)."""
    for name in studio.priors:
        studio.priors[name] = name == "lift"
    ids = studio.random()
    assert len(ids) == 9 and studio.grid() == ids and studio.focus == ids[0]
    for i in ids:
        ind = studio.individual(i)
        assert ind.operator == "random" and ind.params["shape"] == "lift" and ind.parents == ()
        assert len({p.T for p in ind.genome.paths}) == 1  # a lift moves every main point alike
    kinds = [k for _, k, _ in studio.session.history()]
    assert kinds == ["random"]


def test_mutate_keeps_locked_points_exactly_and_records_the_parent(studio):
    """Bug caught: a lock that only lowered the step (the locked end still drifted)."""
    parent = studio.random()[4]
    studio.select(parent)
    studio.locks[0] = True
    studio.qualities[2] = 0.0
    kids = studio.mutate()
    pg = studio.individual(parent).genome
    for i in kids:
        ind = studio.individual(i)
        assert ind.parents == (parent,) and ind.operator == "mutate"
        assert ind.genome.paths[0] == pg.paths[0]
        assert ind.genome.paths[2] != pg.paths[2]
        assert ind.params["qualities"][0] == 1.0
    studio.locks[:] = [True] * len(studio.locks)
    with pytest.raises(StudioError, match="locked"):
        studio.mutate()


def test_mate_needs_two_selected_and_records_them(studio):
    """Bug caught: mating the focused individual with itself when only one was selected."""
    ids = studio.random()
    studio.select(ids[0])
    with pytest.raises(StudioError, match="two or more"):
        studio.mate()
    studio.select(ids[5], add=True)
    kids = studio.mate()
    assert all(studio.individual(k).parents == (ids[0], ids[5]) for k in kids)
    assert studio.selection == [] and studio.focus == kids[0]


def test_pins_stay_in_the_grid_and_new_generations_fill_the_rest(studio):
    """Bug caught: a pinned individual pushed out by the next generation."""
    ids = studio.random()
    studio.pin(ids[7])
    studio.pin(ids[2])
    assert studio.grid()[:2] == [ids[7], ids[2]]
    new = studio.random()
    assert len(new) == 7 and studio.grid() == [ids[7], ids[2]] + new
    studio.unpin(ids[7])
    assert studio.grid() == [ids[2]] + new
    studio.undo()  # the unpin
    assert studio.grid()[:2] == [ids[7], ids[2]]


def test_drag_moves_a_main_points_end_exactly_and_nothing_else(studio):
    """Bug caught: the drag applied to T of the wrong point, or scaled, or moving the other main points."""
    ids = studio.random()
    target = ids[3]
    line = studio.work().lines[0]
    old = studio.individual(target).genome
    delta = np.array([0.02, -0.01, 0.015])
    new = studio.drag(target, 1, delta, pixels=(12, -7))
    g = studio.individual(new).genome
    ends_old = [_end(studio, old, v) for v in line.main_vertices]
    ends_new = [_end(studio, g, v) for v in line.main_vertices]
    np.testing.assert_allclose(ends_new[1] - ends_old[1], delta, atol=1e-5)
    np.testing.assert_allclose(ends_new[0], ends_old[0], atol=1e-6)
    np.testing.assert_allclose(ends_new[2], ends_old[2], atol=1e-6)
    assert studio.grid()[3] == new and studio.individual(new).parents == (target,)
    assert studio.individual(new).params["pixels"] == [12.0, -7.0]
    studio.undo()
    assert studio.grid() == ids


def test_undo_redo_walks_the_grid_back_and_forth(studio):
    """Bug caught: redo after two undos restoring the older of the two states."""
    a = studio.random()
    studio.select(a[0])
    b = studio.mutate()
    studio.select(b[1])
    studio.select(b[2], add=True)
    c = studio.mate()
    studio.undo()
    studio.undo()
    assert studio.grid() == a
    assert studio.redo() and studio.grid() == b
    assert studio.redo() and studio.grid() == c
    assert not studio.redo()


def test_keep_and_export_write_what_session_export_writes(studio, tmp_path):
    """Bug caught: the studio's export diverging from the core's (other offsets, names or lines)."""
    ids = studio.random()
    studio.select(ids[1])
    studio.keep("smile")
    studio.keep("grin", ids[6])
    ours = studio.export(tmp_path / "studio.glb")
    work = studio.work()
    core = studio.session.export(tmp_path / "core.glb", work.space)
    a, b = read_library(ours), read_library(core)
    assert a.names == b.names == ["grin", "smile"]
    for name in a.names:
        np.testing.assert_array_equal(a[name].offsets, b[name].offsets)
        np.testing.assert_array_equal(a[name].indices, b[name].indices)
    line = work.lines[0]
    material = Material(studio.mesh, line, line_distances(studio.mesh, line), MaterialParams.of(studio.rig.material))
    g = studio.individual(ids[1]).genome
    expected = material.motion(Genome(g.line, g.paths, g.samples)).offsets  # the paper's material, one line
    np.testing.assert_array_equal(a["smile"].offsets, expected)


def test_export_spans_lines(studio, tmp_path):
    """Bug caught: a motion of a second line exported through the first line's material."""
    a = studio.random()
    studio.keep("mouth_a", a[0])
    studio.set_line("ring")
    r = studio.random()
    studio.keep("ring_a", r[0])
    f = read_library_file(studio.export(tmp_path / "lib.glb"))
    lib = f.library
    ring = studio.work(r[0]).space
    np.testing.assert_allclose(lib["ring_a"].offsets, ring.motion(studio.individual(r[0]).genome).offsets, atol=1e-6)
    np.testing.assert_array_equal(lib["ring_a"].indices, ring.support)
    assert sorted(f.extras["lines"]) == ["mouth", "ring"]
    assert f.extras["lines"]["ring"]["vertices"] == ring.lines[0].vertices.tolist()


def test_the_grid_follows_the_line_and_a_reopened_session_resumes(studio, head_rig, tmp_path):
    """Bug caught: reopening a session showing an empty grid, or the other line's individuals."""
    a = studio.random()
    studio.set_line("ring")
    assert studio.grid() == []
    r = studio.random()
    studio.set_line("mouth")
    assert studio.grid() == []  # the descendants are the ring's now; mouth's pins would show
    studio.set_line("ring")
    assert studio.grid() == r
    studio.session.close()
    rig = load_rig(head_rig)
    with Session(tmp_path / "session", meta=session_meta(rig, MaterialParams.of(rig.material))) as again:
        resumed = Studio(rig, again, seed=3)
        assert resumed.line == "ring" and resumed.grid() == r
        assert len(a) == 9
