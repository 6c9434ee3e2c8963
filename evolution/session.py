"""The session store: one SQLite database (WAL mode) per evolution session.

Tables (all JSON columns hold plain JSON text):

- ``meta(key, value)``              rig, line, material, schema version
- ``individuals(id, genome, parents, operator, params, created, action)``
  every individual ever created, with its lineage and the operator's parameters
  (the shape prior, qualities, radii, mating weights: provenance, not genome)
- ``actions(id, kind, params, population, descendants, created, undone)``
  one row per user action; ``population`` and ``descendants`` are the state *after* it
- ``ratings(individual, rating, action)`` and ``saved(name, individual, action, removed)``: a save,
  or (``removed`` = 1) the end of a name (a deleted motion; a rename is one of each in one action)
- ``lines(id, name, definition, key, created)`` every version of an Active Line the session has
  used: ``definition`` is ``ActiveLine.to_json()`` (name, anchors, traced vertices, closed, main
  points), ``key`` a hash of what shapes a motion (name, vertices, closed, main points)
- ``materials(id, definition, key, created)`` every material the session has used:
  ``{"material": MaterialParams, "genes": GeneBounds or null, "distances": method}``
- each individual names the versions it was made on: ``individuals.lines`` (JSON ids, one per
  line of its genome, in the genome's order) and ``individuals.material`` (NULL in sessions
  recorded before schema 2, until a rig assigns them: `unversioned`, `set_versions`)
- ``runs(key, params, individuals, result, created, updated)`` one row per batch run
  (``mimesys evolve --auto``): ``key`` is what makes two runs the same run (the user, its
  seed, the line, a hash of the target's positions), ``params`` the rest of what it was
  called with (target path, budget, goal, distance method), ``individuals`` the ids it
  created in order, ``result`` its last result (``RunRecorder``)

Every action is one transaction, committed before the call returns (``synchronous =
FULL``): a process killed at any moment loses at most the action it was in, and
reopening the directory restores exactly the last committed state.

**Versions (schema 2).** A motion is its genome *on* its lines and material: redefining a line
in the rig (other anchors, another trace, other main points) or changing the rig's material must
not change what an individual already made shows or exports. So every individual records the
versions it was made on, and a redefinition is a new version beside the old one. A session of
schema 1 is migrated when opened: the new columns and tables are added (nothing is rewritten)
and its individuals stay unversioned until a caller that knows the rig assigns them versions
(the studio does so with the rig's definitions and the session's recorded ``material``). Undo marks the last
live action undone; the individuals it created stay in the table (nothing is ever
deleted), they just leave the population/descendants again, and ratings and saves
made by undone actions stop counting.

**A damaged file.** Opening checks the file first (``PRAGMA integrity_check`` on a
read-only connection, so nothing is written to it): a file with damaged pages would
otherwise open, lose individuals silently or fail later with a bare
``sqlite3.DatabaseError``, and appending to it could spread the damage. A damaged file
gives one ``EvolutionError`` naming it and is left exactly as it was (the user can copy
it away, restore a backup, or start another ``--session``). A ``sqlite3.DatabaseError``
raised later by any method (damage that appeared after opening, a locked file) is an
``EvolutionError`` naming the file too.

**Runs.** ``RunRecorder`` is what a batch user writes to. A run whose key the session
already holds is replayed, not repeated: the user runs again from its seed, and as long
as it makes the individuals the session stored for that run (same genome, operator,
parents: checked) it gets their ids back and nothing is written; only individuals past
the stored ones are added. So rerunning ``mimesys evolve --auto`` with the same session,
seed, line and target reports the stored result (nothing new), a larger budget (or a
smaller goal) continues the stored run where it stopped, and a smaller budget reports the
run as it stood at that many individuals — never a second copy of its individuals. A
different seed or target is another run, stored beside the first.
"""

from __future__ import annotations

import functools
import hashlib
import json
import re
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

from .errors import EvolutionError
from .genome import Genome

__all__ = ["Session", "Individual", "NewIndividual", "RunRecorder", "SESSION_FILE"]

SESSION_FILE = "session.sqlite"
_NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")  # the same rule as runtime.motion's motion names
SCHEMA_VERSION = 2

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS actions (
    id INTEGER PRIMARY KEY, kind TEXT NOT NULL, params TEXT NOT NULL,
    population TEXT NOT NULL, descendants TEXT NOT NULL, created REAL NOT NULL,
    undone INTEGER NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS individuals (
    id INTEGER PRIMARY KEY, genome TEXT NOT NULL, parents TEXT NOT NULL, operator TEXT NOT NULL,
    params TEXT NOT NULL, created REAL NOT NULL, action INTEGER NOT NULL REFERENCES actions(id));
CREATE TABLE IF NOT EXISTS ratings (
    individual INTEGER NOT NULL REFERENCES individuals(id), rating REAL NOT NULL,
    action INTEGER NOT NULL REFERENCES actions(id));
CREATE TABLE IF NOT EXISTS saved (
    name TEXT NOT NULL, individual INTEGER NOT NULL REFERENCES individuals(id),
    action INTEGER NOT NULL REFERENCES actions(id));
CREATE TABLE IF NOT EXISTS runs (
    key TEXT PRIMARY KEY, params TEXT NOT NULL, individuals TEXT NOT NULL, result TEXT,
    created REAL NOT NULL, updated REAL NOT NULL);
CREATE TABLE IF NOT EXISTS lines (
    id INTEGER PRIMARY KEY, name TEXT NOT NULL, definition TEXT NOT NULL, key TEXT NOT NULL UNIQUE,
    created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS materials (
    id INTEGER PRIMARY KEY, definition TEXT NOT NULL, key TEXT NOT NULL UNIQUE, created REAL NOT NULL);
"""
# schema 2's columns of the schema-1 tables, added by ALTER TABLE to a session made before
_COLUMNS_2 = (("individuals", "lines", "TEXT"), ("individuals", "material", "INTEGER"),
              ("saved", "removed", "INTEGER NOT NULL DEFAULT 0"))
_RECOVER = "it is left untouched: use another --session directory, or restore the file from a backup"


@dataclass(frozen=True)
class NewIndividual:
    """An individual to store: its genome, the operator that made it, its parameters and parents."""

    genome: Genome
    operator: str
    params: dict
    parents: tuple[int, ...] = ()
    lines: tuple[int, ...] = ()  # line versions (`Session.line_version`), one per line of the genome
    material: int | None = None  # material version (`Session.material_version`)


@dataclass(frozen=True)
class Individual:
    id: int
    genome: Genome
    parents: tuple[int, ...]
    operator: str
    params: dict
    created: float
    lines: tuple[int, ...] | None = None  # None: recorded before versions (schema 1), not assigned yet
    material: int | None = None


class Session:
    """An open session directory. Use as a context manager or call close()."""

    def __init__(self, directory: str | Path, *, meta: dict | None = None, clock=time.time):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = self.directory / SESSION_FILE
        self._clock = clock
        self._db = None
        self._versions: tuple[tuple[int, ...], int | None] = ((), None)  # use_versions()
        self._live_seen = None  # (token, live) of the last _live() read (see there)
        self._redo_seen = None  # (token, id) of the last _redoable() read
        self._saved_seen = None  # (token, saves) of the last saved() read
        self._held_version = None  # data_version read once by held_reads(); None: read at each look
        self._check_file()
        try:
            self._db = sqlite3.connect(self.path, isolation_level=None, timeout=10.0)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._db.executescript(_SCHEMA)
        except sqlite3.DatabaseError as exc:
            self.close()
            raise EvolutionError(f"{self.path}: not a usable session database ({exc}); {_RECOVER}") from None
        try:
            stored = self.meta()
        except EvolutionError:
            self.close()
            raise
        version = stored.get("version", 0)
        if not isinstance(version, int) or isinstance(version, bool):
            self.close()
            raise EvolutionError(f"{self.path}: the session schema version is {str(version)[:40]!r}, not a number")
        if version > SCHEMA_VERSION:
            self.close()
            raise EvolutionError(f"{self.path}: session schema {stored['version']} is newer than this Mimesys")
        try:
            self._migrate(version)
        except sqlite3.DatabaseError as exc:
            self.close()
            raise EvolutionError(f"{self.path}: the session could not be brought to schema {SCHEMA_VERSION} "
                                 f"({exc}); {_RECOVER}") from None
        if meta:
            try:
                self.bind(meta)
            except EvolutionError:
                self.close()
                raise

    def bind(self, meta: dict) -> None:
        """Record `meta` (key → JSON value); EvolutionError if the session was made with another value."""
        stored = self.meta()
        if meta:
            for key, value in meta.items():
                if key in stored and stored[key] != value and not _same_rig(key, stored[key], value):
                    raise EvolutionError(
                        f"{self.path}: the session was made with {key} = {stored[key]!r}, not {value!r}; "
                        "use another --session directory"
                    )
            with self._transaction():
                for key, value in {"version": SCHEMA_VERSION, **meta}.items():
                    self._db.execute("INSERT OR IGNORE INTO meta VALUES (?, ?)", (key, json.dumps(value)))

    def _migrate(self, version: int) -> None:
        """Bring a session of schema 1 (or a new file) to this schema: add the columns it lacks, in one
        transaction (the tables are made by _SCHEMA; rows are never rewritten)."""
        have = {t: {r[1] for r in self._db.execute(f"PRAGMA table_info({t})")} for t in ("individuals", "saved")}
        todo = [(t, c, d) for t, c, d in _COLUMNS_2 if c not in have[t]]
        if not todo and version == SCHEMA_VERSION:
            return
        with self._transaction():
            for table, column, decl in todo:
                self._db.execute(f"ALTER TABLE {table} ADD COLUMN {column} {decl}")
            if version:  # a session made before: say which schema it has now (a new one gets it in bind)
                self._db.execute("INSERT OR REPLACE INTO meta VALUES ('version', ?)", (json.dumps(SCHEMA_VERSION),))

    # ------------------------------------------------------------------ plumbing
    def _check_file(self) -> None:
        """EvolutionError if the file exists but is damaged; reads only (a read-only connection)."""
        if not self.path.is_file() or self.path.stat().st_size == 0:
            return
        try:
            db = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True, timeout=10.0)
        except sqlite3.DatabaseError as exc:
            raise EvolutionError(f"{self.path}: cannot open the session file ({exc}); {_RECOVER}") from None
        try:
            rows = [r[0] for r in db.execute("PRAGMA integrity_check(5)")]
        except sqlite3.DatabaseError as exc:
            rows = [str(exc)]
        finally:
            db.close()
        if rows != ["ok"]:
            detail = " ".join(" ".join(str(r) for r in rows[:2]).split())[:200]  # one line
            raise EvolutionError(f"{self.path}: the session file is damaged ({detail}); {_RECOVER}")

    def close(self) -> None:
        if self._db is not None:
            self._db.close()
            self._db = None

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _transaction(self):
        db = self._db

        class _Tx:
            def __enter__(self_inner):
                db.execute("BEGIN IMMEDIATE")

            def __exit__(self_inner, exc_type, exc, tb):
                db.execute("COMMIT" if exc_type is None else "ROLLBACK")

        return _Tx()

    def meta(self) -> dict:
        return {k: _json(v, f"meta {str(k)[:40]!r}") for k, v in self._db.execute("SELECT key, value FROM meta")}

    def held_reads(self) -> "_HeldReads":
        """A context: within it, other connections' commits are looked for once, on entry, instead of
        at every read of the live state (the studio holds one UI frame's reads: a dozen a frame, each a
        query). This connection's own writes are seen at once all the same (`total_changes`); another
        process's commit is seen on the next entry."""
        return _HeldReads(self)

    def _data_version(self) -> int:
        return self._db.execute("PRAGMA data_version").fetchone()[0]  # a damaged file fails here, guarded

    def _token(self) -> tuple[int, int]:
        """What says whether the file may have changed since a read: this connection's `total_changes`
        (every row it inserted, updated or deleted) and SQLite's `data_version` (which changes when
        another connection commits; as read on entry to `held_reads`)."""
        version = self._data_version() if self._held_version is None else self._held_version
        return self._db.total_changes, version

    def _live(self) -> tuple[int, list[int], list[int]] | None:
        """(id, population, descendants) of the last live action, None before the first.

        Read again only when the file may have changed since the last read (`_token`). The studio asks
        for the grid several times a frame; each read was a query and two JSON parses (1 ms of a 25 ms
        frame here). The lists are fresh copies: a caller may change its own."""
        token = self._token()
        seen = self._live_seen
        if seen is None or seen[0] != token:
            row = self._db.execute(
                "SELECT id, population, descendants FROM actions WHERE undone = 0 ORDER BY id DESC LIMIT 1"
            ).fetchone()
            live = None if row is None else (row[0], _json(row[1], f"action {row[0]}'s population", list),
                                              _json(row[2], f"action {row[0]}'s descendants", list))
            seen = self._live_seen = (token, live)
        live = seen[1]
        return None if live is None else (live[0], list(live[1]), list(live[2]))

    def _action(self, kind: str, params: dict, population: list[int], descendants: list[int]) -> int:
        cur = self._db.execute(
            "INSERT INTO actions (kind, params, population, descendants, created) VALUES (?, ?, ?, ?, ?)",
            (kind, json.dumps(params), json.dumps(population), json.dumps(descendants), self._clock()),
        )
        return int(cur.lastrowid)

    def _insert(self, ind: NewIndividual, now: float, action: int) -> int:
        lines, material = (tuple(ind.lines), ind.material) if ind.lines else self._versions
        if ind.lines and ind.material is None:
            material = self._versions[1]
        self._check_versions(lines, material)
        cur = self._db.execute(
            "INSERT INTO individuals (genome, parents, operator, params, created, action, lines, material) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (ind.genome.dumps(), json.dumps(list(ind.parents)), ind.operator, json.dumps(ind.params), now, action,
             json.dumps([int(x) for x in lines]) if lines else None, material))
        return int(cur.lastrowid)

    def _check_versions(self, lines, material) -> None:
        for ident in lines:
            if self._db.execute("SELECT 1 FROM lines WHERE id = ?", (int(ident),)).fetchone() is None:
                raise EvolutionError(f"{self.path}: no line version {ident} in this session")
        if material is not None and \
                self._db.execute("SELECT 1 FROM materials WHERE id = ?", (int(material),)).fetchone() is None:
            raise EvolutionError(f"{self.path}: no material version {material} in this session")

    def _check_ids(self, ids) -> list[int]:
        ids = [int(i) for i in ids]
        if ids:
            q = ",".join("?" * len(ids))
            found = {r[0] for r in self._db.execute(f"SELECT id FROM individuals WHERE id IN ({q})", ids)}
            missing = [i for i in ids if i not in found]
            if missing:
                raise EvolutionError(f"{self.path}: no individual {missing[0]} in this session")
        return ids

    # ------------------------------------------------------------------ state
    @property
    def population(self) -> list[int]:
        live = self._live()
        return [] if live is None else live[1]

    @property
    def descendants(self) -> list[int]:
        live = self._live()
        return [] if live is None else live[2]

    def individual(self, ident: int) -> Individual:
        row = self._db.execute(
            "SELECT id, genome, parents, operator, params, created, lines, material FROM individuals WHERE id = ?",
            (int(ident),)).fetchone()
        if row is None:
            raise EvolutionError(f"{self.path}: no individual {ident} in this session")
        lines = None if row[6] is None else tuple(_json(row[6], f"individual {row[0]}'s lines", list))
        return Individual(row[0], _load_genome(row[1], f"individual {row[0]}'s genome"),
                          tuple(_json(row[2], f"individual {row[0]}'s parents", list)), row[3],
                          _json(row[4], f"individual {row[0]}'s params", dict), row[5], lines,
                          None if row[7] is None else int(row[7]))

    def count(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM individuals").fetchone()[0])

    def ratings(self) -> dict[int, float]:
        """Latest rating per individual among live actions."""
        rows = self._db.execute(
            "SELECT r.individual, r.rating FROM ratings r JOIN actions a ON a.id = r.action "
            "WHERE a.undone = 0 ORDER BY r.action"
        )
        return {int(i): float(v) for i, v in rows}

    def saved(self) -> dict[str, int]:
        """name → individual for live saves (a later save of a name replaces the earlier; a removal —
        `unsave`, the old name of a `rename` — ends it). Read again only when the file may have changed
        (`_token`: the studio asks every frame); a fresh dict each time."""
        token = self._token()
        if self._saved_seen is None or self._saved_seen[0] != token:
            self._saved_seen = (token, self._saved_now())
        return dict(self._saved_seen[1])

    def _saved_now(self) -> dict[str, int]:
        rows = self._db.execute(
            "SELECT s.name, s.individual, s.removed FROM saved s JOIN actions a ON a.id = s.action "
            "WHERE a.undone = 0 ORDER BY s.action, s.rowid"
        )
        out: dict[str, int] = {}
        for name, i, removed in rows:
            if removed:
                out.pop(name, None)
            else:
                out[name] = int(i)
        return out

    def history(self) -> list[tuple[int, str, bool]]:
        return [(int(i), k, bool(u)) for i, k, u in self._db.execute("SELECT id, kind, undone FROM actions ORDER BY id")]

    # ------------------------------------------------------------------ actions
    def add(self, individuals: list[NewIndividual], *, kind: str | None = None, params: dict | None = None,
            _run: str | None = None) -> list[int]:
        """One action: store `individuals`; they become the descendants of the last operation."""
        if not individuals:
            raise EvolutionError("session: an operation must create at least one individual")
        kind = kind or individuals[0].operator
        with self._transaction():
            live = self._live()
            population = [] if live is None else live[1]
            for ind in individuals:
                self._check_ids(ind.parents)
            action = self._action(kind, params or {}, population, [])
            ids = []
            now = self._clock()
            for ind in individuals:
                ids.append(self._insert(ind, now, action))
            self._db.execute("UPDATE actions SET descendants = ? WHERE id = ?", (json.dumps(ids), action))
            if _run is not None:  # a batch run's individuals, in the same transaction (RunRecorder)
                row = self._db.execute("SELECT individuals FROM runs WHERE key = ?", (_run,)).fetchone()
                if row is None:
                    raise EvolutionError(f"{self.path}: no run {_run} in this session")
                self._db.execute("UPDATE runs SET individuals = ?, updated = ? WHERE key = ?",
                                 (json.dumps(_json(row[0], f"run {_run}'s individuals", list) + ids), now, _run))
        return ids

    def set_population(self, ids, *, kind: str = "population") -> int:
        """One action: the population becomes `ids` (in order); descendants are kept."""
        with self._transaction():
            ids = self._check_ids(ids)
            live = self._live()
            return self._action(kind, {"population": ids}, list(dict.fromkeys(ids)), [] if live is None else live[2])

    def adopt(self, ids) -> int:
        """One action: add individuals (e.g. chosen descendants) to the population."""
        merged = list(dict.fromkeys(self.population + [int(i) for i in ids]))
        return self.set_population(merged, kind="adopt")

    def drop(self, ids) -> int:
        gone = {int(i) for i in ids}
        return self.set_population([i for i in self.population if i not in gone], kind="drop")

    def rate(self, ident: int, rating: float) -> int:
        with self._transaction():
            self._check_ids([ident])
            live = self._live()
            pop, desc = ([], []) if live is None else (live[1], live[2])
            action = self._action("rate", {"individual": int(ident), "rating": float(rating)}, pop, desc)
            self._db.execute("INSERT INTO ratings VALUES (?, ?, ?)", (int(ident), float(rating), action))
        return action

    def save(self, name: str, ident: int) -> int:
        """One action: keep individual `ident` as the named Basic Motion `name`."""
        if not name or not _NAME_RE.match(name):
            raise EvolutionError(f"session: motion name {name!r}: use letters, digits, '_', '-' or '.'")
        with self._transaction():
            self._check_ids([ident])
            live = self._live()
            pop, desc = ([], []) if live is None else (live[1], live[2])
            action = self._action("save", {"name": name, "individual": int(ident)}, pop, desc)
            self._db.execute("INSERT INTO saved (name, individual, action) VALUES (?, ?, ?)", (name, int(ident), action))
        return action

    def unsave(self, name: str) -> int:
        """One action: the kept motion `name` is no longer kept (undo brings it back)."""
        with self._transaction():
            ident = self.saved().get(name)
            if ident is None:
                raise EvolutionError(f"session: no kept motion named {name!r}")
            live = self._live()
            pop, desc = ([], []) if live is None else (live[1], live[2])
            action = self._action("unsave", {"name": name, "individual": ident}, pop, desc)
            self._db.execute("INSERT INTO saved (name, individual, action, removed) VALUES (?, ?, ?, 1)",
                             (name, ident, action))
        return action

    def rename(self, old: str, new: str) -> int:
        """One action: the kept motion `old` is kept as `new` (a name that is not kept yet)."""
        if not new or not _NAME_RE.match(new):
            raise EvolutionError(f"session: motion name {new!r}: use letters, digits, '_', '-' or '.'")
        with self._transaction():
            saved = self.saved()
            if old not in saved:
                raise EvolutionError(f"session: no kept motion named {old!r}")
            if new in saved:
                raise EvolutionError(f"session: a motion is already kept as {new!r}: delete or rename it first")
            live = self._live()
            pop, desc = ([], []) if live is None else (live[1], live[2])
            action = self._action("rename", {"name": old, "to": new, "individual": saved[old]}, pop, desc)
            self._db.execute("INSERT INTO saved (name, individual, action, removed) VALUES (?, ?, ?, 1)",
                             (old, saved[old], action))
            self._db.execute("INSERT INTO saved (name, individual, action) VALUES (?, ?, ?)", (new, saved[old], action))
        return action

    def undo(self) -> bool:
        """Undo the last live action; False when there is nothing to undo."""
        with self._transaction():
            live = self._live()
            if live is None:
                return False
            self._db.execute("UPDATE actions SET undone = 1 WHERE id = ?", (live[0],))
        return True

    # ------------------------------------------------------------------ the studio: redo, replace
    # Added for the studio; the methods above behave exactly as before. ``undo_step``
    # marks an undone action with its undo's sequence number (2, 3, …) instead of 1;
    # every reader above treats any non-zero mark as undone.
    def live_action(self) -> int | None:
        """The id of the last live action (the current state), None before the first."""
        live = self._live()
        return None if live is None else live[0]

    def undo_step(self) -> bool:
        """Undo the last live action, as undo() does, remembering the order for redo_step()."""
        with self._transaction():
            live = self._live()
            if live is None:
                return False
            seq = self._db.execute("SELECT MAX(undone) FROM actions").fetchone()[0] or 0
            self._db.execute("UPDATE actions SET undone = ? WHERE id = ?", (max(2, seq + 1), live[0]))
        return True

    def _redoable(self) -> int | None:
        # The last action undone by undo_step comes back, unless an action was made after
        # it: that new action is newer than every action undone before it, so it is either
        # live (then it is newer than this one and blocks it) or undone later (then it is
        # the one with the larger mark). Actions undone by plain undo() never come back.
        # Read again only when the file may have changed (`_token`: the studio asks every frame).
        token = self._token()
        if self._redo_seen is not None and self._redo_seen[0] == token:
            return self._redo_seen[1]
        row = self._db.execute("SELECT id FROM actions WHERE undone > 1 ORDER BY undone DESC LIMIT 1").fetchone()
        live = self._live()
        ident = None if row is None or (live is not None and row[0] <= live[0]) else int(row[0])
        self._redo_seen = (token, ident)
        return ident

    def can_redo(self) -> bool:
        return self._redoable() is not None

    def redo_step(self) -> bool:
        """Make the action the last undo_step undid live again; False when there is none
        (nothing undone, or an action was made since)."""
        with self._transaction():
            ident = self._redoable()
            if ident is None:
                return False
            self._db.execute("UPDATE actions SET undone = 0 WHERE id = ?", (ident,))
        return True

    def replace(self, old: int, new: NewIndividual, *, kind: str | None = None, params: dict | None = None) -> int:
        """One action: store `new` and put it in the place of individual `old` in the population
        and the descendants (appended to the descendants when `old` is in neither). Returns its id."""
        kind = kind or new.operator
        with self._transaction():
            self._check_ids([old, *new.parents])
            live = self._live()
            population, descendants = ([], []) if live is None else (live[1], live[2])
            action = self._action(kind, params or {}, population, descendants)
            ident = self._insert(new, self._clock(), action)
            pop = [ident if i == old else i for i in population]
            desc = [ident if i == old else i for i in descendants]
            if int(old) not in population and int(old) not in descendants:
                desc.append(ident)
            self._db.execute(
                "UPDATE actions SET population = ?, descendants = ?, params = ? WHERE id = ?",
                (json.dumps(pop), json.dumps(desc), json.dumps({**(params or {}), "replaced": int(old), "by": ident}),
                 action),
            )
        return ident

    # ------------------------------------------------------------------ versions (schema 2)
    def line_version(self, definition: dict) -> int:
        """The id of line `definition` (``ActiveLine.to_json()``), stored on its first use. Two definitions
        that trace the same line (name, vertices, closed, main points) are one version."""
        key = _digest({k: definition.get(k) for k in ("name", "vertices", "closed", "main")})
        return self._version("lines", key, definition, str(definition.get("name", "")))

    def material_version(self, definition: dict) -> int:
        """The id of material `definition` (``{"material", "genes", "distances"}``), stored on first use."""
        return self._version("materials", _digest(definition), definition)

    def _version(self, table: str, key: str, definition: dict, name: str | None = None) -> int:
        with self._transaction():
            row = self._db.execute(f"SELECT id FROM {table} WHERE key = ?", (key,)).fetchone()
            if row is not None:
                return int(row[0])
            text = json.dumps(definition, sort_keys=True)
            if name is None:
                cur = self._db.execute(f"INSERT INTO {table} (definition, key, created) VALUES (?, ?, ?)",
                                       (text, key, self._clock()))
            else:
                cur = self._db.execute(f"INSERT INTO {table} (name, definition, key, created) VALUES (?, ?, ?, ?)",
                                       (name, text, key, self._clock()))
            return int(cur.lastrowid)

    def line_definition(self, ident: int) -> dict:
        row = self._db.execute("SELECT definition FROM lines WHERE id = ?", (int(ident),)).fetchone()
        if row is None:
            raise EvolutionError(f"{self.path}: no line version {ident} in this session")
        return _json(row[0], f"line version {ident}", dict)

    def material_definition(self, ident: int) -> dict:
        row = self._db.execute("SELECT definition FROM materials WHERE id = ?", (int(ident),)).fetchone()
        if row is None:
            raise EvolutionError(f"{self.path}: no material version {ident} in this session")
        return _json(row[0], f"material version {ident}", dict)

    def line_versions(self, name: str | None = None) -> list[int]:
        """The ids of the stored versions (of line `name`), oldest first."""
        if name is None:
            return [int(r[0]) for r in self._db.execute("SELECT id FROM lines ORDER BY id")]
        return [int(r[0]) for r in self._db.execute("SELECT id FROM lines WHERE name = ? ORDER BY id", (name,))]

    def use_versions(self, lines, material: int | None) -> None:
        """The versions recorded for individuals added without their own (a batch run over one space)."""
        lines = tuple(int(x) for x in lines)
        self._check_versions(lines, material)
        self._versions = (lines, None if material is None else int(material))

    def unversioned(self) -> list[int]:
        """Individuals recorded before versions (schema 1) that no version was assigned to yet."""
        return [int(r[0]) for r in self._db.execute("SELECT id FROM individuals WHERE lines IS NULL ORDER BY id")]

    def set_versions(self, ids, lines, material: int) -> None:
        """Assign versions to unversioned individuals `ids` (a migration, not an action: undo keeps it)."""
        ids = [int(i) for i in ids]
        lines = [int(x) for x in lines]
        with self._transaction():
            self._check_versions(lines, material)
            self._db.executemany("UPDATE individuals SET lines = ?, material = ? WHERE id = ? AND lines IS NULL",
                                 [(json.dumps(lines), int(material), i) for i in ids])

    # ------------------------------------------------------------------ export
    def saved_motions(self, material) -> list:
        """The live saved individuals as BasicMotions (name → motion of its genome)."""
        motions = []
        for name, ident in sorted(self.saved().items()):
            ind = self.individual(ident)
            motions.append(
                material.motion(ind.genome, name=name, meta={"individual": ind.id, "parents": list(ind.parents),
                                                             "operator": ind.operator, "created": ind.created})
            )
        return motions

    def export(self, path: str | Path, material) -> Path:
        """Write the saved motions to a library .glb (runtime.library.write_library)."""
        from runtime.library import write_library
        from runtime.motion import Library

        motions = self.saved_motions(material)
        if not motions:
            raise EvolutionError(f"{self.path}: no saved motions to export (save one first)")
        mesh = material.mesh
        library = Library(mesh.n_vertices, motions, meta={"session": str(self.directory)})
        if hasattr(material, "extras"):  # a motion space (evolution.space): its lines, material and genes
            extras = material.extras()
        else:
            extras = {"lines": {material.line.name: material.line.to_json()}, "material": material.params.to_json()}
        pieces = getattr(material, "pieces", None)
        library.bound = pieces.bound() if pieces is not None else None  # placed per frame (runtime.bound)
        write_library(Path(path), library, mesh, extras=extras)
        return Path(path)

    # ------------------------------------------------------------------ batch runs
    def run_individuals(self, key: dict) -> list[int]:
        """The ids the run `key` stored, in creation order ([] for a run it does not hold)."""
        row = self._db.execute("SELECT individuals FROM runs WHERE key = ?", (_key(key),)).fetchone()
        return [] if row is None else _json(row[0], f"run {_key(key)}'s individuals", list)

    def runs(self) -> list[dict]:
        """Every batch run: {"key", "params", "individuals", "result"} (dicts, ids in order)."""
        rows = self._db.execute("SELECT key, params, individuals, result FROM runs ORDER BY created, key")
        return [{"key": _json(k, "a run's key", dict), "params": _json(p, f"run {k}'s params", dict),
                 "individuals": _json(i, f"run {k}'s individuals", list),
                 "result": None if r is None else _json(r, f"run {k}'s result", dict)} for k, p, i, r in rows]

    def begin_run(self, key: dict, params: dict) -> list[int]:
        """Record that run `key` is (re)started with `params`; returns the ids it already stored."""
        now = self._clock()
        with self._transaction():
            self._db.execute("INSERT OR IGNORE INTO runs VALUES (?, ?, '[]', NULL, ?, ?)",
                             (_key(key), json.dumps(params), now, now))
            self._db.execute("UPDATE runs SET params = ?, updated = ? WHERE key = ?", (json.dumps(params), now, _key(key)))
        return self.run_individuals(key)

    def add_to_run(self, key: dict, individuals: list[NewIndividual], **kw) -> list[int]:
        """add(), with the new ids appended to run `key`'s in the same transaction."""
        return self.add(individuals, _run=_key(key), **kw)

    def finish_run(self, key: dict, result: dict) -> None:
        with self._transaction():
            self._db.execute("UPDATE runs SET result = ?, updated = ? WHERE key = ?",
                             (json.dumps(result), self._clock(), _key(key)))


def _same_rig(key: str, stored, value) -> bool:
    """A rig recorded as a path (older sessions: as given, e.g. ``./frog``) is the same rig as that path
    resolved; a mesh is the same mesh up to float rounding (`runtime.mesh.signature_mismatch`: a character
    built on another CPU), and an older session's content hash of the exact positions is accepted."""
    if not isinstance(stored, str) or not isinstance(value, str):
        return False
    if key == "mesh":
        from runtime.mesh import signature_mismatch

        return signature_mismatch(stored, value) is None
    if key != "rig":
        return False
    return str(Path(stored).resolve()) == str(Path(value).resolve())


def _key(key: dict) -> str:
    return json.dumps(key, sort_keys=True, separators=(",", ":"))


def _digest(value) -> str:
    return hashlib.sha256(_key(value).encode()).hexdigest()[:32]


class _HeldReads:
    """`Session.held_reads`: the file's data_version read once, on entry (nested: the outer one's back on exit)."""

    def __init__(self, session: Session):
        self.session = session
        self.outer = None

    def __enter__(self) -> Session:
        self.outer = self.session._held_version
        try:
            self.session._held_version = self.session._data_version()
        except EvolutionError:  # a damaged file: each read looks (and fails, and says so) as without
            self.session._held_version = None
        return self.session

    def __exit__(self, *exc) -> None:
        self.session._held_version = self.outer


class _Stored(Exception):
    """A stored JSON value that is not what the store writes (see _json); `_guarded` names the file."""


def _json(text: object, what: str, kind: type | tuple = object):
    """A JSON column's value: parsed (at most limits.MAX_NESTING deep) and of `kind`, else _Stored."""
    from runtime.limits import load_json

    if not isinstance(text, (str, bytes)):
        raise _Stored(f"{what} is {type(text).__name__}, not JSON text")
    value = load_json(text, what, _Stored)
    if not isinstance(value, kind) or (kind is list and not all(isinstance(i, int) for i in value)):
        raise _Stored(f"{what} is JSON {type(value).__name__}, expected {getattr(kind, '__name__', kind)}"
                      + (" of ids" if kind is list else ""))
    return value


def _guarded(method):
    """The method, with a sqlite3.DatabaseError (or a stored value that is not JSON of the
    store's shape) turned into an EvolutionError naming the file."""

    @functools.wraps(method)
    def call(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except sqlite3.DatabaseError as exc:
            raise EvolutionError(f"{self.path}: the session file could not be read or written ({exc}); "
                                 f"{_RECOVER}") from None
        except _Stored as exc:
            raise EvolutionError(f"{self.path}: {exc}; {_RECOVER}") from None

    return call


for _name, _value in list(vars(Session).items()):
    if _name.startswith("__") or _name in ("close", "_check_file", "_transaction"):
        continue
    if isinstance(_value, property):
        setattr(Session, _name, property(_guarded(_value.fget), doc=_value.__doc__))
    elif callable(_value):
        setattr(Session, _name, _guarded(_value))
del _name, _value


def _load_genome(text: str, what: str = "a stored genome"):
    """A stored genome: one line's, or a motion's over several lines (evolution.space)."""
    from .space import load_genome

    try:
        return load_genome(text)
    except EvolutionError as exc:
        raise _Stored(f"{what}: {exc}") from None


class RunRecorder:
    """A session as a batch user (``SimulatedUser(session=...)``) sees it, for run `key`.

    The first individuals it is given to store are checked against those the session
    already holds for `key` and get their ids back without a write ("replayed"); the
    population it sets meanwhile is only remembered. From the first individual past them
    on, everything goes to the session: the remembered population first (if it differs),
    then each new individual, appended to the run in the same transaction.
    """

    def __init__(self, session: Session, key: dict, params: dict):
        self.session, self.key = session, key
        self._stored = session.begin_run(key, params)
        self._pos = 0
        self._extended = False
        self._population = session.population

    @property
    def path(self):
        return self.session.path

    @property
    def replayed(self) -> int:
        """How many stored individuals the run has been given back so far."""
        return self._pos

    @property
    def added(self) -> bool:
        """Whether the run has written anything new."""
        return self._extended

    @property
    def population(self) -> list[int]:
        return self.session.population if self._extended else list(self._population)

    @property
    def descendants(self) -> list[int]:
        return self.session.descendants

    def individual(self, ident: int) -> Individual:
        return self.session.individual(ident)

    def rate(self, ident: int, rating: float) -> int | None:
        """Rate an individual; a rating of a replayed one is already stored."""
        if not self._extended:
            return None
        return self.session.rate(ident, rating)

    def add(self, individuals: list[NewIndividual], **kw) -> list[int]:
        if self._pos < len(self._stored):
            ids = self._stored[self._pos : self._pos + len(individuals)]
            for n, (ident, new) in enumerate(zip(ids, individuals)):
                old = self.session.individual(ident)
                if len(ids) < len(individuals) or old.genome != new.genome or old.operator != new.operator \
                        or old.parents != tuple(int(p) for p in new.parents):
                    raise EvolutionError(
                        f"{self.session.path}: this run (seed {self.key.get('seed')}) makes another individual "
                        f"#{self._pos + n + 1} than the one the session stored for it (id {ident}): the simulated "
                        "user or the operators changed since; use another --session directory"
                    )
            self._pos += len(ids)
            return list(ids)
        if not self._extended:
            self._extended = True
            if self._population != self.session.population:
                self.session.set_population(self._population)
        return self.session.add_to_run(self.key, individuals, **kw)

    def set_population(self, ids, *, kind: str = "population") -> int | None:
        if not self._extended:
            self._population = [int(i) for i in ids]
            return None
        return self.session.set_population(ids, kind=kind)

    def finish(self, result: dict) -> None:
        """Store the run's result (only when it added individuals: a replay changes nothing)."""
        if self._extended:
            self.session.finish_run(self.key, result)
