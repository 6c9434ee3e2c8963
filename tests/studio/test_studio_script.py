"""Scripts of input events: checked before a window opens, played as ordinary input, one step a frame."""

from __future__ import annotations

import json

import pytest

from evolution.errors import EvolutionError
from evolution.studio.script import Player, ScriptError, load_script


def _write(tmp_path, lines) -> str:
    p = tmp_path / "events.jsonl"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return str(p)


@pytest.mark.parametrize("line, message", [
    ('{"click": "op.random"', "events.jsonl:2: not a JSON object"),
    ('{"clik": [1, 2]}', "events.jsonl:2: an event needs exactly one of"),
    ('{"click": [1, "a"]}', "events.jsonl:2: click must be a widget id or [x, y]"),
    ('{"key": "ctrl"}', "events.jsonl:2: unknown key 'ctrl'"),
    ('{"click": "op.mate", "mods": ["hyper"]}', "events.jsonl:2: mods must be a list of ctrl"),
    ('{"screenshot": "../x.png"}', "events.jsonl:2: screenshot must be a file name"),
    ('{"drag": [[1, 2]]}', "events.jsonl:2: drag must be [from, to]"),
    ('{"wait": -1}', "events.jsonl:2: wait must be seconds"),
    ('{"resize": [1280]}', "events.jsonl:2: resize must be [width, height]"),
    ('{"resize": [100, 720]}', "events.jsonl:2: resize must be [width, height], whole pixels in [320, 8192]"),
    ('{"click": "x", "colour": 1}', "events.jsonl:2: unknown key(s) ['colour']"),
])
def test_bad_scripts_name_the_file_line_and_what_was_expected(tmp_path, line, message):
    """Bug caught: a typo in a script found only after the window opened (or silently skipped)."""
    with pytest.raises(EvolutionError) as exc:
        load_script(_write(tmp_path, ["# a comment", line]))
    assert message in str(exc.value)


class _Sink:
    def __init__(self):
        self.log = []

    def mouse_pos(self, x, y):
        self.log.append(("pos", round(x, 3), round(y, 3)))

    def mouse_button(self, i, down):
        self.log.append(("button", i, down))

    def key(self, name, down):
        self.log.append(("key", name, down))

    def mods(self, names, down):
        self.log.append(("mods", tuple(names), down))

    def wheel(self, dy):
        self.log.append(("wheel", dy))

    def text(self, s):
        self.log.append(("text", s))

    def screenshot(self, name, crop):
        self.log.append(("shot", name, crop))

    def settled(self):
        return True


def _centre(rects):
    """The studio's resolver: a widget's rectangle (x0, y0, x1, y1) → its centre, or None."""
    def resolve(widget):
        r = rects.get(widget)
        return None if r is None else ((r[0] + r[2]) / 2, (r[1] + r[3]) / 2)
    return resolve


def _play(events, rects, frames=200):
    sink, printed = _Sink(), []
    player = Player(events, sink, _centre(rects), log=printed.append)
    per_frame = []
    for _ in range(frames):
        before = len(sink.log)
        player.tick()
        per_frame.append(sink.log[before:])
        if player.finished:
            break
    return sink.log, per_frame, [json.loads(p) for p in printed], player


def test_a_ctrl_click_on_a_widget_is_move_press_release_over_frames(tmp_path):
    """Bug caught: press and release in one frame (ImGui sees no click) or a click at the wrong place."""
    events = load_script(_write(tmp_path, ['{"click": "grid.1", "mods": ["ctrl"]}', '{"key": "z", "mods": ["ctrl"]}']))
    log, frames, printed, player = _play(events, {"grid.1": (100, 200, 140, 260)})
    assert log == [("pos", 120, 230), ("mods", ("ctrl",), True), ("button", 0, True), ("button", 0, False),
                   ("mods", ("ctrl",), False), ("mods", ("ctrl",), True), ("key", "z", True), ("key", "z", False),
                   ("mods", ("ctrl",), False)]
    downs = [i for i, f in enumerate(frames) if ("button", 0, True) in f]
    ups = [i for i, f in enumerate(frames) if ("button", 0, False) in f]
    assert len(downs) == len(ups) == 1 and ups[0] > downs[0] > 0
    assert printed[0]["at"] == [120.0, 230.0] and player.finished


def test_a_drag_by_an_offset_moves_in_steps_between_press_and_release(tmp_path):
    """Bug caught: a drag whose pointer jumps (no intermediate moves) or ends off by its offset."""
    events = load_script(_write(tmp_path, ['{"drag": ["point.1", {"by": [40, -20]}], "steps": 4}']))
    log, _, printed, _ = _play(events, {"point.1": (10, 10, 20, 20)})
    assert log[0] == ("pos", 15, 15) and log[1] == ("button", 0, True)
    assert log[2:6] == [("pos", 25, 10), ("pos", 35, 5), ("pos", 45, 0), ("pos", 55, -5)]
    assert log[6] == ("button", 0, False)
    assert printed[0]["to"] == [55, -5]


def test_a_widget_that_never_appears_fails_with_the_scripts_line(tmp_path):
    """Bug caught: a script waiting forever for a button that is not there."""
    events = load_script(_write(tmp_path, ['{"frames": 1}', '{"click": "op.nothing"}']))
    with pytest.raises(ScriptError, match=r"events.jsonl:2: no widget 'op.nothing'"):
        _play(events, {}, frames=500)


def test_a_widget_that_appears_later_is_waited_for(tmp_path):
    """Bug caught: a click on a popup item that is drawn one frame after the popup opens failing."""
    events = load_script(_write(tmp_path, ['{"click": "line.brow"}']))
    sink, rects = _Sink(), {}
    player = Player(events, sink, _centre(rects), log=lambda s: None)
    for _ in range(5):
        player.tick()
    assert sink.log == []
    rects["line.brow"] = (0, 0, 10, 10)
    for _ in range(10):
        player.tick()
    assert sink.log[:3] == [("pos", 5, 5), ("button", 0, True), ("button", 0, False)]
