"""The studio window's one state object, and the few helpers every panel uses.

After imgui_bundle's ``demo_docking.py``: the window keeps one `AppState` and each window is a
function ``gui_x(state)`` (``panels``, ``keptpanel``, ``viewport``) that reads and changes it —
no attributes shared across mixins. The GL objects (`GL`) are made once the window exists
(the runner's ``post_init``) and released before it goes (``before_exit``). Shortcuts hang on
their buttons (`button`: ``set_next_item_shortcut``), so a key does exactly what its button
does, and only while the button is there and enabled.

Every widget registers its rectangle under a stable id (`reg`: ``op.random``, ``grid.3``,
``point.1``, …) so a script (``script.py``) can click it through ordinary input events;
``layout.json`` in the screenshot directory lists them.
"""

from __future__ import annotations

import json
import time
from collections import OrderedDict
from dataclasses import dataclass, field

from ..errors import EvolutionError

__all__ = ["AppState", "GL", "Editor", "Drag", "reg", "do", "button", "chord", "GENERATING"]

GENERATING = ("random", "mutate", "mate", "drag", "genes", "mirror")  # operations that fill the grid anew


@dataclass
class GL:
    """GL objects of the window (made in post_init, released in before_exit)."""

    ctx: object = None
    screen: object = None
    thumbs: object = None
    view: object = None
    pictures: object = None  # pictures.Pictures: the thumbnails and views, copied into the window


@dataclass
class Editor:
    """The line editor: the line being picked or edited."""

    on: bool = False
    name: str = "new_line"
    anchors: list[int] = field(default_factory=list)
    closed: bool = False
    line: object = None  # the traced ActiveLine, or None
    editing: str | None = None  # the rig line loaded for editing
    confirm: str | None = None  # a save that would replace this line: asks first
    hidden: set[int] = field(default_factory=set)  # pieces (connected components) hidden while picking


@dataclass
class Drag:
    """A main point being dragged: at weight `weight`, from `start` (pixels), its shown position `at`."""

    ident: int
    point: int
    start: tuple[float, float]
    at: object
    weight: float
    work: object
    motion: object = None
    delta: object = None
    pixels: tuple[float, float] = (0.0, 0.0)


@dataclass
class AppState:
    """Everything the studio window shows and changes (the `Studio` model holds the evolution)."""

    studio: object
    export_path: str
    log: object
    status: str = ""
    # time and view
    play: bool = True
    phase: float = 0.0
    time: float = 1.0
    shown_weight: float = 1.0  # the weight the view drew last frame (what a click picks on)
    wireframe: bool = False
    tinted: bool = True
    compare: str = "off"  # off | rest | individual
    compare_with: int | None = None
    preview: str | None = None  # a library motion shown with the focused one
    preview_weight: float = 1.0
    handles: dict = field(default_factory=dict)  # slot → (x, y) where the view drew it last frame
    overlays: OrderedDict = field(default_factory=OrderedDict)  # the view's overlays projected (viewport._overlay_of)
    handles_weight: float = 1.0  # the weight they were drawn at
    drawn: list = field(default_factory=list)  # (weight, handles) of the last frames drawn, newest last
    press: int = -1  # the mouse button that went down on the view
    view_rect: tuple = (0.0, 0.0, 1.0, 1.0)  # where the left picture of the view is (x, y, w, h)
    drag: Drag | None = None
    pan: bool = False  # the last view drag was a pan
    # kept motions
    keep_name: str = "motion_1"
    keep_for: tuple = ()  # the lines keep_name was proposed for (a new line proposes a new name)
    sliding: dict = field(default_factory=dict)  # gene → a slider's value while it is held
    kept_weights: dict = field(default_factory=dict)  # name → weight in the preview of kept motions
    renaming: dict = field(default_factory=dict)  # name → the text of its rename field
    expression_name: str = "expression_1"
    lower_tab: str = "kept"
    editor: Editor = field(default_factory=Editor)
    gl: GL = field(default_factory=GL)
    # scripts and measurements
    rects: dict = field(default_factory=dict)
    next_rects: dict = field(default_factory=dict)
    frame_times: list = field(default_factory=list)
    rate_text: tuple | None = None  # (frames, text) of the view's frame-rate line (`viewport._rate_text`)
    gui_times: list = field(default_factory=list)  # seconds of our own code (the panels, GL) per frame
    generations: list = field(default_factory=list)
    marks: dict = field(default_factory=dict)
    library: object = None  # the rig's library (False: none, or unreadable)
    shown: list = field(default_factory=list)  # the grid the thumbnails were made for
    last_error: str | None = None


def window_px() -> tuple[int, int]:
    """The window's framebuffer size now, in pixels: ImGui's display size times its framebuffer scale (the
    detected framebuffer's `size` is the size the window had when the studio started)."""
    from imgui_bundle import imgui

    io = imgui.get_io()
    return (round(io.display_size.x * io.display_framebuffer_scale.x),
            round(io.display_size.y * io.display_framebuffer_scale.y))


def reg(state: AppState, widget: str) -> None:
    """Record the last item's rectangle under `widget` (only when it is on screen: a script
    clicking a scrolled-away item would click whatever is drawn there)."""
    from imgui_bundle import imgui

    if not imgui.is_item_visible():
        return
    a, b = imgui.get_item_rect_min(), imgui.get_item_rect_max()
    state.next_rects[widget] = (a.x, a.y, b.x, b.y)


def chord(name: str, ctrl: bool = False, shift: bool = False):
    """The ImGui key chord of key `name` (``"r"``, ``"_1"``, ``"space"``), with Ctrl and Shift."""
    from imgui_bundle import imgui

    out = getattr(imgui.Key, name)
    if ctrl:
        out |= imgui.Key.mod_ctrl
    if shift:
        out |= imgui.Key.mod_shift
    return out


def button(state: AppState, label: str, widget: str, shortcut=None, size=(0, 0)) -> bool:
    """A button registered as `widget`, with its keyboard shortcut (an ImGui key chord) on it."""
    from imgui_bundle import imgui

    if shortcut is not None and not imgui.get_io().want_text_input:
        imgui.set_next_item_shortcut(shortcut, imgui.InputFlags_.route_global)
    pressed = imgui.button(label, size)
    reg(state, widget)
    return pressed


def do(state: AppState, what: str, fn, *args) -> object:
    """Run a studio operation; its error becomes the status line (and a "refused" log line)."""
    from .model import StudioError

    start = time.perf_counter()
    try:
        result = fn(*args)
    except (StudioError, EvolutionError) as exc:
        state.status = str(exc)
        state.log(json.dumps({"refused": what, "reason": str(exc)}))
        return None
    s = state.studio
    if what in GENERATING and state.gl.ctx is not None:
        from .panels import sync_thumbnails

        sync_thumbnails(state)
        state.gl.ctx.finish()
        ms = 1e3 * (time.perf_counter() - start)
        state.generations.append({"op": what, "ms": round(ms, 2), **{k: round(v, 2) for k, v in s.timings.items()}})
        state.status = f"{what}: {len(s.grid())} in the grid, ready in {ms:.0f} ms"
    else:
        state.status = what
    state.log(json.dumps({"done": what, "action": s.session.live_action(), "individuals": s.session.count()}))
    return result if result is not None else True
