"""The studio window (Dear ImGui through imgui-bundle's runner, moderngl for the 3D).

Layout, after the paper's Fig. 4: controls on the left (line, operators, shape priors,
qualities and locks, undo/redo, keep, export, the line editor), the grid of the
current population in the middle with the lineage of the focused individual below
it, and the large 3D view on the right with the time slider and the view options
(wireframe, tint, comparison, preview with library motions).

Every widget registers its rectangle under a stable id (``op.random``, ``grid.3``,
``point.1``, …) so a script (``script.py``) can click it through ordinary input
events; ``layout.json`` in the screenshot directory lists them.
"""

from __future__ import annotations

import json
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from ..errors import EvolutionError
from .model import Studio
from .panels import GRID_TILE, Panels
from .script import Player
from .sink import ScriptSink
from .viewport import Viewport

__all__ = ["StudioApp"]

PERIOD_S = 2.0  # one 0 → 1 → 0 play of the thumbnails and the view


class StudioApp(Panels, Viewport):
    """The window around a ``Studio``; run() returns the exit status."""

    def __init__(self, studio: Studio, *, script=None, screenshot_dir: str | Path | None = None,
                 export_path: str | Path | None = None, size: tuple[int, int] = (1600, 900), log=None):
        self.studio = studio
        self.size = size
        self.script = script
        self.shots = Path(screenshot_dir) if screenshot_dir is not None else None
        # a rig without a library gets its first one in its own folder (and rig.toml names it on
        # export); a rig that has one keeps it, the session's export goes beside the session
        default = (studio.session.directory / "library.glb") if studio.rig.library_path is not None \
            else (studio.rig.directory / "motions.glb")
        self.export_path = str(export_path or default)
        self.log = log or (lambda line: print(line, flush=True))
        self.player = None
        self.exit_code = 0
        self.ctx = None
        self.rects: dict[str, tuple[float, float, float, float]] = {}
        self._next_rects: dict[str, tuple[float, float, float, float]] = {}
        self.status = studio.problems[0] if studio.problems else \
            "R random · M mutate · X mate · Ctrl+Z undo · Ctrl+Y redo · P pin · Space play"
        self.play = True
        self.phase = 0.0
        self.time = 1.0
        self.wireframe = False
        self.tinted = True
        self.compare = "off"  # off | rest | individual
        self.compare_with: int | None = None
        self.preview: str | None = None
        self.preview_weight = 1.0
        self.keep_name = studio.default_name() if studio.line else "motion_1"
        self.editing = False
        self.edit_name = "new_line"
        self.edit_anchors: list[int] = []
        self.edit_closed = False
        self.edit_line = None
        self._drag = None  # an ongoing main-point drag
        self._shown: list[int] = []
        self._pending_shot = None
        self._frame_times: list[float] = []
        self._marks: dict[str, int] = {}
        self._generations: list[dict] = []
        self._last_frame = None
        self._library = None

    # ------------------------------------------------------------------ running
    def run(self) -> int:
        from imgui_bundle import hello_imgui

        rp = hello_imgui.RunnerParams()
        rp.app_window_params.window_title = f"Mimesys studio — {self.studio.rig.name}"
        rp.app_window_params.window_geometry.size = self.size
        rp.app_window_params.resizable = self.script is None
        rp.imgui_window_params.default_imgui_window_type = hello_imgui.DefaultImGuiWindowType.no_default_window
        rp.imgui_window_params.show_menu_bar = False
        rp.imgui_window_params.show_status_bar = False
        rp.fps_idling.enable_idling = False  # thumbnails play: every frame is a new picture
        rp.ini_disable = True
        rp.callbacks.show_gui = self._guarded(self._gui)
        rp.callbacks.pre_new_frame = self._guarded(self._pre_new_frame)
        rp.callbacks.before_swap = self._guarded(self._before_swap)
        if self.script is not None:
            self.player = Player(self.script, ScriptSink(self), self._resolve, log=self.log)
        hello_imgui.run(rp)
        self._write_stats()
        return self.exit_code

    def _guarded(self, fn):
        def call():
            try:
                fn()
            except Exception as exc:  # a failing frame must end a scripted run with a clear message
                from imgui_bundle import hello_imgui

                print(f"mimesys evolve: {exc}" if isinstance(exc, EvolutionError) else traceback.format_exc(),
                      file=sys.stderr)
                self.exit_code = 2 if isinstance(exc, EvolutionError) else 1
                hello_imgui.get_runner_params().app_shall_exit = True
        return call

    def _resolve(self, widget: str):
        """A widget id → the window pixel at its centre (or at fractions: ``view@0.25,0.5``)."""
        name, _, at = widget.partition("@")
        fx, fy = 0.5, 0.5
        if at:
            try:
                fx, fy = (float(v) for v in at.split(","))
            except ValueError:
                raise EvolutionError(f"widget position {widget!r}: expected NAME@FX,FY with two fractions") from None
        r = self.rects.get(name)
        return None if r is None else (r[0] + fx * (r[2] - r[0]), r[1] + fy * (r[3] - r[1]))

    def _pre_new_frame(self) -> None:
        now = time.perf_counter()
        if self._last_frame is not None:
            self._frame_times.append(now - self._last_frame)
        self._last_frame = now
        if self.player is not None and self.ctx is not None:
            self.player.tick()
            if self.player.finished and self._pending_shot is None and not getattr(self, "_ending", False):
                self._ending = True
                self._pending_shot = ("final.png", None, True)

    def _before_swap(self) -> None:
        if self._pending_shot is None or self.ctx is None:
            return
        name, crop, last = self._pending_shot
        self._pending_shot = None
        self._screenshot(name, crop)
        if last:
            from imgui_bundle import hello_imgui

            hello_imgui.get_runner_params().app_shall_exit = True

    def _screenshot(self, name: str, crop: str | None) -> None:
        from PIL import Image

        if self.shots is None:
            return
        self.shots.mkdir(parents=True, exist_ok=True)
        w, h = self.screen.size
        img = np.frombuffer(self.screen.read(components=3, alignment=1), np.uint8).reshape(h, w, 3)[::-1]
        if crop is not None:
            r = self.rects.get(crop)
            if r is None:
                raise EvolutionError(f"screenshot {name}: no widget {crop!r} to crop to")
            x0, y0, x1, y1 = (int(round(v)) for v in r)
            img = img[max(y0, 0):y1, max(x0, 0):x1]
        Image.fromarray(np.ascontiguousarray(img)).save(self.shots / name)
        layout = json.dumps(self._layout(), indent=1)
        (self.shots / "layout.json").write_text(layout)
        (self.shots / (Path(name).stem + ".layout.json")).write_text(layout)

    def _layout(self) -> dict:
        s = self.studio
        return {"window": list(self.screen.size), "widgets": {k: list(v) for k, v in sorted(self.rects.items())},
                "grid": s.grid(), "focus": s.focus, "selection": s.selection, "line": s.line, "time": self.time}

    def _write_stats(self) -> None:
        if self.shots is None:
            return
        self.shots.mkdir(parents=True, exist_ok=True)
        (self.shots / "stats.json").write_text(json.dumps(
            {"frame_ms": [round(1e3 * t, 3) for t in self._frame_times], "generations": self._generations,
             "marks": self._marks}))

    # ------------------------------------------------------------------ per frame
    def _setup_gl(self) -> None:
        import moderngl

        from .views import MainView, Thumbnails

        self.ctx = moderngl.create_context()
        self.screen = self.ctx.detect_framebuffer()
        self.thumbs = Thumbnails(self.ctx, self.studio.mesh, (GRID_TILE, GRID_TILE))
        self.view = MainView(self.ctx, self.studio.mesh, (640, 480))
        if self.studio.line is not None:  # load the compiled kernels and the line's culler before the first click
            from runtime.motion import BasicMotion

            work = self.studio.work()
            rest = BasicMotion("rest", work.shapes.support, np.zeros((1, work.shapes.support.size, 3), np.float32))
            work.shapes.vertices([rest], [1.0])
            self.thumbs.culler(work).visible(np.zeros(self.studio.mesh.n_vertices))

    def _reg(self, widget: str) -> None:
        """Record the last item's rectangle under `widget` (only when it is on screen: a script
        clicking a scrolled-away item would click whatever is drawn there)."""
        from imgui_bundle import imgui

        if not imgui.is_item_visible():
            return
        a, b = imgui.get_item_rect_min(), imgui.get_item_rect_max()
        self._next_rects[widget] = (a.x, a.y, b.x, b.y)

    def _gui(self) -> None:
        from imgui_bundle import imgui

        if self.ctx is None:
            self._setup_gl()
        self._next_rects = {}
        io = imgui.get_io()
        self._advance_time(io.delta_time)
        self._sync_thumbnails()
        self._keys(io)
        w, h = io.display_size.x, io.display_size.y
        left, mid = 330.0, 3 * (GRID_TILE + 12) + 24
        grid_h = 3 * (GRID_TILE + 34) + 40
        flags = (imgui.WindowFlags_.no_move | imgui.WindowFlags_.no_resize | imgui.WindowFlags_.no_collapse
                 | imgui.WindowFlags_.no_saved_settings)
        for name, pos, size, fn in (
            ("Evolution", (0, 0), (left, h), self._controls),
            ("Population", (left, 0), (mid, grid_h), self._grid),
            ("Lineage", (left, grid_h), (mid, h - grid_h), self._lineage),
            ("View", (left + mid, 0), (w - left - mid, h), self._view),
        ):
            imgui.set_next_window_pos(pos, imgui.Cond_.always)
            imgui.set_next_window_size(size, imgui.Cond_.always)
            imgui.begin(name, None, flags)
            try:
                fn()
            except Exception as exc:
                if self.script is not None:  # a scripted run fails loudly
                    imgui.end()
                    raise
                # a person's session is committed action by action: say what broke, keep going
                self._panel_error(name, exc)
            imgui.end()
        self.rects = self._next_rects
        self.screen.use()  # the UI draws into the window's framebuffer after us

    def _panel_error(self, panel: str, exc: Exception) -> None:
        message = f"{panel}: {type(exc).__name__}: {exc}"
        if message != getattr(self, "_last_error", None):  # once per distinct error, not every frame
            print(traceback.format_exc(), file=sys.stderr)
            self._last_error = message
        self.status = message

    def _advance_time(self, dt: float) -> None:
        if self.play and self._drag is None:
            self.phase = (self.phase + dt / PERIOD_S) % 1.0
            self.time = 1.0 - abs(1.0 - 2.0 * self.phase)  # 0 → 1 → 0

    # ------------------------------------------------------------------ operations
    def _do(self, what: str, fn, *args) -> None:
        """Run a studio operation; its error becomes the status line."""
        from .model import StudioError

        start = time.perf_counter()
        try:
            result = fn(*args)
        except (StudioError, EvolutionError) as exc:
            self.status = str(exc)
            self.log(json.dumps({"refused": what, "reason": str(exc)}))
            return
        if what in ("random", "mutate", "mate", "drag"):
            self._sync_thumbnails()
            self.ctx.finish()
            ms = 1e3 * (time.perf_counter() - start)
            self._generations.append({"op": what, "ms": round(ms, 2), **{k: round(v, 2) for k, v in self.studio.timings.items()}})
            self.status = f"{what}: {len(self.studio.grid())} in the grid, ready in {ms:.0f} ms"
        elif what == "export":
            from .rigedit import set_library

            self.status = f"exported {len(self.studio.session.saved())} motion(s) to {result}"
            try:
                if set_library(self.studio.rig, result) is not None:
                    self.status += "; rig.toml now names it as the rig's library"
                    self._library = None
            except EvolutionError as exc:
                self.status += f" (rig.toml not changed: {exc})"
        elif what == "keep":
            self.status = f"kept #{self.studio.focus} as {self.keep_name}"
            self.keep_name = self.studio.default_name()
        else:
            self.status = what
        self.log(json.dumps({"done": what, "action": self.studio.session.live_action(),
                             "individuals": self.studio.session.count()}))

    def _sync_thumbnails(self) -> None:
        s = self.studio
        grid = s.grid()
        if grid != self._shown:
            self.thumbs.set_grid([(i, m, s.work(s.line_of(i))) for i, m in zip(grid, s.motions(grid))])
            self.thumbs.prime()
            self._shown = grid
        elif not self.thumbs.complete():
            self.thumbs.step(0.006, self.time)

    def _keys(self, io) -> None:
        from imgui_bundle import imgui

        if io.want_text_input:
            return
        s = self.studio
        ctrl = io.key_ctrl

        def pressed(k):
            return imgui.is_key_pressed(k, False)

        K = imgui.Key
        if ctrl and pressed(K.z):
            self._do("redo" if io.key_shift else "undo", s.redo if io.key_shift else s.undo)
        elif ctrl and pressed(K.y):
            self._do("redo", s.redo)
        elif not ctrl:
            if pressed(K.r):
                self._do("random", s.random)
            elif pressed(K.m):
                self._do("mutate", s.mutate)
            elif pressed(K.x):
                self._do("mate", s.mate)
            elif pressed(K.p) and s.focus is not None:
                self._do("pin", s.toggle_pin, s.focus)
            elif pressed(K.k) and s.focus is not None:
                self._do("keep", s.keep, self.keep_name)
            elif pressed(K.e):
                self._do("export", s.export, self.export_path)
            elif pressed(K.space):
                self.play = not self.play
            elif pressed(K.home):
                self.play, self.time = False, 0.0
            elif pressed(K.end):
                self.play, self.time = False, 1.0
            elif pressed(K.w):
                self.wireframe = not self.wireframe
            elif pressed(K.c):
                self.compare = {"off": "rest", "rest": "individual", "individual": "off"}[self.compare]
            elif pressed(K.f):
                self._frame(line=not io.key_shift)
            elif pressed(K.escape):
                s.selection = []
        for d in range(1, 10):
            if pressed(getattr(K, f"_{d}")):
                grid = s.grid()
                if d <= len(grid):
                    s.select(grid[d - 1], add=ctrl)

    def _frame(self, line: bool) -> None:
        from runtime.render import Camera

        from .pick import line_camera

        cam = self.view.camera
        if line and self.studio.line is not None:
            new = line_camera(self.studio.mesh, self.studio.work().line)
        else:
            new = Camera.framing(self.studio.mesh.bounds, aspect=self.view.size[0] / self.view.size[1])
        cam.target, cam.distance, cam.yaw, cam.pitch = new.target, new.distance, new.yaw, new.pitch
