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


def test_the_state_is_read_again_after_every_write_of_this_or_another_connection(tmp_path, mouth_frame, rng):
    """The live action is kept between reads (the studio asks several times a frame), and read again
    whenever the file changed: this session's own actions and undo, another process's commits, and a
    change made with plain SQL by another connection. A caller changing its list changes nothing."""
    with Session(tmp_path) as s:
        assert s.population == [] and s.descendants == []
        ids = s.add(_new(mouth_frame, rng, 2))
        assert s.descendants == ids
        s.population.append(999)  # a caller's own copy
        assert s.population == []
        s.adopt(ids)
        assert s.population == ids
        other = Session(tmp_path)  # a second studio on the same session, another connection
        try:
            more = other.add(_new(mouth_frame, rng, 1))
            assert s.descendants == more and s.population == ids
            assert other.undo()
            assert s.descendants == ids and s.population == ids
        finally:
            other.close()
        db = sqlite3.connect(tmp_path / SESSION_FILE)
        db.execute("UPDATE actions SET undone = 1 WHERE id = (SELECT MAX(id) FROM actions WHERE undone = 0)")
        db.commit()
        db.close()
        assert s.population == [] and s.descendants == ids  # the adopt undone underneath: the add is live
        assert s.undo() and s.population == [] and s.descendants == []


def test_held_reads_look_for_other_writers_once_and_see_their_own_writes_at_once(tmp_path, mouth_frame, rng):
    """Catches a hold that queries the file's version at every read (what it is for: the studio reads
    the live state a dozen times a frame), one that hides this connection's own writes (an action or an
    undo inside a frame), or one that keeps another connection's commit from being seen once it ends:
    the statements sent to SQLite are counted (a trace callback)."""
    with Session(tmp_path) as s:
        looks, saves = [], []
        s._db.set_trace_callback(lambda sql: looks.append(sql) if "data_version" in sql else
                                 saves.append(sql) if "FROM saved" in sql else None)
        for _ in range(10):
            s.population, s.descendants, s.can_redo(), s.saved()
        unheld = len(looks)
        assert len(saves) == 1  # the saves read once: nothing changed between the reads
        looks.clear(), saves.clear()
        with s.held_reads():
            for _ in range(10):
                s.population, s.descendants, s.can_redo(), s.saved()
            assert saves == []
            ids = s.add(_new(mouth_frame, rng, 2))
            assert s.descendants == ids and not s.can_redo()  # its own write, within the hold
            s.adopt(ids)
            assert s.population == ids
            assert s.undo_step() and s.population == [] and s.can_redo()  # and its own undo
            assert s.redo_step() and s.population == ids and not s.can_redo()
            s.save("smile", ids[0])
            got = s.saved()
            got["frown"] = ids[1]  # a caller's own copy
            assert s.saved() == {"smile": ids[0]}
        assert unheld >= 40 and len(looks) == 1, (unheld, looks)
        other = Session(tmp_path)
        try:
            more = other.add(_new(mouth_frame, rng, 1))
        finally:
            other.close()
        with s.held_reads():  # another connection's commit: seen on the next entry
            assert s.descendants == more and s.population == ids
        assert s.descendants == more  # and without a hold
        other = Session(tmp_path)
        try:
            other.save("grin", more[0])
        finally:
            other.close()
        assert s.saved() == {"smile": ids[0], "grin": more[0]}
    # a hold on a damaged file: each read fails and says so, as without one
    (tmp_path / SESSION_FILE).write_bytes(b"not a database" * 100)
    broken = Session.__new__(Session)
    broken.__dict__.update(path=tmp_path / SESSION_FILE, _held_version=None, _live_seen=None, _redo_seen=None, _saved_seen=None,
                           _db=sqlite3.connect(tmp_path / SESSION_FILE))
    with broken.held_reads():
        with pytest.raises(EvolutionError, match="could not be read"):
            broken.population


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


# ----------------------------------------------------------------------------- schema 2: versions, renames

# The schema a session file had before versions (schema 1), as Mimesys wrote it: frozen history.
SCHEMA_1 = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE actions (id INTEGER PRIMARY KEY, kind TEXT NOT NULL, params TEXT NOT NULL,
    population TEXT NOT NULL, descendants TEXT NOT NULL, created REAL NOT NULL, undone INTEGER NOT NULL DEFAULT 0);
CREATE TABLE individuals (id INTEGER PRIMARY KEY, genome TEXT NOT NULL, parents TEXT NOT NULL, operator TEXT NOT NULL,
    params TEXT NOT NULL, created REAL NOT NULL, action INTEGER NOT NULL REFERENCES actions(id));
CREATE TABLE ratings (individual INTEGER NOT NULL REFERENCES individuals(id), rating REAL NOT NULL,
    action INTEGER NOT NULL REFERENCES actions(id));
CREATE TABLE saved (name TEXT NOT NULL, individual INTEGER NOT NULL REFERENCES individuals(id),
    action INTEGER NOT NULL REFERENCES actions(id));
CREATE TABLE runs (key TEXT PRIMARY KEY, params TEXT NOT NULL, individuals TEXT NOT NULL, result TEXT,
    created REAL NOT NULL, updated REAL NOT NULL);
"""


def write_schema_1(directory: Path, genomes, meta: dict, saved: dict[str, int] | None = None) -> Path:
    """A session directory as schema 1 left it: one random action holding `genomes`, then saves."""
    import json

    directory.mkdir(parents=True, exist_ok=True)
    db = sqlite3.connect(directory / SESSION_FILE)
    db.executescript(SCHEMA_1)
    for k, v in {"version": 1, **meta}.items():
        db.execute("INSERT INTO meta VALUES (?, ?)", (k, json.dumps(v)))
    ids = list(range(1, len(genomes) + 1))
    db.execute("INSERT INTO actions (kind, params, population, descendants, created) VALUES ('random', '{}', '[]', ?, 1.0)",
               (json.dumps(ids),))
    for g in genomes:
        db.execute("INSERT INTO individuals (genome, parents, operator, params, created, action) "
                   "VALUES (?, '[]', 'random', '{}', 1.0, 1)", (g.dumps(),))
    for n, (name, ident) in enumerate((saved or {}).items(), 2):
        db.execute("INSERT INTO actions (kind, params, population, descendants, created) VALUES ('save', '{}', '[]', ?, 2.0)",
                   (json.dumps(ids),))
        db.execute("INSERT INTO saved VALUES (?, ?, ?)", (name, ident, n))
    db.commit()
    db.close()
    return directory


def test_a_schema_1_session_is_migrated_in_place_and_loses_nothing(tmp_path, mouth_frame, rng):
    """Bug caught: a session recorded before versions that no longer opens (a missing column), or whose
    individuals, saves or history change when it is brought to schema 2."""
    genomes = [random_genome(mouth_frame, rng)[0] for _ in range(3)]
    d = write_schema_1(tmp_path / "old", genomes, {"material": {"elasticity": 0.3, "mu": 2.0, "inner": 0.5,
                                                                 "samples": 4}}, {"smile": 2})
    with Session(d) as s:
        assert s.meta()["version"] == 2
        assert [s.individual(i).genome for i in (1, 2, 3)] == genomes
        assert s.descendants == [1, 2, 3] and s.saved() == {"smile": 2}
        assert s.unversioned() == [1, 2, 3] and s.individual(1).lines is None
        line = s.line_version({"name": "mouth", "vertices": [1, 2, 3], "closed": False, "main": [1, 2, 3],
                               "anchors": [1, 3]})
        mat = s.material_version({"material": {"elasticity": 0.3}, "genes": None, "distances": "heat"})
        s.set_versions([1, 2], [line], mat)
        assert s.unversioned() == [3] and s.individual(2).lines == (line,) and s.individual(2).material == mat
        history = s.history()
    with Session(d) as s:  # a second open changes nothing more
        assert s.unversioned() == [3] and s.history() == history
    cols = {r[1] for r in sqlite3.connect(d / SESSION_FILE).execute("PRAGMA table_info(individuals)")}
    assert {"lines", "material"} <= cols


def test_versions_are_stored_once_and_every_individual_names_its_own(tmp_path, mouth_frame, rng):
    """Bug caught: a redefined line overwriting the definition old individuals were made on, or one
    definition stored twice (two versions that are the same line)."""
    a = {"name": "mouth", "vertices": [4, 5, 6], "closed": False, "main": [4, 5, 6], "anchors": [4, 6]}
    b = dict(a, vertices=[4, 7, 6], main=[4, 7, 6])
    with Session(tmp_path / "s") as s:
        va = s.line_version(a)
        assert s.line_version(dict(a, anchors=[4, 5, 6])) == va  # the same trace: the same version
        vb = s.line_version(b)
        m = s.material_version({"material": {"elasticity": 0.3}, "genes": None, "distances": "heat"})
        assert vb != va and s.line_versions("mouth") == [va, vb]
        (i,) = s.add([NewIndividual(random_genome(mouth_frame, rng)[0], "random", {}, (), (va,), m)])
        s.use_versions((vb,), m)
        (j,) = s.add(_new(mouth_frame, rng))
        assert s.individual(i).lines == (va,) and s.individual(j).lines == (vb,)
        assert s.line_definition(va) == a and s.line_definition(vb) == b
        with pytest.raises(EvolutionError, match="no line version 99"):
            s.add([NewIndividual(random_genome(mouth_frame, rng)[0], "random", {}, (), (99,), m)])
        assert s.count() == 2


def test_rename_and_delete_kept_motions_are_actions_that_undo(tmp_path, mouth_frame, rng):
    """Bug caught: a deleted motion that still exports, a rename that keeps the old name too, or either
    one that undo cannot take back."""
    with Session(tmp_path / "s") as s:
        ids = s.add(_new(mouth_frame, rng, 2))
        s.save("blink", ids[0])
        s.save("smile", ids[1])
        s.rename("blink", "blink_l")
        assert s.saved() == {"blink_l": ids[0], "smile": ids[1]}
        with pytest.raises(EvolutionError, match="already kept as 'smile'"):
            s.rename("blink_l", "smile")
        with pytest.raises(EvolutionError, match="no kept motion named 'nope'"):
            s.unsave("nope")
        s.unsave("smile")
        assert s.saved() == {"blink_l": ids[0]}
        s.save("smile", ids[0])  # a deleted name can be kept again
        assert s.saved() == {"blink_l": ids[0], "smile": ids[0]}
        assert s.undo_step() and s.undo_step() and s.saved() == {"blink_l": ids[0], "smile": ids[1]}
        assert s.undo_step() and s.saved() == {"blink": ids[0], "smile": ids[1]}
        assert [k for _, k, _ in s.history()][-3:] == ["rename", "unsave", "save"]
