"""`mimesys evolve --auto` and `mimesys bench material` end to end, through runtime.cli."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evolution.operators import LineFrame, random_genome
from evolution.synthetic import write_obj, write_rig
from runtime.cli import main
from runtime.rig import load_rig

SYMMETRY = {"axis": "x", "center": 0.0}

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def rig_dir(tmp_path, head_mesh, mouth_anchors):
    return write_rig(tmp_path / "rig", head_mesh, {"mouth": (mouth_anchors, False)}, symmetry=SYMMETRY)


def _target(rig_dir, mouth_material, tmp_path):
    frame = LineFrame.of(mouth_material.mesh, mouth_material.line, 4, SYMMETRY)
    hidden, _ = random_genome(frame, np.random.default_rng(100), "lift")
    path = tmp_path / "target.obj"
    write_obj(path, mouth_material.mesh.vertices + mouth_material.dense(hidden))
    return path


def test_evolve_auto_prints_the_result_and_fills_the_session(rig_dir, mouth_material, tmp_path, capsys):
    target = _target(rig_dir, mouth_material, tmp_path)
    argv = ["evolve", str(rig_dir), "--auto", "--user", "oracle", "--line", "mouth", "--target", str(target), "--budget", "60",
            "--seed", "0", "--save", "smile", "--session", str(tmp_path / "s"), "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"individuals", "error_rel", "best"} <= set(out)
    assert out["individuals"] <= 60 and out["error_rel"] <= 0.1 and out["saved"] == "smile"
    from evolution.session import Session

    with Session(tmp_path / "s") as s:
        assert s.saved() == {"smile": out["best"]} and s.count() == out["individuals"]
    # the same seed gives the same run
    assert main(argv[:-3] + ["--session", str(tmp_path / "s2"), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert (again["individuals"], again["error_rel"]) == (out["individuals"], out["error_rel"])


def test_evolve_errors_are_one_line_and_exit_2(rig_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)        # with a display the studio would open
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["evolve", str(rig_dir)]) == 2
    assert "needs a display" in capsys.readouterr().err
    assert main(["evolve", str(rig_dir), "--auto", "--line", "brow", "--target", "x.obj"]) == 2
    err = capsys.readouterr().err
    assert "no line named 'brow'" in err and len(err.strip().splitlines()) == 1
    assert main(["evolve", str(rig_dir), "--auto", "--target", "x.obj"]) == 2
    assert "--auto needs --line" in capsys.readouterr().err


def test_bench_material_on_a_rig(rig_dir, capsys):
    assert main(["bench", "material", str(rig_dir), "--line", "mouth", "--motions", "80", "--rbf-motions", "3",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("vertices", "line_points", "support", "motions_per_s", "rbf_motions_per_s"):
        assert key in out
    assert out["vertices"] == load_rig(rig_dir).mesh.n_vertices and out["motions_per_s"] > 0
    assert 0 < out["support"] <= out["vertices"]


@pytest.mark.slow
def test_bench_script_on_the_synthetic_head():
    proc = subprocess.run([sys.executable, str(ROOT / "bench" / "material.py"), "--motions", "100",
                           "--rbf-motions", "2"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["vertices"] >= 20000 and out["elasticity"] == 0.3 and out["motions_per_s"] > 0


def test_evolve_auto_perceptual_over_two_lines_with_genes_reports_the_floor(head_mesh, tmp_path, capsys):
    """Catches: --line L1,L2 not making one motion over both lines, the perceptual user not being the
    default, genes not evolving or not stored, and "floor" missing or above what the run reached
    (the floor is the best any genome of the form reaches, so no run may beat it by much)."""
    from evolution.synthetic import nearest_vertex
    from evolution.session import Session
    from evolution.space import MotionGenome

    ids = lambda pts: [nearest_vertex(head_mesh, p) for p in pts]  # noqa: E731
    lines = {"upper": (ids([(-0.5, -0.3, 0.6), (0.0, -0.25, 0.88), (0.5, -0.3, 0.6)]), False),
             "lower": (ids([(-0.5, -0.3, 0.6), (0.0, -0.42, 0.82), (0.5, -0.3, 0.6)]), False)}
    rig = write_rig(tmp_path / "rig", head_mesh, lines, symmetry=SYMMETRY)
    # a target that is not in the space: a smooth bump lifting the lower face
    v = head_mesh.vertices.astype(np.float64)
    bump = np.exp(-np.sum(((v - [0.0, -0.33, 0.8]) / [0.35, 0.2, 0.3]) ** 2, axis=1))
    target = tmp_path / "t.obj"
    write_obj(target, v + bump[:, None] * np.array([0.0, 0.06, 0.02]))
    argv = ["evolve", str(rig), "--auto", "--line", "upper,lower", "--genes", "--target", str(target),
            "--budget", "30", "--seed", "1", "--session", str(tmp_path / "s"), "--save", "m", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["user"] == "perceptual" and out["lines"] == ["upper", "lower"] and out["genes"]["sides"]
    assert 0.0 < out["floor"] < 1.0 and out["floor"] <= out["error_rel"] + 1e-3
    with Session(tmp_path / "s") as s:
        assert s.count() == 30 and s.meta()["line"] == "upper+lower"
        g = s.individual(1).genome
        assert isinstance(g, MotionGenome) and g.lines == ("upper", "lower") and g.genes is not None
    # the oracle on the same space: it beats rest, saves, and the export holds a motion over both lines
    argv = ["evolve", str(rig), "--auto", "--user", "oracle", "--line", "upper,lower", "--genes", "--target",
            str(target), "--budget", "30", "--session", str(tmp_path / "o"), "--save", "m", "--export",
            str(tmp_path / "m.glb"), "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["error_rel"] < 1.0 and out["saved"] == "m" and out["floor"] <= out["error_rel"] + 1e-9
    from runtime.library import read_library

    lib = read_library(tmp_path / "m.glb")
    assert list(lib.names) == ["m"]
    assert lib["m"].meta["lines"] == ["upper", "lower"]


def test_auto_json_prints_when_nothing_beats_rest_and_records_the_versions(rig_dir, head_mesh, tmp_path, capsys):
    """Bug caught: --auto --json --save --export printing no JSON (an export error instead) when no
    individual beat the rest pose; a batch run's individuals recorded without their line and material."""
    from evolution.session import Session

    v = head_mesh.vertices.astype(np.float64).copy()
    v[v[:, 2] < -0.5, 1] += 0.3  # the back of the head: no mouth motion reaches it
    write_obj(tmp_path / "back.obj", v, head_mesh.faces)
    argv = ["evolve", str(rig_dir), "--auto", "--user", "oracle", "--line", "mouth", "--target",
            str(tmp_path / "back.obj"), "--budget", "3", "--no-floor", "--save", "x", "--export",
            str(tmp_path / "x.glb"), "--session", str(tmp_path / "s"), "--json"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["rest"] is True and out["best"] is None and out["saved"] is None and out["export"] is None
    assert "no library written" in captured.err and not (tmp_path / "x.glb").exists()
    with Session(tmp_path / "s") as s:
        assert s.count() == 3 and s.unversioned() == []
        (line,) = s.individual(1).lines
        assert s.line_definition(line)["anchors"] == load_rig(rig_dir).lines["mouth"].anchors
        assert s.material_definition(s.individual(1).material)["genes"] is None
