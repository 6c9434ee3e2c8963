"""The 3D view under a real X server: what is drawn is what is grabbed, at the time shown; the camera moves
only when asked (orbit, pan), never because a handle was grabbed or an anchor clicked."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from evolution.session import Session
from evolution.studio.pick import pieces, project
from runtime.render import Camera
from runtime.rig import load_rig
from tests.studio.scripted import done, layout, refused, run_studio

pytestmark = [pytest.mark.gl, pytest.mark.slow]

LID = [{"click": "line"}, {"click": "line.lid_l"}]


def _camera(lay: dict) -> Camera:
    c = lay["camera"]
    return Camera(target=np.asarray(c["target"]), distance=c["distance"], yaw=c["yaw"], pitch=c["pitch"],
                  radius=0.5 * _D_MAX[0])


_D_MAX = [1.0]


def _rect(lay: dict):
    x0, y0, x1, y1 = lay["widgets"]["view"]
    return (x0, y0, x1 - x0, y1 - y0)


def _handles(rig_dir, session_dir, lay: dict) -> np.ndarray:
    """(k, 2) where the focused individual's main points are at the layout's shown weight, on screen."""
    from evolution.studio.model import Studio, session_meta

    rig = load_rig(rig_dir)
    _D_MAX[0] = rig.mesh.d_max
    with Session(session_dir, meta=session_meta(rig)) as s:
        studio = Studio(rig, s)
        m = studio.motions([lay["focus"]])[0]
        pts = studio.shapes_of(m).points(m, studio.work(lay["focus"]).space.slots, lay["shown_weight"])
    return project(_camera(lay), _rect(lay), pts)[0]


def _most_moving_cell(rig_dir, tmp_path, point: int) -> int:
    """The grid cell of the studio's first random generation (seed 0) whose main point `point` moves most."""
    from evolution.studio.model import Studio, session_meta

    rig = load_rig(rig_dir)
    with Session(tmp_path / "scratch", meta=session_meta(rig)) as s:
        studio = Studio(rig, s)
        studio.set_line("lid_l")
        ids = studio.random()
        ends = [np.linalg.norm(studio.work(i).space.main_ends(studio.individual(i).genome)[point]) for i in ids]
    return int(np.argmax(ends))


def test_a_handle_grabbed_while_playing_moves_with_the_pointer_and_the_camera_stays(piece_rig, tmp_path, display):
    """Bug caught (issue 20): the line and handles drawn at t = 1 whatever the time shown (the overlay
    unpacked the view rect into the weight) while clicks were tested at the shown time — during the default
    play a click on a cyan handle missed it and orbited the view."""
    cell = _most_moving_cell(piece_rig, tmp_path, 2)
    events = LID + [{"click": "op.random"}, {"settle": 30}, {"screenshot": "grid.png", "crop": "grid"},
                    {"click": f"grid.{cell}"},
                    # play from 0.3: a scripted run's clock steps 1/60 s a frame, so the view shows the same
                    # in-between weight whatever the load (it once reached the rest, 0, on a loaded CI machine)
                    {"click": "time", "mods": ["ctrl"]}, {"key": "a", "mods": ["ctrl"]}, {"text": "0.3"},
                    {"key": "enter"}, {"click": "play"}, {"frames": 8}, {"screenshot": "before.png"},
                    {"drag": ["point.2", {"by": [34, -26]}], "steps": 8}, {"screenshot": "dragged.png"}]
    run = run_studio(piece_rig, tmp_path / "s", events, tmp_path / "shots", display)
    assert done(run["log"])[-1] == "drag" and not refused(run["log"]), run["out"][-2000:]
    before, after = layout(run["shots"], "before"), layout(run["shots"], "dragged")
    assert 0.3 < before["time"] < 0.7 and 0.2 < before["shown_weight"] < 0.8, before  # playing on from 0.3
    drawn = np.array([before["handles"][str(k)] for k in range(len(before["handles"]))])
    np.testing.assert_allclose(drawn, _handles(piece_rig, tmp_path / "s", before), atol=1.0)  # at the shown time
    assert before["camera"] == after["camera"]  # grabbing a handle never orbits
    grab = next(e for e in run["log"] if "grab" in e)
    drag = next(e for e in run["log"] if e.get("event") == "drag")
    assert grab["grab"] == 2 and 0.1 <= grab["weight"] <= 1.0
    assert after["shown_weight"] == grab["weight"] and after["time"] == grab["weight"]  # paused where grabbed
    moved = np.subtract(drag["to"], drag["at"])
    np.testing.assert_allclose(np.add(grab["handle"], moved), after["handles"]["2"], atol=1.5)
    with Session(tmp_path / "s") as s:
        ind = s.individual(after["focus"])
        assert ind.operator == "drag" and ind.params["weight"] == grab["weight"] and ind.params["point"] == 2
    img = np.asarray(Image.open(run["shots"] / "grid.png").convert("RGB")).astype(float)
    assert img.std() > 10


def test_a_drag_at_half_time_moves_the_end_twice_as_far(piece_rig, tmp_path, display):
    """Bug caught: a drag at t = 0.5 that jumps the view to t = 1 (the picture the user aimed at is gone),
    or moves the end by the pointer's move (the shown point then lags the pointer by half)."""
    events = LID + [{"click": "op.random"}, {"click": "grid.4"},
                    {"click": "time", "mods": ["ctrl"]}, {"key": "a", "mods": ["ctrl"]}, {"text": "0.5"},
                    {"key": "enter"}, {"frames": 3}, {"screenshot": "half.png"},
                    {"drag": ["point.0", {"by": [-28, 30]}], "steps": 6}, {"screenshot": "dragged.png"}]
    run = run_studio(piece_rig, tmp_path / "s", events, tmp_path / "shots", display)
    half, after = layout(run["shots"], "half"), layout(run["shots"], "dragged")
    assert half["time"] == pytest.approx(0.5) and half["shown_weight"] == pytest.approx(0.5)
    grab = next(e for e in run["log"] if "grab" in e)
    assert grab["weight"] == pytest.approx(0.5) and after["camera"] == half["camera"]
    drag = next(e for e in run["log"] if e.get("event") == "drag")
    moved = np.subtract(drag["to"], drag["at"])
    np.testing.assert_allclose(np.add(grab["handle"], moved), after["handles"]["0"], atol=1.5)
    # at weight 1 the end moved twice the pointer's move (as seen from the same camera)
    rig = load_rig(piece_rig)
    _D_MAX[0] = rig.mesh.d_max
    from evolution.studio.model import Studio, session_meta

    with Session(tmp_path / "s", meta=session_meta(rig)) as s:
        studio = Studio(rig, s)
        new = after["focus"]
        old = studio.individual(new).parents[0]
        ends = []
        for ident in (old, new):
            m = studio.motions([ident])[0]
            ends.append(studio.shapes_of(m).points(m, studio.work(ident).space.slots[[0]], 1.0)[0])
    cam, rect = _camera(after), _rect(after)
    (a, b), _ = project(cam, rect, np.stack(ends))
    np.testing.assert_allclose(b - a, 2.0 * moved, atol=2.0)


def test_the_line_editor_edits_only_on_a_click_and_hidden_pieces_are_not_picked(piece_rig, tmp_path, display):
    """Bug caught: a right-drag (orbit) in the line editor deleting the last anchor; a pan that orbits; a
    click over a lash strip picking a lash vertex although the lashes are hidden."""
    rig = load_rig(piece_rig)
    mesh = rig.mesh
    label = pieces(mesh)
    first = run_studio(piece_rig, tmp_path / "s", [{"click": "lines.edit"}, {"click": "frame.all"}, {"frames": 2},
                                                   {"screenshot": "edit.png"}], tmp_path / "a", display)
    lay = layout(first["shots"], "edit")
    _D_MAX[0] = mesh.d_max
    cam, rect = _camera(lay), _rect(lay)
    # the middle of the right lash strip (a piece of its own, in front of the skin)
    from tests.piecehead import piece_head

    lash = piece_head()[1]["lashes_r"]
    face = next(f for f in mesh.faces if set(f.tolist()) <= set(lash.tolist()))
    ex, ey = project(cam, rect, mesh.vertices[face].astype(np.float64).mean(0)[None])[0][0]
    events = [{"click": "lines.edit"},
              {"click": "view@0.45,0.7"}, {"click": "view@0.55,0.7"}, {"screenshot": "two.png"},
              {"drag": ["view@0.5,0.5", {"by": [80, 10]}], "button": "right", "steps": 6},
              {"screenshot": "orbited.png"},
              {"drag": ["view@0.5,0.5", {"by": [40, 30]}], "button": "middle", "steps": 6},
              {"screenshot": "panned.png"},
              {"click": "view@0.5,0.5", "button": "right"}, {"screenshot": "removed.png"},
              {"click": "frame.all"}, {"frames": 2},
              {"click": [float(ex), float(ey)]}, {"screenshot": "on_lash.png"},
              {"click": "pieces"}, {"click": f"piece.{int(label[lash[0]])}"},
              {"click": [float(ex), float(ey)]}, {"screenshot": "through.png"}]
    run = run_studio(piece_rig, tmp_path / "s", events, tmp_path / "b", display)
    two, orbited, panned, removed = (layout(run["shots"], n) for n in ("two", "orbited", "panned", "removed"))
    assert len(two["anchors"]) == 2 and orbited["anchors"] == two["anchors"]  # the right-drag edited nothing
    assert orbited["camera"]["yaw"] != two["camera"]["yaw"]
    assert panned["camera"]["yaw"] == orbited["camera"]["yaw"] and panned["camera"]["pitch"] == orbited["camera"]["pitch"]
    assert panned["camera"]["target"] != orbited["camera"]["target"]
    assert removed["anchors"] == two["anchors"][:1]  # a right click (no drag) takes the last one back
    on_lash, through = layout(run["shots"], "on_lash"), layout(run["shots"], "through")
    assert label[on_lash["anchors"][-1]] == label[lash[0]] != 0  # shown: the click picks the lash
    assert through["hidden"] == [int(label[lash[0]])] and label[through["anchors"][-1]] == 0  # hidden: the skin


def test_kept_motions_rename_mirror_delete_and_become_an_expression(piece_rig, tmp_path, display):
    """Bug caught: the kept list's buttons not reaching the session (rename, delete, mirror), the keep-name
    field keeping the previous line's name, or the expression not written where perform reads it."""
    events = LID + [{"click": "op.random"}, {"click": "grid.1"},
                    {"click": "keep.name"}, {"key": "a", "mods": ["ctrl"]}, {"text": "lid"}, {"click": "keep"},
                    {"click": "grid.5"}, {"click": "keep"}, {"click": "tab.kept"},
                    {"click": "kept.lid.name"}, {"key": "a", "mods": ["ctrl"]}, {"text": "blink_l"},
                    {"key": "enter"}, {"frames": 2},
                    {"click": "kept.blink_l.mirror"}, {"settle": 20}, {"screenshot": "mirror.png"},
                    {"click": "kept.lid_l_1.delete"},
                    {"click": "kept.blink_l.weight", "mods": ["ctrl"]}, {"key": "a", "mods": ["ctrl"]}, {"text": "1"},
                    {"key": "enter"},
                    {"click": "kept.blink_r.weight", "mods": ["ctrl"]}, {"key": "a", "mods": ["ctrl"]}, {"text": "1"},
                    {"key": "enter"},
                    {"frames": 3}, {"screenshot": "both.png"},
                    {"click": "kept.blink_r.weight", "mods": ["ctrl"]}, {"key": "a", "mods": ["ctrl"]}, {"text": "0"},
                    {"key": "enter"}, {"frames": 3}, {"screenshot": "left.png"},
                    {"click": "kept.blink_r.weight", "mods": ["ctrl"]}, {"key": "a", "mods": ["ctrl"]}, {"text": "1"},
                    {"key": "enter"},
                    {"click": "expr.name"}, {"key": "a", "mods": ["ctrl"]}, {"text": "blink"}, {"click": "expr.save"},
                    {"click": "line"}, {"click": "line.chin"}, {"frames": 2}, {"screenshot": "chin.png"}]
    run = run_studio(piece_rig, tmp_path / "s", events, tmp_path / "shots", display)
    assert not refused(run["log"]), run["out"][-3000:]
    assert [d for d in done(run["log"]) if d in ("keep", "rename", "mirror", "delete", "expression")] == \
        ["keep", "keep", "rename", "mirror", "delete", "expression"]
    with Session(tmp_path / "s") as s:
        kept = s.saved()
        assert set(kept) == {"blink_l", "blink_r"} and s.individual(kept["blink_r"]).operator == "mirror"
    mirror = layout(run["shots"], "mirror")
    assert mirror["lines"] == ["lid_r"] and mirror["focus"] == kept["blink_r"]
    text = (piece_rig / "mapping.toml").read_text()
    assert 'name = "blink"' in text and "blink_l = 1.0" in text and "blink_r = 1.0" in text
    assert load_rig(piece_rig).mapping_path == (piece_rig / "mapping.toml").resolve()
    assert layout(run["shots"], "chin")["keep_name"] == "chin_1"
    x0, y0, x1, y1 = (int(v) for v in layout(run["shots"], "both")["widgets"]["view"])
    both, left = (np.asarray(Image.open(run["shots"] / f"{n}.png").convert("RGB")).astype(float)[y0:y1, x0:x1]
                  for n in ("both", "left"))
    assert both.std() > 10 and np.abs(both - left).mean() > 0.05  # the sliders blend the kept motions
