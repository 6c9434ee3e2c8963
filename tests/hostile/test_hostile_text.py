"""Nesting and chains in every text parser: rig.toml, mappings, expressions, sessions.

Python's tomllib and json recurse once per level and raise RecursionError on deep input;
the expression parser builds long chains without recursion but everything that walks
the tree afterwards recurses. Each reader must turn these into its own one-line error.
"""

from __future__ import annotations

import json
import sqlite3

import pytest

from tests.hostile import files
from tests.hostile.runner import MAPPING, rig_with


def test_deep_toml_in_rig_toml(cli, tmp_path, rig, timeline):
    """Catches tomllib's RecursionError on 100 000 nested arrays escaping load_rig."""
    d = rig_with(rig, tmp_path / "rig", {"rig.toml": 'mesh = "mesh.obj"\n' + files.deep_toml()})
    r = cli("render", d, "--weights", timeline, "--output", "null://")
    r.one_line_error("render", "rig.toml", "nested")


def test_deep_toml_in_rig_toml_via_rig_check(cli, tmp_path, rig):
    """`rig check` reports problems on stdout (its report) and exits 2; nothing on stderr."""
    d = rig_with(rig, tmp_path / "rig", {"rig.toml": 'mesh = "mesh.obj"\n' + files.deep_toml()})
    r = cli("rig", "check", d)
    assert r.returncode == 2, r.stderr
    assert r.stderr == "", r.stderr
    problems = [line for line in r.stdout.splitlines() if line.startswith("problem:")]
    assert len(problems) == 1 and "nested" in problems[0] and "rig.toml" in problems[0], r.stdout


def test_deep_toml_in_a_mapping(cli, tmp_path, rig):
    """Catches tomllib's RecursionError escaping the mapping loader (it was caught; kept so)."""
    m = tmp_path / "deep.toml"
    m.write_text(files.deep_toml())
    r = cli("perform", rig, "--mapping", m, "--output", "null://", "--duration", "0")
    r.one_line_error("perform", "deep.toml", "nested")


@pytest.mark.parametrize("terms", [1000, 66])
def test_long_expression_chain_is_refused(cli, tmp_path, rig, terms):
    """Catches the depth limit counting only parentheses: ``g.a+g.a+…`` (1000 terms, inside the
    4096-character limit) builds a tree 1000 deep that the compiler recurses through."""
    m = tmp_path / "chain.toml"
    m.write_text(MAPPING.replace('input = "g.thumb"', f'input = "{files.long_chain(terms)}"'))
    r = cli("perform", rig, "--mapping", m, "--output", "null://", "--duration", "0")
    r.one_line_error("perform", "chain.toml", "nested too deeply")


def _session(directory, sql: str, *values) -> None:
    """A session database made by the store (its own schema), then one hostile row put in."""
    from evolution.session import Session

    with Session(directory):
        pass
    db = sqlite3.connect(directory / "session.sqlite")
    db.execute(sql, values)
    db.commit()
    db.close()


@pytest.fixture(scope="module")
def line_rig(tmp_path_factory):
    """The small rig with one Active Line and a target OBJ (for evolve --auto)."""
    from runtime.rig import load_rig
    from tests.helpers import write_obj
    from tests.show.rig_dirs import make_rig

    d = make_rig(tmp_path_factory.mktemp("line") / "rig", n_motions=2)
    with open(d / "rig.toml", "a") as f:
        f.write("\n[lines.l]\nanchors = [0, 12, 3]\n")
    mesh = load_rig(d).mesh
    write_obj(d / "target.obj", mesh.vertices * 1.01, mesh.faces)
    return d


@pytest.mark.parametrize("value", [files.deep_json(), files.deep_json(900), "not json"])
def test_hostile_session_json(cli, tmp_path, line_rig, value):
    """Catches json.loads' RecursionError (or JSONDecodeError) on a session's stored JSON escaping
    as a traceback: the session store names its file."""
    sdir = tmp_path / "session"
    sdir.mkdir()
    _session(sdir, "INSERT INTO meta VALUES (?, ?)", "rig", value)
    r = cli("evolve", line_rig, "--auto", "--line", "l", "--target", line_rig / "target.obj", "--budget", "1",
            "--session", sdir, "--user", "oracle", "--no-floor", "--json")
    r.one_line_error("evolve", "session.sqlite", "meta 'rig'")


def test_session_json_of_the_wrong_shape(tmp_path):
    """A population stored as a number instead of a list of ids is the store's error, not a
    TypeError wherever the list is used."""
    from evolution.errors import EvolutionError
    from evolution.session import Session

    _session(tmp_path, "INSERT INTO actions (kind, params, population, descendants, created) VALUES (?, ?, ?, ?, ?)",
             "population", "{}", json.dumps(5), "[]", 0.0)
    with Session(tmp_path) as s, pytest.raises(EvolutionError, match="session.sqlite.*population"):
        s.population


def test_mapping_that_is_not_utf8(cli, tmp_path, rig):
    """Catches UnicodeDecodeError (a ValueError: one line, but without the file's name)."""
    m = tmp_path / "latin1.toml"
    m.write_bytes(MAPPING.replace("m0", "m\xe9").encode("latin-1"))
    r = cli("perform", rig, "--mapping", m, "--output", "null://", "--duration", "0")
    r.one_line_error("perform", f"{m}:", "UTF-8")
