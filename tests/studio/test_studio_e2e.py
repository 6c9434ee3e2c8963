"""The studio end to end under a real X server (Xvfb): scripted clicks, the session and the export.

The Frog run is the issue's scenario: choose a line, random, select two, mate, mutate
with one main point locked, drag a main point, undo twice, redo once, keep, export —
then the session database and the exported library must hold exactly what those clicks
did (checked against the evolution core, not the studio), and the screenshots must show
nine different thumbnails and a 3D view. The kill -9 run (on a small synthetic head, for
speed) proves that what was committed before the kill is all there after it, and that
the studio opens on it again where it was.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from evolution.distances import line_distances
from evolution.genome import Genome
from evolution.lines import line_from_rig
from evolution.material import Material, MaterialParams
from evolution.session import Session
from runtime.library import read_library
from runtime.rig import load_rig

pytestmark = [pytest.mark.gl, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
CLI = "import sys; from runtime.cli import main; sys.exit(main(sys.argv[1:]))"


def _studio(args, display, **kw):
    env = dict(os.environ, DISPLAY=display)
    return subprocess.Popen([sys.executable, "-c", CLI, "evolve", *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _script(path: Path, events: list[dict]) -> Path:
    path.write_text("".join(json.dumps(e) + "\n" for e in events), encoding="utf-8")
    return path


def _events(stdout: str) -> list[dict]:
    return [json.loads(line) for line in stdout.splitlines() if line.startswith("{")]


def _crop(img: np.ndarray, rect) -> np.ndarray:
    x0, y0, x1, y1 = (int(round(v)) for v in rect)
    return img[y0:y1, x0:x1].astype(np.float64)


def test_a_scripted_session_on_the_frog_holds_exactly_what_the_clicks_did(tmp_path, display):
    """Bug caught: any click that does not reach the operation it names (or reaches another), a drag that
    does not follow the pointer, undo/redo off by one, a keep or export of the wrong individual."""
    rig = load_rig("frog")
    line = next(name for name, spec in rig.lines.items() if not spec.closed)  # whatever the Frog's lines are now
    shots, session_dir, library = tmp_path / "shots", tmp_path / "session", tmp_path / "evolved.glb"
    events = [
        {"click": "line"}, {"click": f"line.{line}"},
        {"click": "op.random"},
        {"key": "end"},  # pause at weight 1: every thumbnail shows its whole motion
        {"screenshot": "random.png"},
        {"click": "grid.0"}, {"click": "grid.1", "mods": ["ctrl"]}, {"click": "op.mate"},
        {"click": "grid.0"}, {"click": "lock.0"}, {"click": "op.mutate"},
        {"click": "grid.2"},
        {"drag": ["point.1", {"by": [36, -28]}], "steps": 8},
        {"screenshot": "dragged.png"},
        {"click": "undo"}, {"click": "undo"}, {"click": "redo"},
        {"click": "grid.3"},
        {"click": "keep.name"}, {"key": "a", "mods": ["ctrl"]}, {"text": "evolved_one"},
        {"click": "keep"}, {"click": "export"},
    ]
    proc = _studio([rig.directory, "--session", session_dir, "--export", library, "--script",
                    _script(tmp_path / "events.jsonl", events), "--screenshot-dir", shots], display)
    out, err = proc.communicate(timeout=240)
    assert proc.returncode == 0, err[-3000:]
    log = _events(out)
    assert [e["done"] for e in log if "done" in e] == [f"line {line}", "random", "mate", "mutate", "drag", "undo",
                                                       "undo", "redo", "keep", "export"], out[-2000:]
    assert not [e for e in log if "refused" in e]

    with Session(session_dir) as s:
        hist = s.history()
        assert [(k, u) for _, k, u in hist] == [("random", False), ("mate", False), ("mutate", False),
                                                 ("drag", True), ("save", False)]
        inds = [s.individual(i) for i in range(1, s.count() + 1)]
        assert s.count() == 28
        rnd, mated, mutants, dragged = inds[0:9], inds[9:18], inds[18:27], inds[27]
        assert all(i.operator == "random" and i.parents == () and i.genome.line == line for i in rnd)
        assert all(i.operator == "mate" and i.parents == (rnd[0].id, rnd[1].id) for i in mated)
        parent = mated[0]
        assert all(i.operator == "mutate" and i.parents == (parent.id,) for i in mutants)
        assert all(i.genome.paths[0] == parent.genome.paths[0] for i in mutants)  # point 0 was locked
        assert all(i.genome.paths[1] != parent.genome.paths[1] for i in mutants)
        assert dragged.operator == "drag" and dragged.parents == (mutants[2].id,)
        moved = [k for k, (a, b) in enumerate(zip(dragged.genome.paths, mutants[2].genome.paths)) if a != b]
        assert moved == [1]
        assert s.descendants == [m.id for m in mutants]  # the drag is undone, the mutation redone
        assert s.saved() == {"evolved_one": mutants[3].id}
        kept = mutants[3].genome

    lib = read_library(library)
    assert lib.names == ["evolved_one"]
    material = Material(rig.mesh, line_from_rig(rig, line), line_distances(rig.mesh, line_from_rig(rig, line)),
                        MaterialParams.of(rig.material))
    expected = material.motion(Genome(line, kept.paths, kept.samples))  # the paper's material on that line
    np.testing.assert_array_equal(lib["evolved_one"].indices, expected.indices)
    np.testing.assert_allclose(lib["evolved_one"].offsets, expected.offsets, atol=1e-6)

    # the dragged main point ended under the pointer: the genome moved it exactly where it was let go
    drag = next(e for e in log if e.get("event") == "drag")
    after = json.loads((shots / "dragged.layout.json").read_text())
    x0, y0, x1, y1 = after["widgets"]["point.1"]
    assert abs((x0 + x1) / 2 - drag["to"][0]) < 2.0 and abs((y0 + y1) / 2 - drag["to"][1]) < 2.0
    assert np.hypot(drag["to"][0] - drag["at"][0], drag["to"][1] - drag["at"][1]) > 40

    # screenshots: nine different, non-blank thumbnails and a 3D view
    layout = json.loads((shots / "random.layout.json").read_text())
    img = np.asarray(Image.open(shots / "random.png").convert("RGB"))
    cells = [_crop(img, layout["widgets"][f"grid.{c}"]) for c in range(9)]
    assert all(c.std() > 10 for c in cells)
    diffs = [np.abs(cells[a] - cells[b]).mean() for a in range(9) for b in range(a + 1, 9)]
    assert min(diffs) > 0.05, diffs  # every pair differs
    view = _crop(np.asarray(Image.open(shots / "dragged.png").convert("RGB")), after["widgets"]["view"])
    assert view.std() > 10 and (shots / "final.png").is_file()


def test_kill_9_loses_nothing_committed_and_the_studio_resumes_there(tmp_path, display, head_rig):
    """Bug caught: an action acknowledged on screen but not committed, or a session that cannot be reopened
    (or reopens elsewhere) after the studio is killed."""
    session_dir = tmp_path / "session"
    events = [{"click": "op.random"}, {"click": "pin.0"}, {"click": "op.mutate"}, {"note": "all committed"},
              {"wait": 300}]
    proc = _studio([head_rig, "--session", session_dir, "--script", _script(tmp_path / "a.jsonl", events),
                    "--screenshot-dir", tmp_path / "a"], display)
    seen = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        if '"note": "all committed"' in line:
            break
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, "".join(seen)
    done = [e["done"] for e in _events("".join(seen)) if "done" in e]
    assert done == ["random", "pin", "mutate"]

    with Session(session_dir) as s:
        assert [(k, u) for _, k, u in s.history()] == [("random", False), ("adopt", False), ("mutate", False)]
        first = list(range(1, 10))
        assert s.population == [1] and s.count() == 17
        mutants = s.descendants
        assert len(mutants) == 8 and all(s.individual(i).parents == (1,) for i in mutants)

    again = [{"screenshot": "resumed.png"}, {"click": "undo"}]
    proc = _studio([head_rig, "--session", session_dir, "--script", _script(tmp_path / "b.jsonl", again),
                    "--screenshot-dir", tmp_path / "b"], display)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-3000:]
    resumed = json.loads((tmp_path / "b" / "resumed.layout.json").read_text())
    assert resumed["grid"] == [1] + mutants and resumed["line"] == "mouth"
    final = json.loads((tmp_path / "b" / "layout.json").read_text())
    assert final["grid"] == first  # the undo took the mutation back: the pin and the random ones
    with Session(session_dir) as s:
        assert [u for _, _, u in s.history()] == [False, False, True]


def test_a_line_clicked_on_the_mesh_is_saved_into_rig_toml_and_evolves(tmp_path, display, head_rig):
    """Bug caught: anchors picked off the clicked spot (a flipped ray), a line not written to rig.toml, or
    the new line not usable until a restart."""
    from runtime.render import Camera

    events = [{"click": "lines.edit"},
              {"click": "line.name"}, {"key": "a", "mods": ["ctrl"]}, {"text": "brow"},
              {"click": "view@0.40,0.35"}, {"click": "view@0.50,0.32"}, {"click": "view@0.60,0.35"},
              {"click": "line.save"}, {"click": "op.random"}]
    proc = _studio([head_rig, "--session", tmp_path / "session", "--script", _script(tmp_path / "e.jsonl", events),
                    "--screenshot-dir", tmp_path / "shots"], display)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-3000:]
    log = _events(out)
    saved = next(e for e in log if e.get("done") == "save line")
    rig = load_rig(head_rig)
    assert rig.lines["brow"].anchors == saved["anchors"] and len(set(saved["anchors"])) == 3
    assert line_from_rig(rig, "brow").n >= 3
    # each anchor lies under its click: project it with the view's camera (the renderer's framing)
    layout = json.loads((tmp_path / "shots" / "layout.json").read_text())
    x0, y0, x1, y1 = layout["widgets"]["view"]
    w, h = x1 - x0, y1 - y0
    cam = Camera.fitting(rig.mesh.vertices, aspect=w / h)
    clip_from_world = cam.projection(w / h).astype(np.float64) @ cam.view().astype(np.float64)
    clicks = [e["at"] for e in log if e.get("event") == "click"][2:5]
    for anchor, (cx, cy) in zip(saved["anchors"], clicks):
        p = clip_from_world @ np.append(rig.mesh.vertices[anchor].astype(np.float64), 1.0)
        sx, sy = x0 + (p[0] / p[3] + 1) * w / 2, y0 + (1 - p[1] / p[3]) * h / 2
        assert np.hypot(sx - cx, sy - cy) < 20, (anchor, (sx, sy), (cx, cy))
    with Session(tmp_path / "session") as s:
        assert s.count() == 9 and {s.individual(i).genome.line for i in s.descendants} == {"brow"}


def test_an_empty_script_opens_draws_shoots_and_quits(tmp_path, display, head_rig):
    """Bug caught: a scripted run that never ends (or ends before the first picture) when there is nothing
    to play."""
    proc = _studio([head_rig, "--session", tmp_path / "session", "--script", _script(tmp_path / "e.jsonl", []),
                    "--screenshot-dir", tmp_path / "shots"], display)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-3000:]
    img = np.asarray(Image.open(tmp_path / "shots" / "final.png").convert("RGB")).astype(np.float64)
    layout = json.loads((tmp_path / "shots" / "layout.json").read_text())
    assert img.shape[:2] == (layout["window"][1], layout["window"][0])
    assert _crop(img, layout["widgets"]["view"]).std() > 10  # the head is drawn, not a blank view
    with Session(tmp_path / "session") as s:
        assert s.count() == 0 and s.history() == []
