"""Scripted input for the studio: a JSON-lines file of events played as real input.

Each line is one object; blank lines and lines starting with ``#`` are skipped.
Positions are window pixels ``[x, y]`` (y down) or the id of a widget, which is
resolved to its centre in the frame before the event (every button, slider, cell
and main-point handle registers its rectangle; ``layout.json`` in the screenshot
directory lists them); ``"view@0.25,0.5"`` is the point at those fractions of the
widget's width and height. Either way the studio receives ordinary mouse and keyboard
events at window coordinates, so a script exercises exactly what a person's clicks do.

    {"click": "op.random"}                        left click on a widget
    {"click": [812, 240], "mods": ["ctrl"]}       Ctrl+click at a position ("button": "right")
    {"drag": ["point.1", {"by": [40, -25]}], "steps": 8}
    {"drag": [[900, 300], [960, 320]], "button": "left"}
    {"move": "view"}                              move the mouse only
    {"scroll": 2, "at": "view"}                   wheel (positive: away from the user)
    {"key": "z", "mods": ["ctrl"]}                press and release a key
    {"text": "smile_l"}                           type into the focused text field
    {"wait": 0.5}   {"frames": 10}                seconds / frames of doing nothing
    {"settle": 10}                                until every thumbnail is rendered (at most N s)
    {"screenshot": "grid.png", "crop": "grid"}    write a PNG (optionally one widget's rectangle)
    {"note": "anything"}                          printed to stdout, for logs
    {"resize": [1280, 720]}                       resize the window (then wait until it has that size)

When the script ends the studio writes ``final.png`` and quits.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import EvolutionError

__all__ = ["Event", "Player", "ScriptError", "load_script", "KINDS", "KEY_NAMES"]

KINDS = ("click", "drag", "move", "scroll", "key", "text", "wait", "frames", "settle", "screenshot", "note", "resize")
BUTTONS = {"left": 0, "right": 1, "middle": 2}
MODS = ("ctrl", "shift", "alt", "super")
KEY_NAMES = (
    [chr(c) for c in range(ord("a"), ord("z") + 1)] + [str(d) for d in range(10)]
    + ["enter", "escape", "space", "tab", "backspace", "delete", "left", "right", "up", "down", "home", "end",
       "page_up", "page_down"] + [f"f{i}" for i in range(1, 13)]
)


@dataclass
class Event:
    """One scripted event: its kind, its arguments, and where it came from (for messages)."""

    kind: str
    args: dict
    where: str
    expanded: list = field(default_factory=list, repr=False)

    def describe(self) -> str:
        return f"{self.where}: {json.dumps({self.kind: self.args.get(self.kind), **{k: v for k, v in self.args.items() if k != self.kind}})}"


def _target(value, where: str, what: str):
    if isinstance(value, str) and value:
        return value
    if isinstance(value, (list, tuple)) and len(value) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return [float(value[0]), float(value[1])]
    raise EvolutionError(f"{where}: {what} must be a widget id or [x, y] window pixels, got {value!r}")


def _check(kind: str, obj: dict, where: str) -> dict:
    args = dict(obj)
    value = obj[kind]
    extra = set(obj) - {kind, "mods", "button", "steps", "at", "crop", "double"}
    if extra:
        raise EvolutionError(f"{where}: unknown key(s) {sorted(extra)} in a {kind!r} event")
    mods = obj.get("mods", [])
    if not isinstance(mods, list) or any(m not in MODS for m in mods):
        raise EvolutionError(f"{where}: mods must be a list of {', '.join(MODS)}, got {mods!r}")
    button = obj.get("button", "left")
    if button not in BUTTONS:
        raise EvolutionError(f"{where}: button must be one of {', '.join(BUTTONS)}, got {button!r}")
    args["mods"], args["button"] = mods, button
    if kind in ("click", "move"):
        args[kind] = _target(value, where, kind)
    elif kind == "drag":
        if not isinstance(value, list) or len(value) != 2:
            raise EvolutionError(f"{where}: drag must be [from, to] (to may be {{\"by\": [dx, dy]}}), got {value!r}")
        start = _target(value[0], where, "drag start")
        end = value[1]
        if isinstance(end, dict):
            by = end.get("by")
            if set(end) != {"by"} or _target(by, where, "drag 'by'") is None or isinstance(by, str):
                raise EvolutionError(f"{where}: drag end {{\"by\": [dx, dy]}} needs two numbers, got {end!r}")
            end = {"by": [float(by[0]), float(by[1])]}
        else:
            end = _target(end, where, "drag end")
        steps = obj.get("steps", 8)
        if not isinstance(steps, int) or not 1 <= steps <= 1000:
            raise EvolutionError(f"{where}: steps must be an integer 1..1000, got {steps!r}")
        args[kind], args["steps"] = [start, end], steps
    elif kind == "scroll":
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise EvolutionError(f"{where}: scroll must be a number of wheel steps, got {value!r}")
        if "at" in obj:
            args["at"] = _target(obj["at"], where, "scroll 'at'")
    elif kind == "key":
        if value not in KEY_NAMES:
            raise EvolutionError(f"{where}: unknown key {value!r} (keys: a-z, 0-9, enter, escape, space, tab, "
                                 "backspace, delete, left, right, up, down, home, end, page_up, page_down, f1-f12)")
    elif kind in ("text", "note"):
        if not isinstance(value, str):
            raise EvolutionError(f"{where}: {kind} must be a string, got {value!r}")
    elif kind in ("wait", "settle"):
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not 0 <= value <= 3600:
            raise EvolutionError(f"{where}: {kind} must be seconds in [0, 3600], got {value!r}")
    elif kind == "frames":
        if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 100000:
            raise EvolutionError(f"{where}: frames must be an integer in [0, 100000], got {value!r}")
    elif kind == "resize":
        if (not isinstance(value, list) or len(value) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) and 320 <= v <= 8192 for v in value)):
            raise EvolutionError(f"{where}: resize must be [width, height], whole pixels in [320, 8192], got {value!r}")
    elif kind == "screenshot":
        if not isinstance(value, str) or not value.endswith(".png") or "/" in value or "\\" in value or value.startswith("."):
            raise EvolutionError(f"{where}: screenshot must be a file name ending in .png (no directories), got {value!r}")
        if "crop" in obj and not isinstance(obj["crop"], str):
            raise EvolutionError(f"{where}: crop must be a widget id, got {obj['crop']!r}")
    return args


def load_script(path: str | Path) -> list[Event]:
    """Parse and check a script; EvolutionError naming the file, the line and what was expected."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise EvolutionError(f"{path}: cannot read the script: {exc}") from None
    events = []
    for lineno, line in enumerate(text.splitlines(), 1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        where = f"{path}:{lineno}"
        try:
            obj = json.loads(stripped)
        except json.JSONDecodeError as exc:
            raise EvolutionError(f"{where}: not a JSON object: {exc.msg} (column {exc.colno})") from None
        except RecursionError:
            raise EvolutionError(f"{where}: the JSON is nested too deeply to parse") from None
        if not isinstance(obj, dict):
            raise EvolutionError(f"{where}: expected a JSON object such as {{\"click\": \"op.random\"}}, got {stripped[:60]!r}")
        kinds = [k for k in obj if k in KINDS]
        if len(kinds) != 1:
            raise EvolutionError(f"{where}: an event needs exactly one of {', '.join(KINDS)}; got keys {sorted(obj)}")
        events.append(Event(kinds[0], _check(kinds[0], obj, where), where))
    return events


class ScriptError(EvolutionError):
    """A script step that cannot be played (a widget that never appeared, …)."""


class Player:
    """Plays events as input, one step per UI frame.

    sink    : has mouse_pos(x, y), mouse_button(i, down), key(name, down), mods(names, down),
              wheel(dy), text(s), screenshot(name, crop) and settled() -> bool
    resolve : widget id → (x, y) window pixels of its centre in the last frame, or None
    """

    WAIT_FOR_WIDGET = 120  # frames a step waits for its widget to appear

    def __init__(self, events: list[Event], sink, resolve, *, clock=None, log=print):
        import collections
        import time

        self.events = events
        self.sink, self.resolve, self.log = sink, resolve, log
        self.clock = clock or time.monotonic
        self.index = 0
        self.steps: collections.deque = collections.deque()
        self.finished = not events
        self._waited = 0

    def _where(self, target, event: Event) -> tuple[float, float] | None:
        if isinstance(target, list):
            return float(target[0]), float(target[1])
        at = self.resolve(target)
        if at is None:
            self._waited += 1
            if self._waited > self.WAIT_FOR_WIDGET:
                raise ScriptError(f"{event.where}: no widget {target!r} on screen after {self.WAIT_FOR_WIDGET} frames")
            return None
        self._waited = 0
        return at

    def tick(self) -> None:
        """One frame: run the next step (a step that waits runs again next frame)."""
        while not self.finished:
            if not self.steps:
                if self.index >= len(self.events):
                    self.finished = True
                    return
                event = self.events[self.index]
                self.index += 1
                self.steps.extend(self._expand(event))
            done = self.steps[0]()
            if done is False:
                return
            self.steps.popleft()
            if done != "next":  # one step per frame, except bookkeeping steps
                return

    # ------------------------------------------------------------------ events → steps
    def _expand(self, ev: Event) -> list:
        a, sink = ev.args, self.sink
        state: dict = {}
        idle = lambda: True  # noqa: E731
        button = BUTTONS[a["button"]]

        def announce(**extra):
            def step():
                self.log(json.dumps({"script": ev.where, "event": ev.kind, **{k: v(state) if callable(v) else v
                                                                              for k, v in extra.items()}}))
                return "next"
            return step

        def move_to(target, key):
            def step():
                at = self._where(target, ev)
                if at is None:
                    return False
                state[key] = at
                sink.mouse_pos(*at)
                if a["mods"]:
                    sink.mods(a["mods"], True)
                return True
            return step

        if ev.kind in ("click", "move"):
            steps = [move_to(a[ev.kind], "at"), announce(at=lambda s: s["at"])]
            if ev.kind == "click":
                clicks = 2 if a.get("double") else 1
                for _ in range(clicks):
                    steps += [lambda: sink.mouse_button(button, True) or True,
                              lambda: sink.mouse_button(button, False) or True]
                steps += [lambda: (sink.mods(a["mods"], False) if a["mods"] else None) or True]
            return steps + [idle]
        if ev.kind == "drag":
            start, end = a["drag"]
            n = a["steps"]

            def moves():
                x0, y0 = state["at"]
                if isinstance(end, dict):
                    x1, y1 = x0 + end["by"][0], y0 + end["by"][1]
                else:
                    got = self._where(end, ev) if isinstance(end, str) else tuple(end)
                    if got is None:
                        return False
                    x1, y1 = got
                state["to"] = (x1, y1)
                for k in range(1, n + 1):
                    t = k / n
                    self.steps.insert(1 + (k - 1), (lambda p=(x0 + t * (x1 - x0), y0 + t * (y1 - y0)):
                                                     sink.mouse_pos(*p) or True))
                return "next"

            return [move_to(start, "at"), lambda: sink.mouse_button(button, True) or True, moves,
                    lambda: sink.mouse_button(button, False) or True,
                    lambda: (sink.mods(a["mods"], False) if a["mods"] else None) or True,
                    announce(at=lambda s: s["at"], to=lambda s: s["to"]), idle]
        if ev.kind == "scroll":
            steps = [move_to(a["at"], "at")] if "at" in a else []
            return steps + [lambda: sink.wheel(float(a["scroll"])) or True, announce(), idle]
        if ev.kind == "key":
            return [lambda: (sink.mods(a["mods"], True) if a["mods"] else None) or sink.key(a["key"], True) or True,
                    lambda: sink.key(a["key"], False) or (sink.mods(a["mods"], False) if a["mods"] else None) or True,
                    announce(), idle]
        if ev.kind == "text":
            return [lambda: sink.text(a["text"]) or True, announce(), idle]
        if ev.kind == "note":
            return [lambda: (sink.mark(a["note"]) if hasattr(sink, "mark") else None) or "next", announce(note=a["note"])]
        if ev.kind == "frames":
            return [idle] * a["frames"] + [announce()]
        if ev.kind == "wait":
            def wait():
                state.setdefault("until", self.clock() + float(a["wait"]))
                return self.clock() >= state["until"]
            return [wait, announce()]
        if ev.kind == "settle":
            def settle():
                state.setdefault("until", self.clock() + float(a["settle"]))
                return sink.settled() or self.clock() >= state["until"]
            return [settle, announce()]
        if ev.kind == "resize":
            size = tuple(a["resize"])

            def resized():
                if "until" not in state:
                    sink.resize(*size)
                    state["until"] = self.clock() + 10.0
                    return False
                if sink.size() == size:
                    return True
                if self.clock() >= state["until"]:
                    raise ScriptError(f"{ev.where}: the window did not become {size[0]}x{size[1]} in 10 s "
                                      f"(it is {sink.size()[0]}x{sink.size()[1]})")
                return False
            return [resized, announce(), idle]
        if ev.kind == "screenshot":
            return [lambda: sink.screenshot(a["screenshot"], a.get("crop")) or True, announce(file=a["screenshot"]),
                    idle]
        raise ScriptError(f"{ev.where}: cannot play a {ev.kind!r} event")  # load_script admits no other kind
