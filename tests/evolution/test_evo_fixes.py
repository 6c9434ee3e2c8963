"""Issue 12, point 5: the session and operator fixes found in review, one test (or more) per fix.

Each test names the bug it catches; each failed on the code before its fix (the report of
issue 12 lists how).
"""

from __future__ import annotations

import json
import os
import re
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from evolution.errors import EvolutionError
from evolution.genome import Genome, MainPath
from evolution.operators import SHAPES, LineFrame, mutate, random_genome
from evolution.session import SESSION_FILE, NewIndividual, Session
from evolution.synthetic import mirror_map, nearest_vertex, write_obj, write_rig
from evolution.user import SimulatedUser
from runtime.cli import main

SYMMETRY = {"axis": "x", "center": 0.0}


def _new(frame, rng, n=1):
    return [NewIndividual(g, "random", p) for g, p in (random_genome(frame, rng) for _ in range(n))]


# ---------------------------------------------------------------------------------------------
# 1. a damaged session file: one clear error, the file left untouched, never appended to


def _damaged_session(tmp_path, frame, rng) -> Path:
    with Session(tmp_path / "s") as s:
        ids = s.add(_new(frame, rng, 300))  # several pages of individuals
        s.set_population(ids[:4])
        s._db.execute("PRAGMA wal_checkpoint(TRUNCATE)")  # everything in the main file
    path = tmp_path / "s" / SESSION_FILE
    for extra in ("-wal", "-shm"):
        Path(str(path) + extra).unlink(missing_ok=True)
    data = bytearray(path.read_bytes())
    assert len(data) >= 8 * 4096
    page = 4096 * (len(data) // 4096 // 2)  # a page in the middle of the file (individuals' rows)
    data[page + 100 : page + 900] = bytes(range(256)) * 3 + bytes(32)
    path.write_bytes(bytes(data))
    return path


def test_a_damaged_session_file_is_one_clear_error_and_left_untouched(tmp_path, mouth_frame, rng):
    # before: it opened; count() said 300 or raised a bare sqlite3.DatabaseError, and the next
    # add() wrote into the damaged file
    path = _damaged_session(tmp_path, mouth_frame, rng)
    before = path.read_bytes()
    with pytest.raises(EvolutionError) as info:
        Session(tmp_path / "s", meta={"line": "mouth"})
    message = str(info.value)
    assert str(path) in message and "damaged" in message and "untouched" in message
    assert "--session" in message and len(message.splitlines()) == 1
    assert path.read_bytes() == before  # not a byte written


def test_database_errors_after_opening_are_evolution_errors(tmp_path, mouth_frame, rng):
    # before: a read that met damage (or a locked file) raised sqlite3.DatabaseError itself
    with Session(tmp_path / "s") as s:
        ids = s.add(_new(mouth_frame, rng, 2))

        class Broken:
            def execute(self, *a, **k):
                raise sqlite3.DatabaseError("database disk image is malformed")

            def close(self):
                pass

        s._db = Broken()
        for call in (lambda: s.individual(ids[0]), lambda: s.count(), lambda: s.population, lambda: s.saved()):
            with pytest.raises(EvolutionError, match=re.escape(str(s.path)) + ".*malformed"):
                call()


def test_an_intact_session_still_opens(tmp_path, mouth_frame, rng):
    with Session(tmp_path / "s") as s:
        ids = s.add(_new(mouth_frame, rng, 3))
    with Session(tmp_path / "s") as s:
        assert s.count() == 3 and s.descendants == ids


# ---------------------------------------------------------------------------------------------
# 2. the session records distances, seed, target and budget; one rig however it is spelt;
#    rerunning resumes instead of duplicating


@pytest.fixture
def rig_dir(tmp_path, head_mesh, mouth_anchors):
    return write_rig(tmp_path / "rig", head_mesh, {"mouth": (mouth_anchors, False)}, symmetry=SYMMETRY)


def _target(mouth_material, tmp_path, seed=100, shape="lift"):
    frame = LineFrame.of(mouth_material.mesh, mouth_material.line, 4, SYMMETRY)
    hidden, _ = random_genome(frame, np.random.default_rng(seed), shape)
    path = tmp_path / f"target{seed}.obj"
    write_obj(path, mouth_material.mesh.vertices + mouth_material.dense(hidden))
    return path


def _evolve(capsys, rig, target, session, *extra):
    argv = ["evolve", str(rig), "--auto", "--line", "mouth", "--target", str(target), "--session", str(session),
            "--json", "--goal", "0", *extra]
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_the_session_records_distances_seed_target_budget_and_the_resolved_rig(rig_dir, mouth_material, tmp_path,
                                                                               capsys, monkeypatch):
    # before: meta held the rig as typed and no distances; nothing recorded seed, target or budget
    target = _target(mouth_material, tmp_path)
    _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "12", "--seed", "3")
    with Session(tmp_path / "s") as s:
        meta, runs = s.meta(), s.runs()
    assert meta["rig"] == str(rig_dir.resolve()) and meta["distances"] == "heat"
    assert len(runs) == 1 and runs[0]["key"]["seed"] == 3 and runs[0]["params"]["budget"] == 12
    positions = np.loadtxt([ln[2:] for ln in target.read_text().splitlines() if ln.startswith("v ")])
    import hashlib

    want = hashlib.sha256(np.ascontiguousarray(positions - mouth_material.mesh.vertices.astype(np.float64),
                                               "<f8").tobytes()).hexdigest()[:16]
    assert runs[0]["key"]["target"] == want and runs[0]["params"]["target_path"] == str(target.resolve())
    assert len(runs[0]["individuals"]) == 12
    # the same rig spelt relative to the working directory is the same rig (before: "made with rig = ...")
    monkeypatch.chdir(rig_dir.parent)
    out = _evolve(capsys, Path("rig"), target, tmp_path / "s", "--budget", "12", "--seed", "3")
    assert out["resumed"] == 12


def test_rerunning_resumes_instead_of_duplicating(rig_dir, mouth_material, tmp_path, capsys):
    # before: every rerun added another copy of the run's individuals to the session
    target = _target(mouth_material, tmp_path)
    first = _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "15")
    with Session(tmp_path / "s") as s:
        count, history = s.count(), s.history()
    assert count == 15
    again = _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "15")
    assert again["resumed"] == 15 and (again["error_rel"], again["best"]) == (first["error_rel"], first["best"])
    with Session(tmp_path / "s") as s:
        assert s.count() == count and s.history() == history  # nothing written at all
    # a larger budget continues the stored run: the same as one run with that budget from scratch
    more = _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "25")
    fresh = _evolve(capsys, rig_dir, target, tmp_path / "fresh", "--budget", "25")
    assert more["resumed"] == 15 and (more["individuals"], more["error_rel"]) == (25, fresh["error_rel"])
    with Session(tmp_path / "s") as s, Session(tmp_path / "fresh") as f:
        assert s.count() == 25
        assert [s.individual(i).genome for i in range(1, 26)] == [f.individual(i).genome for i in range(1, 26)]
        assert [s.individual(i).parents for i in range(1, 26)] == [f.individual(i).parents for i in range(1, 26)]
        assert s.population == f.population
    # a smaller budget reports the run as it stood then, writing nothing
    less = _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "15")
    assert (less["error_rel"], less["best"], less["resumed"]) == (first["error_rel"], first["best"], 15)
    # another seed is another run, stored beside the first
    other = _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "10", "--seed", "1")
    assert other["resumed"] == 0
    with Session(tmp_path / "s") as s:
        assert s.count() == 35 and len(s.runs()) == 2


def test_a_stored_run_that_this_code_cannot_make_again_is_an_error(rig_dir, mouth_material, tmp_path, capsys):
    target = _target(mouth_material, tmp_path)
    _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "8")
    with Session(tmp_path / "s") as s:  # tamper with one stored genome: the replay no longer matches
        g = Genome("mouth", tuple(MainPath("translation", (0.01 * j, 0.0, 0.0)) for j in range(3)), 4)
        s._db.execute("UPDATE individuals SET genome = ? WHERE id = 3", (g.dumps(),))
    assert main(["evolve", str(rig_dir), "--auto", "--line", "mouth", "--target", str(target), "--session",
                 str(tmp_path / "s"), "--budget", "8", "--goal", "0"]) == 2
    err = capsys.readouterr().err
    assert "#3" in err and "another --session" in err and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------------------------------------
# 6. --export without --save fails before the run, not after it


def test_export_without_save_fails_before_the_run(rig_dir, mouth_material, tmp_path, capsys, monkeypatch):
    # before: the whole run was made (and stored), then exit 2 "no saved motions to export"
    target = _target(mouth_material, tmp_path)
    import evolution.user as user_module

    monkeypatch.setattr(user_module.SimulatedUser, "run", lambda *a, **k: pytest.fail("the run started"))
    argv = ["evolve", str(rig_dir), "--auto", "--line", "mouth", "--target", str(target), "--budget", "20",
            "--session", str(tmp_path / "s"), "--export", str(tmp_path / "out.glb")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--save" in err and "no saved motions" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out.glb").exists()
    with Session(tmp_path / "s") as s:
        assert s.count() == 0


# ---------------------------------------------------------------------------------------------
# 5. --auto never returns a result worse than the rest pose


def test_the_user_never_returns_worse_than_rest(mouth_material, mouth_frame):
    # before: error_rel 1.32 at budget 10 (this target and seed), worse than no motion at all
    hidden, _ = random_genome(mouth_frame, np.random.default_rng(100), None)
    target = mouth_material.dense(hidden)
    r = SimulatedUser(mouth_material, mouth_frame, target, np.random.default_rng(3)).run(10)
    assert r.individuals == 10 and r.error_rel == 1.0 and r.rest and r.best is None and not r.reached
    assert all(not any(p.T) and p.kind == "translation" for p in r.genome.paths)  # the zero genome
    assert max(r.errors) <= 1.0 and r.errors[-1] == r.error_rel
    assert r.to_json()["rest"] is True and r.to_json()["best"] is None
    # the zero genome's motion is the rest pose: its error against the target is exactly 1
    assert np.linalg.norm(mouth_material.dense(r.genome) - target) / np.linalg.norm(target) == pytest.approx(1.0)
    # with a larger budget it finds better than rest, and says so
    r = SimulatedUser(mouth_material, mouth_frame, target, np.random.default_rng(3)).run(60)
    assert not r.rest and r.best is not None and r.error_rel < 1.0


def test_a_rest_result_through_the_cli_saves_nothing(rig_dir, mouth_material, tmp_path, capsys):
    frame = LineFrame.of(mouth_material.mesh, mouth_material.line, 4, SYMMETRY)
    hidden, _ = random_genome(frame, np.random.default_rng(100), None)
    target = tmp_path / "t.obj"
    write_obj(target, mouth_material.mesh.vertices + mouth_material.dense(hidden))
    out = _evolve(capsys, rig_dir, target, tmp_path / "s", "--budget", "10", "--seed", "3", "--save", "smile")
    assert out["rest"] is True and out["error_rel"] == 1.0 and out["best"] is None and out["saved"] is None
    with Session(tmp_path / "s") as s:
        assert s.saved() == {} and s.count() == 10
