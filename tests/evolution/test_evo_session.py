"""The session store: every action committed at once, undo, exact reopening, kill-safety, export."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from evolution.errors import EvolutionError
from evolution.operators import mate, random_genome
from evolution.session import SESSION_FILE, NewIndividual, Session

ROOT = Path(__file__).resolve().parents[2]


def _new(frame, rng, n=1):
    out = []
    for _ in range(n):
        g, p = random_genome(frame, rng)
        out.append(NewIndividual(g, "random", p))
    return out


def test_actions_state_and_exact_reopen(tmp_path, mouth_frame, rng):
    with Session(tmp_path, meta={"line": "mouth"}) as s:
        ids = s.add(_new(mouth_frame, rng, 4))
        assert s.descendants == ids and s.population == []
        s.adopt(ids[:2])
        child, params = mate([s.individual(ids[0]).genome, s.individual(ids[1]).genome], mouth_frame, rng)
        (cid,) = s.add([NewIndividual(child, "mate", params, (ids[0], ids[1]))])
        s.rate(cid, 0.8)
        s.save("smile_l", cid)
        state = (s.population, s.descendants, s.ratings(), s.saved(), s.count(), s.history())
    with Session(tmp_path, meta={"line": "mouth"}) as s:
        assert (s.population, s.descendants, s.ratings(), s.saved(), s.count(), s.history()) == state
        ind = s.individual(cid)
        assert ind.genome == child and ind.parents == (ids[0], ids[1]) and ind.operator == "mate"
        assert ind.params["weights"] == params["weights"]
        assert s.meta()["line"] == "mouth"
    with pytest.raises(EvolutionError, match="made with line = 'mouth'"):
        Session(tmp_path, meta={"line": "brow"})


def test_undo_steps_back_through_actions(tmp_path, mouth_frame, rng):
    with Session(tmp_path) as s:
        first = s.add(_new(mouth_frame, rng, 2))
        s.adopt(first)
        s.save("a", first[0])
        second = s.add(_new(mouth_frame, rng, 2))
        assert s.undo()  # the second operation: its descendants go, the individuals stay stored
        assert s.descendants == first and s.population == first and s.count() == 4
        assert s.undo() and s.saved() == {}  # the save
        assert s.undo() and s.population == []  # the adopt
        assert s.undo() and s.undo() is False
        assert s.individual(second[0]).id == second[0]
    with pytest.raises(EvolutionError, match="no individual 99"):
        with Session(tmp_path) as s:
            s.adopt([99])


def test_wal_mode_and_names(tmp_path, mouth_frame, rng):
    with Session(tmp_path) as s:
        (i,) = s.add(_new(mouth_frame, rng))
        with pytest.raises(EvolutionError, match="motion name"):
            s.save("bad name", i)
    db = sqlite3.connect(tmp_path / SESSION_FILE)
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


CHILD = textwrap.dedent(
    """
    import sys, numpy as np
    sys.path.insert(0, {root!r})
    from evolution.genome import Genome, MainPath
    from evolution.session import NewIndividual, Session
    s = Session(sys.argv[1])
    rng = np.random.default_rng(0)
    while True:
        g = Genome("mouth", tuple(MainPath("translation", rng.normal(size=3)) for _ in range(3)))
        ids = s.add([NewIndividual(g, "random", {{"n": 1}})])
        s.set_population(ids)
        print(ids[0], flush=True)
    """
)


def test_a_killed_process_loses_nothing_committed(tmp_path):
    script = tmp_path / "child.py"
    script.write_text(CHILD.format(root=str(ROOT)))
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path / "s")], stdout=subprocess.PIPE, text=True)
    seen = []
    try:
        for line in proc.stdout:
            seen.append(int(line))
            if len(seen) >= 40:
                break
    finally:
        proc.kill()  # SIGKILL in the middle of its next transaction
        proc.wait()
    assert len(seen) == 40
    with Session(tmp_path / "s") as s:
        assert s._db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        for ident in seen:  # every id it reported was committed before it was printed
            assert s.individual(ident).genome.paths
        assert s.count() >= len(seen)
        # the population is that of the last committed action, and names a stored individual
        assert s.population and s.individual(s.population[0])
        assert s.population[0] >= seen[-1] - 1


def test_export_saved_motions_to_a_library(tmp_path, mouth_material, mouth_frame, rng):
    from runtime import library

    with Session(tmp_path / "s") as s:
        ids = s.add(_new(mouth_frame, rng, 2))
        s.save("smile", ids[0])
        s.save("frown", ids[1])
        out = s.export(tmp_path / "motions.glb", mouth_material)
    lib = library.read_library(out)
    assert sorted(lib.names) == ["frown", "smile"]
    want = mouth_material.motion(s_genome := Session(tmp_path / "s").individual(ids[0]).genome)
    got = lib["smile"]
    assert np.array_equal(got.indices, want.indices)
    assert np.allclose(got.offsets, want.offsets, atol=1e-6)
    del s_genome
