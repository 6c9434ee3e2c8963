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
    argv = ["evolve", str(rig_dir), "--auto", "--line", "mouth", "--target", str(target), "--budget", "60",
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
