"""`mimesys rig check` on a head in pieces, as a real process: it lists the bound pieces and what
each is bound to, warns of the loose ones, and ``--suggest`` prints TOML that, pasted into
rig.toml, leaves nothing loose."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from evolution.multipiece import make_multipiece_head
from runtime.limits import tomllib

CLI = [sys.executable, "-m", "runtime.cli"]
LOOSE = ("eyeball_l", "eyeball_r", "teeth_upper", "teeth_lower", "lashes_upper_l", "lashes_lower_l",
         "lashes_upper_r", "lashes_lower_r")


def run(*args):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def heads(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("heads")
    return make_multipiece_head(tmp / "attached"), make_multipiece_head(tmp / "loose", attach=False)


def test_rig_check_lists_the_pieces_and_what_they_are_bound_to(heads):
    """Catches [[attach]] entries that rig check does not show, or shows bound to the wrong region."""
    attached, _ = heads
    r = run("rig", "check", attached)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert not [x for x in lines if x.startswith("warning:")], r.stdout
    pieces = [x for x in lines if x.startswith("piece ")]
    assert len(pieces) == 5, r.stdout
    assert any("'eyeball_l'" in x and "rigid" in x and "line skull" in x and "collide" in x for x in pieces)
    assert any("'teeth_lower'" in x and "line jaw" in x for x in pieces)
    assert any("'lashes_upper_l'" in x and "surface" in x and "nearest skin triangles" in x for x in pieces)
    r = run("rig", "check", attached, "--json")
    report = json.loads(r.stdout)
    assert report["ok"] and report["warnings"] == [] and len(report["pieces"]) == 5
    eye = next(p for p in report["pieces"] if p["parts"] == ["eyeball_l"])
    assert eye["region"] > 3 and 0.0 < eye["clearance"] < eye["sphere"]["radius"]


def test_rig_check_warns_of_loose_pieces_and_suggest_attaches_them(heads, tmp_path):
    """Catches loose pieces passing silently, a suggestion that is not TOML, and one that, pasted,
    still leaves pieces loose or breaks the rig."""
    _, loose = heads
    r = run("rig", "check", loose)
    assert r.returncode == 0, r.stdout + r.stderr
    warnings = [x for x in r.stdout.splitlines() if x.startswith("warning: loose piece")]
    assert sorted(w.split()[3] for w in warnings) == sorted(LOOSE), r.stdout
    r = run("rig", "check", loose, "--suggest")
    assert r.returncode == 0, r.stdout + r.stderr
    suggested = tomllib.loads(r.stdout)  # the whole output: the report is in comments
    entries = suggested["attach"]
    by_part = {p: e["mode"] for e in entries for p in e["parts"]}
    assert by_part == {"eyeball_l": "rigid", "eyeball_r": "rigid", "teeth_upper": "rigid", "teeth_lower": "rigid",
                       "lashes_upper_l": "surface", "lashes_lower_l": "surface", "lashes_upper_r": "surface",
                       "lashes_lower_r": "surface"}
    toml = loose / "rig.toml"
    pasted = tmp_path / "pasted"
    pasted.mkdir()
    (pasted / "head.obj").write_bytes((loose / "head.obj").read_bytes())
    (pasted / "rig.toml").write_text(toml.read_text() + "\n" + r.stdout)
    r = run("rig", "check", pasted)
    assert r.returncode == 0, r.stdout + r.stderr
    assert not [x for x in r.stdout.splitlines() if x.startswith(("warning:", "problem:"))], r.stdout
    assert len([x for x in r.stdout.splitlines() if x.startswith("piece ")]) == 5, r.stdout
    r = run("rig", "check", pasted, "--suggest")
    assert "nothing to suggest" in r.stdout and "[[attach]]" not in r.stdout.replace("# [[attach]]", "")


def test_rig_check_reports_a_bad_attach_entry_as_a_problem(heads, tmp_path):
    """Catches an [[attach]] naming a part the mesh does not have passing rig check."""
    _, loose = heads
    d = tmp_path / "bad"
    d.mkdir()
    (d / "head.obj").write_bytes((loose / "head.obj").read_bytes())
    extra = '\n[[attach]]\nparts = ["lashes"]\nmode = "surface"\n\n[[attach]]\nparts = ["tongue"]\nmode = "rigid"\n'
    (d / "rig.toml").write_text((loose / "rig.toml").read_text() + extra)
    r = run("rig", "check", d)
    assert r.returncode == 2
    problems = [x for x in r.stdout.splitlines() if x.startswith("problem:")]
    assert len(problems) == 1 and "no part named 'tongue'" in problems[0] and "[[attach]] #2" in problems[0]
