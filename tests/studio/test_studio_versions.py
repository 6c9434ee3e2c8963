"""Lines and materials are versioned: a redefined line or a changed [material] never changes, or refuses,
what a session already holds; sessions recorded before versions open and keep their motions."""

from __future__ import annotations

import numpy as np
import pytest

from evolution.distances import line_distances
from evolution.genome import Genome
from evolution.lines import trace_line
from evolution.material import Material, MaterialParams
from evolution.operators import LineFrame, random_genome
from evolution.session import Session
from evolution.studio.model import Studio, session_meta
from evolution.studio.rigedit import save_line
from evolution.synthetic import nearest_vertex
from runtime.cli import main
from runtime.library import read_library
from runtime.rig import load_rig
from tests.evolution.test_evo_session import write_schema_1

OTHER_MOUTH = [(-0.45, -0.28, 0.62), (0.0, -0.3, 0.86), (0.45, -0.28, 0.62)]


def _open(rig_dir, session_dir, **kw):
    rig = load_rig(rig_dir)
    session = Session(session_dir, meta=session_meta(rig))
    return rig, session, Studio(rig, session, seed=5, **kw)


def _paper(mesh, line, params, genome) -> np.ndarray:
    """The paper's material on one line (the evolution core, not the studio): the motion's samples."""
    g = Genome(line.name, genome.paths, genome.samples)
    return Material(mesh, line, line_distances(mesh, line), params).motion(g).offsets


def test_redefining_a_line_keeps_old_individuals_and_their_export_byte_for_byte(head_rig, head_mesh, tmp_path):
    """Bug caught: a line saved again under its name silently changing the kept motion (the session bound
    to the name, not the definition), or the studio failing right after the save ("not on this line's
    support")."""
    rig, session, studio = _open(head_rig, tmp_path / "s")
    ids = studio.random()
    studio.keep("smile", ids[2])
    before = studio.export(tmp_path / "before.glb").read_bytes()
    old_line = studio.work(ids[2]).lines[0]
    anchors = [nearest_vertex(head_mesh, p) for p in OTHER_MOUTH]
    save_line(rig, "mouth", anchors, False)  # the same name, another trace, the same number of main points
    studio.refresh()
    assert studio.grid() == ids  # the old generation still shows …
    for m in studio.motions(studio.grid()):  # … and draws (its own support, not the new line's)
        studio.shapes_of(m).vertices([m], [0.5])
    new = studio.random()
    assert studio.spaces.line(studio.individual(new[0]).lines[0]).vertices.tolist() != old_line.vertices.tolist()
    assert studio.export(tmp_path / "after.glb").read_bytes() == before
    session.close()
    rig, session, again = _open(head_rig, tmp_path / "s")  # reopened on the redefined rig
    assert again.export(tmp_path / "reopened.glb").read_bytes() == before
    np.testing.assert_array_equal(read_library(tmp_path / "reopened.glb")["smile"].offsets,
                                  _paper(head_mesh, old_line, MaterialParams.of(rig.material),
                                         again.individual(ids[2]).genome))
    session.close()


def test_a_line_redefined_with_other_main_points_still_opens_and_evolves(head_rig, head_lines, tmp_path):
    """Bug caught: the session refusing to open (or crashing) once its line has 4 main points instead of 3;
    an old individual mutated onto the new line (a genome that does not fit it)."""
    rig, session, studio = _open(head_rig, tmp_path / "s")
    ids = studio.random()
    studio.keep("smile", ids[0])
    save_line(rig, "mouth", head_lines["ring"][0], True)  # the mouth is a closed line now: 4 main points
    session.close()
    rig, session, studio = _open(head_rig, tmp_path / "s")
    assert studio.problems == [] and studio.grid() == ids
    studio.select(ids[1])
    kids = studio.mutate()
    assert all(len(studio.individual(k).genome.paths) == 3 for k in kids)  # the old version's 3 points
    assert {studio.individual(k).lines for k in kids} == {studio.individual(ids[1]).lines}
    fresh = studio.random()
    assert len(studio.individual(fresh[0]).genome.paths) == 4  # new motions: the line as it is now
    lib = read_library(studio.export(tmp_path / "lib.glb"))
    assert lib.names == ["smile"]
    session.close()


def test_changing_the_rigs_material_never_refuses_the_session(head_rig, tmp_path):
    """Bug caught: an old session refused with "the session was made with material = ..." after the rig's
    [material] changed, or old individuals recomputed with the new material."""
    rig, session, studio = _open(head_rig, tmp_path / "s")
    ids = studio.random()
    studio.keep("smile", ids[4])
    before = studio.export(tmp_path / "a.glb").read_bytes()
    session.close()
    toml = head_rig / "rig.toml"
    toml.write_text(toml.read_text().replace("[material]", "[material]\nelasticity = 0.2\nmu = 3.0"))
    rig, session, studio = _open(head_rig, tmp_path / "s")
    assert studio.export(tmp_path / "b.glb").read_bytes() == before
    new = studio.random()
    d = session.material_definition(studio.individual(new[0]).material)
    assert d["material"]["elasticity"] == 0.2 and d["material"]["mu"] == 3.0
    session.close()


def test_a_studio_session_from_before_versions_opens_with_its_recorded_material(head_rig, head_mesh, head_lines,
                                                                                   tmp_path):
    """Bug caught: a schema-1 studio session that no longer opens, that takes the rig's changed material for
    its old individuals, or that crashes on individuals whose line no longer fits them."""
    rig = load_rig(head_rig)
    params = MaterialParams(elasticity=0.25, mu=2.0, inner=0.5, samples=4)  # what the session was bound to
    mouth = trace_line(head_mesh, "mouth", head_lines["mouth"][0])
    ring = trace_line(head_mesh, "ring", head_lines["ring"][0], True)
    rng = np.random.default_rng(7)
    genomes = [random_genome(LineFrame.of(head_mesh, mouth, 4), rng)[0] for _ in range(2)] + \
        [random_genome(LineFrame.of(head_mesh, ring, 4), rng)[0]]
    write_schema_1(tmp_path / "old", genomes, {"mesh": head_mesh.signature, "material": params.to_json()},
                   {"smile": 1})
    save_line(rig, "ring", head_lines["mouth"][0], False)  # the ring is an open line of 3 points now
    rig, session, studio = _open(head_rig, tmp_path / "old")
    assert len(studio.problems) == 1 and "ring" in studio.problems[0] and "cannot be shown" in studio.problems[0]
    assert studio.grid() == [1, 2] and session.unversioned() == [3]
    lib = read_library(studio.export(tmp_path / "old.glb"))
    np.testing.assert_array_equal(lib["smile"].offsets, _paper(head_mesh, mouth, params, genomes[0]))
    session.close()


def test_export_without_a_window_writes_what_the_studio_writes(head_rig, tmp_path, capsys):
    """Bug caught: `mimesys evolve RIG --session DIR --export OUT.glb` opening a window (or needing a display),
    or writing other bytes than the studio's Export."""
    rig, session, studio = _open(head_rig, tmp_path / "s")
    studio.keep("smile", studio.random()[1])
    studio_bytes = studio.export(tmp_path / "studio.glb").read_bytes()
    session.close()
    import os

    env = os.environ.pop("DISPLAY", None)
    try:
        assert main(["evolve", str(head_rig), "--session", str(tmp_path / "s"), "--export",
                     str(tmp_path / "cli.glb")]) == 0
        assert "exported 1 motion(s)" in capsys.readouterr().out
        assert main(["evolve", str(head_rig), "--session", str(tmp_path / "none"), "--export",
                     str(tmp_path / "x.glb")]) == 2
        assert "no session there" in capsys.readouterr().err
    finally:
        if env is not None:
            os.environ["DISPLAY"] = env
    assert (tmp_path / "cli.glb").read_bytes() == studio_bytes


@pytest.mark.parametrize("genes", [False, True])
def test_session_export_of_the_core_matches_the_studio(head_rig, tmp_path, genes):
    """Bug caught: the studio's motions drifting from the evolution core's (MotionSpace.motion) for the
    same genome, with and without material genes."""
    rig, session, studio = _open(head_rig, tmp_path / "s")
    studio.set_genes(genes)
    ids = studio.random()
    space = studio.work(ids[0]).space
    for m, i in zip(studio.motions(ids), ids):
        core = space.motion(studio.individual(i).genome)
        np.testing.assert_array_equal(m.offsets, core.offsets)
        np.testing.assert_array_equal(m.indices, core.indices)
        assert (studio.individual(i).genome.genes is not None) == genes
    session.close()
