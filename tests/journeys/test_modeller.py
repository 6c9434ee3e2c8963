"""The modeller's journey (issue 20): a head of several pieces, from a bare mesh to a performed library, in the
studio — as real `mimesys` processes: the studio played from scripts under the test display (clicks, drags,
keys at window coordinates), the CLI for export, merge and render. What is read back is what a modeller
sees: the studio's log and layout.json, rig.toml, the library files, the rendered positions.

The steps: pick a lid line on the mesh (the lashes over it hidden), evolve a blink with a drag at t = 0.5
(the handle moves, the camera does not), mirror it onto the other lid, redefine the lid line and reopen the
old session (it opens, the old blink exports byte for byte), evolve a jaw over two lines with a material
gene, merge the libraries and perform them with `render --weights`.

To come with the bound pieces (issue 20, point 1): in the rendered blink the lashes follow the lid and the
eyeball stays still; the lid never crosses the eyeball. This head's pieces are not bound yet.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tests.journeys.journey import ROOT, mimesys
from tests.piecehead import CHIN, LID_L, LID_L_LOW, LIP_LOWER, piece_head, write_piece_rig

pytestmark = [pytest.mark.slow, pytest.mark.gl]


def _run(argv, cwd, display=None, timeout=300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if display:
        env["DISPLAY"] = display
    r = subprocess.run(mimesys() + [str(a) for a in argv], cwd=str(cwd), env=env, capture_output=True, text=True,
                       timeout=timeout)
    assert r.returncode == 0, f"mimesys {' '.join(map(str, argv))}: {r.stderr[-3000:]}"
    return r


class Studio:
    """`mimesys evolve RIG --session DIR --script ...` runs, one per script, as the modeller's sittings."""

    def __init__(self, rig: Path, work: Path, display: str):
        self.rig, self.work, self.display, self.n = rig, work, display, 0

    def play(self, session: str, events: list[dict]) -> tuple[list[dict], Path]:
        self.n += 1
        shots = self.work / f"sitting{self.n}"
        shots.mkdir()
        script = shots / "events.jsonl"
        script.write_text("".join(json.dumps(e) + "\n" for e in events))
        r = _run(["evolve", self.rig, "--session", self.work / session, "--script", script, "--screenshot-dir",
                  shots], self.work, self.display)
        log = [json.loads(x) for x in r.stdout.splitlines() if x.startswith("{")]
        assert not [e for e in log if "refused" in e], r.stdout[-3000:]
        return log, shots


def _layout(shots: Path, name: str) -> dict:
    return json.loads((shots / f"{name}.layout.json").read_text())


def _clicks(lay: dict, points, mesh) -> list[dict]:
    """Clicks on the skin vertices nearest `points`, through the view's camera in layout `lay`."""
    from evolution.studio.pick import project
    from runtime.render import Camera

    c = lay["camera"]
    cam = Camera(np.asarray(c["target"]), c["distance"], c["yaw"], c["pitch"], radius=0.5 * mesh.d_max)
    x0, y0, x1, y1 = lay["widgets"]["view"]
    skin = np.arange(2562)  # the head's skin comes first (tests.piecehead)
    ids = [int(skin[np.argmin(np.linalg.norm(mesh.vertices[skin] - np.asarray(p), axis=1))]) for p in points]
    px, _ = project(cam, (x0, y0, x1 - x0, y1 - y0), mesh.vertices[ids].astype(np.float64))
    return [{"click": [float(x), float(y)]} for x, y in px]


def test_the_modeller_evolves_mirrors_redefines_and_performs_a_head_of_several_pieces(tmp_path, display):
    from evolution.studio.pick import pieces
    from runtime.library import read_library
    from runtime.rig import load_rig

    mesh, _ = piece_head()
    rig = write_piece_rig(tmp_path / "head", {})  # the modeller's bare head: no lines yet
    labels = pieces(mesh)
    lashes = sorted({int(labels[i]) for i in piece_head()[1]["lashes_l"]} | {int(labels[i])
                                                                              for i in piece_head()[1]["lashes_r"]})
    studio = Studio(rig, tmp_path, display)

    # 1. pick a lid line on the mesh, the lashes over it hidden (a click on the lid would land on them)
    _, shots = studio.play("s", [{"click": "lines.edit"}, {"click": "frame.all"}, {"frames": 2},
                                 {"screenshot": "editor.png"}])
    at = _layout(shots, "editor")
    hide = [{"click": "pieces"}] + [{"click": f"piece.{k}"} for k in lashes]
    name = [{"click": "line.name"}, {"key": "a", "mods": ["ctrl"]}]
    log, shots = studio.play("s", [{"click": "lines.edit"}, {"click": "frame.all"}, {"frames": 2}, *hide,
                                   *name, {"text": "lid_l"}, *_clicks(at, LID_L, mesh), {"click": "line.save"},
                                   *[{"click": "lines.edit"}, *name, {"text": "lip_lower"},
                                     {"click": "line.clear"}, *_clicks(at, LIP_LOWER, mesh), {"click": "line.save"}],
                                   *[{"click": "lines.edit"}, *name, {"text": "chin"},
                                     {"click": "line.clear"}, *_clicks(at, CHIN, mesh), {"click": "line.save"}]])
    saved = [e for e in log if e.get("done") == "save line"]
    assert [e["line"] for e in saved] == ["lid_l", "lip_lower", "chin"]
    assert all(labels[a] == 0 for e in saved for a in e["anchors"])  # the lashes hidden: every anchor on skin
    assert load_rig(rig).lines["lid_l"].anchors == saved[0]["anchors"]

    # 2. a blink, corrected by a drag at t = 0.5: the handle follows the pointer, the camera stays
    half = [{"click": "time", "mods": ["ctrl"]}, {"key": "a", "mods": ["ctrl"]}, {"text": "0.5"}, {"key": "enter"},
            {"frames": 2}]
    log, shots = studio.play("s", [{"click": "line"}, {"click": "line.lid_l"}, {"click": "op.random"},
                                   {"settle": 30}, {"screenshot": "grid.png", "crop": "grid"}, {"click": "grid.0"},
                                   *half, {"screenshot": "before.png"},
                                   {"drag": ["point.1", {"by": [0, 28]}], "steps": 8},
                                   {"screenshot": "dragged.png"},
                                   {"click": "keep.name"}, {"key": "a", "mods": ["ctrl"]}, {"text": "blink_l"},
                                   {"click": "keep"}, {"click": "tab.kept"}, {"click": "kept.blink_l.mirror"},
                                   {"settle": 20}, {"screenshot": "mirror.png"}, {"click": "export"}])
    grab = next(e for e in log if "grab" in e)
    drag = next(e for e in log if e.get("event") == "drag")
    before, after = _layout(shots, "before"), _layout(shots, "dragged")
    assert grab["weight"] == pytest.approx(0.5) and after["camera"] == before["camera"]
    np.testing.assert_allclose(np.add(grab["handle"], np.subtract(drag["to"], drag["at"])), after["handles"]["1"],
                               atol=1.5)
    assert _layout(shots, "mirror")["lines"] == ["lid_r"] and "lid_r" in load_rig(rig).lines
    first_export = (rig / "motions.glb").read_bytes()
    assert read_library(rig / "motions.glb").names == ["blink_l", "blink_r"]
    assert load_rig(rig).library_path == (rig / "motions.glb").resolve()  # the first export became the library

    # 3. the lid line redefined (asked first: Replace); the old session still opens and exports the same bytes
    log, shots = studio.play("s", [{"click": "lines.edit"}, {"click": "frame.all"}, {"frames": 2}, *hide,
                                   {"click": "line.edit"}, {"click": "line.edit.lid_l"}, {"click": "line.clear"},
                                   *_clicks(at, LID_L_LOW, mesh), {"click": "line.save"}, {"frames": 2},
                                   {"screenshot": "asked.png"}, {"click": "line.replace"}])
    replaced = [e for e in log if e.get("done") == "save line"]
    assert len(replaced) == 1 and replaced[0]["replaced"] and replaced[0]["anchors"] != saved[0]["anchors"]
    _run(["evolve", rig, "--session", tmp_path / "s", "--export", tmp_path / "reopened.glb"], tmp_path)
    assert (tmp_path / "reopened.glb").read_bytes() == first_export

    # 4. a jaw over two lines with a material gene (the lower lip and the chin), in a session of its own
    log, shots = studio.play("jaw", [{"click": "line"}, {"click": "line.lip_lower"}, {"click": "line"},
                                     {"click": "line.chin", "mods": ["ctrl"]}, {"click": "line"},
                                     {"click": "genes.on"}, {"click": "op.random"}, {"click": "grid.3"},
                                     {"click": "gene.mu@0.95,0.5"}, {"screenshot": "jaw.png"},
                                     {"click": "keep.name"}, {"key": "a", "mods": ["ctrl"]}, {"text": "jaw_open"},
                                     {"click": "keep"}, {"click": "export.path"}, {"key": "a", "mods": ["ctrl"]},
                                     {"text": str(tmp_path / "jaw.glb")}, {"click": "export"}])
    assert [d for d in (e.get("done") for e in log) if d in ("random", "genes", "keep", "export")] == \
        ["random", "genes", "keep", "export"]
    jaw = read_library(tmp_path / "jaw.glb")["jaw_open"]
    assert jaw.meta["lines"] == ["lip_lower", "chin"] and jaw.meta["genome"]["genes"] is not None
    assert jaw.meta["operator"] == "genes" and jaw.meta["genome"]["genes"]["mu"] > 2.0

    # 5. merged into the rig's library, and performed from a weight timeline
    _run(["library", "merge", rig / "motions.glb", tmp_path / "jaw.glb", "-o", rig / "motions.glb"], tmp_path)
    lib = read_library(rig / "motions.glb")
    assert lib.names == ["blink_l", "blink_r", "jaw_open"]
    (tmp_path / "take.csv").write_text("time,blink_l,blink_r,jaw_open\n0,0,0,0\n0.5,0.5,0.5,1\n1,1,1,0\n")
    _run(["render", rig, "--weights", tmp_path / "take.csv", "--output", f"png://{tmp_path / 'frames'}/",
          "--positions", tmp_path / "pos.npz", "--fps", "10", "--blend", "cpu"], tmp_path)
    with np.load(tmp_path / "pos.npz") as z:
        positions = z["positions"]
    rest = mesh.vertices.astype(np.float64)
    n = mesh.n_vertices
    for frame, (b, j) in ((5, (0.5, 1.0)), (10, (1.0, 0.0))):
        expected = rest + lib["blink_l"].dense(n, b) + lib["blink_r"].dense(n, b) + lib["jaw_open"].dense(n, j)
        np.testing.assert_allclose(positions[frame], expected, atol=1e-5 * mesh.d_max)
    assert len(list((tmp_path / "frames").glob("*.png"))) == positions.shape[0]
