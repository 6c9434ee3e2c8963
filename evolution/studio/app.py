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
import math
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from ..errors import EvolutionError
from ..lines import trace_line
from ..operators import SHAPES
from .model import LINKS, Studio
from .pick import pick_vertex, project, ray, screen_delta_to_world
from .script import KEY_NAMES, Player

__all__ = ["StudioApp"]

PERIOD_S = 2.0  # one 0 → 1 → 0 play of the thumbnails and the view
GRID_TILE = 184
WHITE, YELLOW, CYAN, RED, GREY = (0xFFFFFFFF, 0xFF33DDFF, 0xFFFFDD55, 0xFF4444FF, 0xFF888888)  # ImGui ABGR


class StudioApp:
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
            self.player = Player(self.script, _Sink(self), self._resolve, log=self.log)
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

    # ------------------------------------------------------------------ panels
    def _controls(self) -> None:
        from imgui_bundle import imgui

        s = self.studio
        imgui.text(f"{s.rig.name}: {s.mesh.n_vertices} vertices")
        imgui.text_disabled(str(s.session.directory))
        imgui.separator()
        if imgui.begin_combo("Line", s.line or "(none)", imgui.ComboFlags_.height_largest):
            for name in s.lines:
                if imgui.selectable(name, name == s.line)[0]:
                    self._do(f"line {name}", s.set_line, name)
                    self.keep_name = s.default_name()
                self._reg(f"line.{name}")
            imgui.end_combo()
        self._reg("line")
        changed, self.editing = imgui.checkbox("Edit lines", self.editing)
        self._reg("lines.edit")
        if self.editing:
            self._line_editor()
            return
        if s.line is None:
            imgui.text_wrapped("This rig has no Active Lines yet: tick 'Edit lines' and click anchors on the mesh.")
            return
        imgui.separator()
        for label, op, fn in (("Random (R)", "random", s.random), ("Mutate (M)", "mutate", s.mutate),
                              ("Mate (X)", "mate", s.mate)):
            if imgui.button(label, (96, 0)):
                self._do(op, fn)
            self._reg(f"op.{op}")
            imgui.same_line()
        imgui.new_line()
        imgui.text_disabled(f"selected: {', '.join(f'#{i}' for i in s.selection) or 'none'}"
                            f"   focus: {'#%d' % s.focus if s.focus is not None else 'none'}")
        if imgui.collapsing_header("Shape priors (random)", imgui.TreeNodeFlags_.default_open):
            for k, name in enumerate(SHAPES):
                _, s.priors[name] = imgui.checkbox(f"{name} ({SHAPES[name]:.0%})", s.priors[name])
                self._reg(f"prior.{name}")
                if k % 2 == 0:
                    imgui.same_line(160)
        if imgui.collapsing_header("Mutation: quality and lock per main point", imgui.TreeNodeFlags_.default_open):
            for k in range(len(s.qualities)):
                imgui.push_id(k)
                imgui.set_next_item_width(170)
                _, s.qualities[k] = imgui.slider_float(f"##q", s.qualities[k], 0.0, 1.0, f"point {k}: q %.2f")
                self._reg(f"quality.{k}")
                imgui.same_line()
                _, s.locks[k] = imgui.checkbox("lock", s.locks[k])
                self._reg(f"lock.{k}")
                imgui.pop_id()
            for link in LINKS:
                label = link or "independent"
                if imgui.radio_button(label, s.link == link):
                    s.link = link
                self._reg(f"link.{label}")
                imgui.same_line()
            imgui.new_line()
        if imgui.collapsing_header("Mating weights", imgui.TreeNodeFlags_.default_open):
            for mode in ("per_point", "shared"):
                if imgui.radio_button(mode.replace("_", " "), s.mate_weights == mode):
                    s.mate_weights = mode
                self._reg(f"mate.{mode}")
                imgui.same_line()
            imgui.new_line()
        imgui.separator()
        imgui.begin_disabled(not s.can_undo())
        if imgui.button("Undo (Ctrl+Z)"):
            self._do("undo", s.undo)
        imgui.end_disabled()
        self._reg("undo")
        imgui.same_line()
        imgui.begin_disabled(not s.can_redo())
        if imgui.button("Redo (Ctrl+Y)"):
            self._do("redo", s.redo)
        imgui.end_disabled()
        self._reg("redo")
        imgui.same_line()
        pinned = s.focus is not None and s.focus in s.session.population
        if imgui.button("Unpin (P)" if pinned else "Pin (P)") and s.focus is not None:
            self._do("pin", s.toggle_pin, s.focus)
        self._reg("pin")
        imgui.separator()
        imgui.set_next_item_width(180)
        _, self.keep_name = imgui.input_text("##keepname", self.keep_name)
        self._reg("keep.name")
        imgui.same_line()
        if imgui.button("Keep (K)"):
            self._do("keep", s.keep, self.keep_name)
        self._reg("keep")
        saved = s.session.saved()
        imgui.text_disabled(f"kept: {', '.join(f'{n} (#{i})' for n, i in saved.items()) or 'none'}")
        imgui.set_next_item_width(230)
        _, self.export_path = imgui.input_text("##export", self.export_path)
        self._reg("export.path")
        imgui.same_line()
        if imgui.button("Export (E)"):
            self._do("export", s.export, self.export_path)
        self._reg("export")
        imgui.separator()
        imgui.text_wrapped(self.status)
        t = s.timings
        if t:
            imgui.text_disabled(" · ".join(f"{k} {v:.1f}" for k, v in t.items()))

    def _line_editor(self) -> None:
        from imgui_bundle import imgui

        s = self.studio
        imgui.text_wrapped("Click on the mesh in the view to add an anchor (right-click: remove the last). "
                           "The line is the shortest edge path through the anchors.")
        imgui.set_next_item_width(200)
        _, self.edit_name = imgui.input_text("name", self.edit_name)
        self._reg("line.name")
        changed, self.edit_closed = imgui.checkbox("closed", self.edit_closed)
        self._reg("line.closed")
        if changed:
            self._retrace()
        imgui.text_wrapped(f"anchors: {self.edit_anchors}")
        if self.edit_line is not None:
            imgui.text(f"{self.edit_line.n} vertices, {self.edit_line.n_main} main points")
        if imgui.button("Remove last"):
            self.edit_anchors = self.edit_anchors[:-1]
            self._retrace()
        self._reg("line.pop")
        imgui.same_line()
        if imgui.button("Clear"):
            self.edit_anchors = []
            self._retrace()
        self._reg("line.clear")
        imgui.same_line()
        if imgui.button("Save into rig.toml"):
            self._save_line()
        self._reg("line.save")
        imgui.separator()
        imgui.text_wrapped(self.status)

    def _retrace(self) -> None:
        self.edit_line = None
        if len(self.edit_anchors) >= 2:
            try:
                self.edit_line = trace_line(self.studio.mesh, self.edit_name or "line", self.edit_anchors,
                                            self.edit_closed)
                self.status = f"line: {self.edit_line.n} vertices"
            except EvolutionError as exc:
                self.status = str(exc)

    def _save_line(self) -> None:
        from .rigedit import save_line

        s = self.studio
        try:
            if self.edit_line is None:
                raise EvolutionError("save: the line needs anchors that trace (at least 2, click on the mesh)")
            path = save_line(s.rig, self.edit_name, self.edit_anchors, self.edit_closed)
        except EvolutionError as exc:
            self.status = str(exc)
            return
        s.forget_line(self.edit_name)
        self.status = f"saved line {self.edit_name!r} into {path}"
        self.log(json.dumps({"done": "save line", "line": self.edit_name, "anchors": self.edit_anchors}))
        self.editing = False
        s.set_line(self.edit_name)

    def _grid(self) -> None:
        from imgui_bundle import imgui

        s = self.studio
        grid = s.grid()
        io = imgui.get_io()
        pins = set(s.session.population)
        dl = imgui.get_window_draw_list()
        for cell in range(s.cells):
            if cell % 3:
                imgui.same_line()
            imgui.begin_group()
            ident = grid[cell] if cell < len(grid) else None
            tex = None if ident is None else self.thumbs.texture(ident, self.time)
            p = imgui.get_cursor_screen_pos()
            if tex is not None:
                imgui.image(imgui.ImTextureRef(tex.glo), (GRID_TILE, GRID_TILE), (0, 1), (1, 0))
            else:
                imgui.dummy((GRID_TILE, GRID_TILE))
                dl.add_rect_filled(p, (p.x + GRID_TILE, p.y + GRID_TILE), 0xFF302820)
            self._reg(f"grid.{cell}")
            if ident is not None:
                if imgui.is_item_clicked(0):
                    s.select(ident, add=io.key_ctrl)
                elif imgui.is_item_clicked(1):
                    self.compare_with, self.compare = ident, "individual"
                colour = YELLOW if ident in s.selection else (WHITE if ident == s.focus else None)
                if colour is not None:
                    dl.add_rect((p.x - 2, p.y - 2), (p.x + GRID_TILE + 2, p.y + GRID_TILE + 2), colour, 0.0,
                                3.0 if ident in s.selection else 1.5)
                ind = s.individual(ident)
                imgui.push_id(cell)
                if imgui.small_button("unpin" if ident in pins else "pin"):
                    self._do("pin", s.toggle_pin, ident)
                self._reg(f"pin.{cell}")
                imgui.pop_id()
                imgui.same_line()
                imgui.text(f"#{ident} {ind.operator}" + ("  [pinned]" if ident in pins else ""))
            else:
                imgui.text_disabled("empty")
            imgui.end_group()
        cells = [self._next_rects[f"grid.{c}"] for c in range(s.cells)]
        self._next_rects["grid"] = (min(r[0] for r in cells), min(r[1] for r in cells),
                                    max(r[2] for r in cells), max(r[3] for r in cells))
        imgui.text_disabled("click: focus · Ctrl+click: select for mating · right-click: compare · 1-9 keys")

    def _lineage(self) -> None:
        from imgui_bundle import imgui

        s = self.studio
        if s.focus is None:
            imgui.text_disabled("no individual focused")
            return
        seen: set[int] = set()
        budget = [40]

        def node(tree, depth):
            if budget[0] <= 0:
                return
            budget[0] -= 1
            ident = tree["id"]
            imgui.push_id(f"{ident}-{depth}-{budget[0]}")
            label = f"#{ident} {tree['operator']}" + ("  (above)" if ident in seen else "")
            imgui.indent(14 * depth) if depth else None
            if imgui.small_button(label):
                s.select(ident)
            self._reg(f"lineage.{ident}")
            imgui.unindent(14 * depth) if depth else None
            imgui.pop_id()
            if ident in seen:
                return
            seen.add(ident)
            for parent in tree["parents"]:
                node(parent, depth + 1)

        imgui.text("Family tree of the focused individual (click to go back to it):")
        node(s.lineage(s.focus, depth=6), 0)

    # ------------------------------------------------------------------ the 3D view
    def _focused(self):
        s = self.studio
        if s.focus is None:
            return None, None
        motion = s.motions([s.focus])[0]
        return motion, s.work(s.line_of(s.focus))

    def _shown_weight(self) -> float:
        """The weight the views show: 1 while a main point is dragged; while playing, the time
        rounded to the thumbnails' frames (so a play repeats pictures already drawn)."""
        if self._drag is not None:
            return 1.0
        if self.play:
            n = self.thumbs.frames - 1
            return round(self.time * n) / n
        return float(self.time)

    def _view(self) -> None:
        from imgui_bundle import imgui

        s = self.studio
        avail = imgui.get_content_region_avail()
        vw = int(avail.x)
        vh = int(min(avail.y - 150, vw * 0.75))
        if (vw, vh) != self.view.size and vw > 64 and vh > 64:
            from .views import MainView

            cam = self.view.camera
            self.view.release()
            self.view = MainView(self.ctx, s.mesh, (vw, vh))
            if cam is not None:
                self.view._renderer(self.view.size)
                self.view.camera.target, self.view.camera.distance = cam.target, cam.distance
                self.view.camera.yaw, self.view.camera.pitch = cam.yaw, cam.pitch
        motion, work = self._focused()
        if self.editing:  # anchors are picked on the rest pose: show that
            motion, work = None, None
        who = s.focus if motion is not None else None
        if self._drag is not None and "motion" in self._drag:
            motion, who = self._drag["motion"], ("drag", id(self._drag["motion"]))
        w = self._shown_weight()
        half = self.compare != "off"
        cam = self.view.camera
        camera_key = None if cam is None else (tuple(np.round(cam.target, 9)), cam.distance, cam.yaw, cam.pitch)
        key = ("main", half, camera_key, who, w, self.preview, self.preview_weight if self.preview else None,
               self.tinted, self.wireframe)
        tex = self.view.cached(key) if camera_key is not None else None
        if tex is None:
            shape = None
            if motion is not None:
                lib = self._preview_motion() if self.preview is not None else None
                if lib is not None:
                    shape = self.view.blended([motion, lib], [w, self.preview_weight])
                else:
                    shape = work.shapes.vertices([motion], [w])[0]
            self.view.set_tint(motion if self.tinted else None)
            tex = self.view.draw(shape, key=key, half=half, tinted=self.tinted and motion is not None,
                                 wireframe=self.wireframe)
        p = imgui.get_cursor_screen_pos()
        size = tex.size
        imgui.image(imgui.ImTextureRef(tex.glo), size, (0, 1), (1, 0))
        rect = (p.x, p.y, size[0], size[1])
        if half:
            other = self.compare_with if self.compare == "individual" else None
            ckey = ("compare", camera_key, other, w, self.wireframe)
            tex2 = self.view.cached(ckey)
            if tex2 is None:
                shape2 = None
                if other is not None:
                    om = s.motions([other])[0]
                    shape2 = s.work(s.line_of(other)).shapes.vertices([om], [w])[0]
                tex2 = self.view.draw(shape2, key=ckey, half=True, tinted=False, wireframe=self.wireframe)
            imgui.same_line(0, 0)
            imgui.image(imgui.ImTextureRef(tex2.glo), tex2.size, (0, 1), (1, 0))
        self._view_input(rect, (p.x, p.y, size[0] * (2 if half else 1), size[1]), motion, work, w)
        self._overlay(rect, motion, work, w)
        self._view_controls(half)

    def _view_input(self, rect, full, motion, work, w_shown) -> None:
        from imgui_bundle import imgui

        io = imgui.get_io()
        x, y, w, h = full
        imgui.set_cursor_screen_pos((x, y))
        imgui.invisible_button("view", (w, h), imgui.ButtonFlags_.mouse_button_left | imgui.ButtonFlags_.mouse_button_right)
        self._reg("view")
        hovered, active = imgui.is_item_hovered(), imgui.is_item_active()
        cam = self.view.camera  # what orbit and zoom change
        shown = self.view.view_camera(self.compare != "off")  # what the left picture was drawn with
        mx, my = io.mouse_pos.x, io.mouse_pos.y
        if hovered and io.mouse_wheel:
            cam.zoom(1.1 ** io.mouse_wheel)
        if self.editing:
            if hovered and imgui.is_mouse_clicked(0):
                o, d = ray(shown, rect, mx, my)
                v = pick_vertex(self.studio.mesh.vertices, self.studio.mesh.faces, o, d)
                if v is None:
                    self.status = "no mesh under the mouse"
                else:
                    self.edit_anchors.append(v)
                    self._retrace()
            elif hovered and imgui.is_mouse_clicked(1) and self.edit_anchors:
                self.edit_anchors.pop()
                self._retrace()
            elif active and imgui.is_mouse_dragging(1):
                d = io.mouse_delta
                cam.orbit(-d.x * 0.4, d.y * 0.4)
            return
        if hovered and imgui.is_mouse_clicked(0) and motion is not None:
            k = self._handle_at(rect, motion, work, w_shown, mx, my)
            if k is not None:
                s = self.studio
                self.play, self.time = False, 1.0
                ends = self._main_positions(motion, work, 1.0)
                self._drag = {"point": k, "start": (mx, my), "ident": s.focus, "end": ends[k], "work": work}
                return
        if self._drag is not None:
            d = self._drag
            dx, dy = mx - d["start"][0], my - d["start"][1]
            delta = screen_delta_to_world(shown, rect, d["end"], dx, dy)
            if imgui.is_mouse_down(0):
                d["motion"] = self.studio.motion_of(self.studio.dragged(d["ident"], d["point"], delta))
                d["delta"], d["pixels"] = delta, (dx, dy)
            else:
                self._drag = None
                if abs(dx) + abs(dy) >= 1.0:
                    self._do("drag", self.studio.drag, d["ident"], d["point"], delta, (dx, dy))
            return
        if active and (imgui.is_mouse_dragging(0) or imgui.is_mouse_dragging(1)):
            d = io.mouse_delta
            cam.orbit(-d.x * 0.4, d.y * 0.4)

    def _line_positions(self, motion, work, w) -> np.ndarray:
        """(n, 3) positions of the line's vertices on the shape at weight w."""
        return work.shapes.points(motion, work.line.vertices, w)

    def _main_positions(self, motion, work, w) -> np.ndarray:
        """(k, 3) positions of the line's main points on the shape at weight w."""
        return self._line_positions(motion, work, w)[work.line.main]

    def _handle_at(self, rect, motion, work, w, mx, my) -> int | None:
        pts, _ = project(self.view.view_camera(self.compare != "off"), rect, self._main_positions(motion, work, w))
        d = np.hypot(pts[:, 0] - mx, pts[:, 1] - my)
        k = int(np.argmin(d))
        return k if d[k] <= 9.0 else None

    def _overlay(self, rect, motion, work, w) -> None:
        from imgui_bundle import imgui

        dl = imgui.get_window_draw_list()
        cam = self.view.view_camera(self.compare != "off")
        x, y, w, h = rect
        dl.push_clip_rect((x, y), (x + w, y + h), True)
        if self.editing:
            if self.edit_line is not None:
                pts, _ = project(cam, rect, self.studio.mesh.vertices[self.edit_line.vertices])
                self._polyline(dl, pts, self.edit_line.closed, YELLOW)
            for a in self.edit_anchors:
                q, _ = project(cam, rect, self.studio.mesh.vertices[[a]])
                dl.add_circle_filled(tuple(q[0]), 5.0, RED)
            dl.pop_clip_rect()
            return
        if motion is None:
            dl.pop_clip_rect()
            return
        line = work.line
        positions = self._line_positions(motion, work, w)
        pts, _ = project(cam, rect, positions)
        # the part of the line on the far side of the surface is drawn faint (rest normals)
        normals = self.studio.mesh.normals[line.vertices].astype(np.float64)
        facing = ((np.asarray(cam.eye) - positions) * normals).sum(1) > 0
        self._polyline(dl, pts, line.closed, YELLOW, facing)
        main = pts[line.main]
        locks = self.studio._locks.get(line.name, [False] * line.n_main)
        for k, q in enumerate(main):
            colour = RED if locks[k] else CYAN
            dl.add_circle_filled((q[0], q[1]), 6.0, colour)
            dl.add_circle((q[0], q[1]), 7.0, 0xFF000000, 0, 1.5)
            dl.add_text((q[0] + 8, q[1] - 8), WHITE, str(k))
            self._next_rects[f"point.{k}"] = (q[0] - 6, q[1] - 6, q[0] + 6, q[1] + 6)
        dl.pop_clip_rect()

    @staticmethod
    def _polyline(dl, pts, closed, colour, facing=None) -> None:
        n = len(pts)
        faint = (colour & 0x00FFFFFF) | 0x50000000
        for i in range(n - 1 + int(closed)):
            j = (i + 1) % n
            a, b = pts[i], pts[j]
            seen = facing is None or (facing[i] and facing[j])
            dl.add_line((a[0], a[1]), (b[0], b[1]), colour if seen else faint, 2.0 if seen else 1.0)

    def _view_controls(self, half) -> None:
        from imgui_bundle import imgui

        s = self.studio
        imgui.set_next_item_width(360)
        changed, t = imgui.slider_float("##time", self.time, 0.0, 1.0, "time %.2f")
        self._reg("time")
        if changed:
            self.time, self.play = t, False
        imgui.same_line()
        if imgui.button("Pause" if self.play else "Play"):
            self.play = not self.play
            if self.play:
                self.phase = 0.5 * self.time
        self._reg("play")
        _, self.wireframe = imgui.checkbox("wireframe (W)", self.wireframe)
        self._reg("wire")
        imgui.same_line()
        _, self.tinted = imgui.checkbox("tint support", self.tinted)
        self._reg("tint")
        imgui.same_line()
        if imgui.button("Frame line (F)"):
            self._frame(line=True)
        self._reg("frame.line")
        imgui.same_line()
        if imgui.button("Frame all"):
            self._frame(line=False)
        self._reg("frame.all")
        imgui.text("Compare:")
        for mode in ("off", "rest", "individual"):
            imgui.same_line()
            label = mode if mode != "individual" or self.compare_with is None else f"#{self.compare_with}"
            if imgui.radio_button(label + f"##{mode}", self.compare == mode):
                self.compare = mode
            self._reg(f"compare.{mode}")
        names = self._preview_names()
        imgui.set_next_item_width(200)
        if imgui.begin_combo("with", self.preview or "no library motion", imgui.ComboFlags_.height_largest):
            if imgui.selectable("no library motion", self.preview is None)[0]:
                self.preview = None
            for name in names:
                if imgui.selectable(name, name == self.preview)[0]:
                    self.preview = name
                self._reg(f"preview.{name}")
            imgui.end_combo()
        self._reg("preview")
        imgui.same_line()
        imgui.set_next_item_width(140)
        _, self.preview_weight = imgui.slider_float("##pw", self.preview_weight, 0.0, 1.0, "weight %.2f")
        self._reg("preview.weight")
        imgui.text_disabled("drag: orbit · wheel: zoom · drag a main point: move its end (time goes to 1)")
        if self._frame_times:
            recent = np.array(self._frame_times[-60:])
            imgui.text_disabled(f"{1.0 / max(recent.mean(), 1e-6):.0f} fps · frame {1e3 * np.median(recent):.1f} ms")

    def _preview_names(self) -> list[str]:
        if self._library is None:
            try:
                self._library = self.studio.rig.library if self.studio.rig.library_path is not None else False
            except Exception as exc:  # a broken library must not take the studio down
                self.status = f"library: {exc}"
                self._library = False
        return self._library.names if self._library else []

    def _preview_motion(self):
        lib = self._library
        if not lib or self.preview not in lib:
            return None
        m = lib[self.preview]
        return m


class _Sink:
    """Script input into ImGui's event queue (what the glfw backend does for real input)."""

    def __init__(self, app: StudioApp):
        self.app = app
        self._window = None

    def _warp(self, x, y):
        import glfw
        from imgui_bundle import glfw_utils

        if self._window is None:
            # The script is the only mouse: the glfw backend's pointer callbacks would report
            # the real pointer (under Xvfb it sits in the middle of the screen) between our
            # events, so they go. A focused window also polls the pointer each frame: move the
            # real pointer with ours (glfw ignores this while the window has no focus).
            self._window = glfw_utils.glfw_window_hello_imgui()
            for setter in (glfw.set_cursor_pos_callback, glfw.set_cursor_enter_callback,
                           glfw.set_mouse_button_callback, glfw.set_scroll_callback):
                setter(self._window, _ignore)
        glfw.set_cursor_pos(self._window, float(x), float(y))

    def _io(self):
        from imgui_bundle import imgui

        return imgui.get_io()

    def mouse_pos(self, x, y):
        self._warp(x, y)
        self._io().add_mouse_pos_event(float(x), float(y))

    def mouse_button(self, i, down):
        self._io().add_mouse_button_event(int(i), bool(down))

    def _key(self, name):
        from imgui_bundle import imgui

        K = imgui.Key
        table = {"enter": K.enter, "escape": K.escape, "space": K.space, "tab": K.tab, "backspace": K.backspace,
                 "delete": K.delete, "left": K.left_arrow, "right": K.right_arrow, "up": K.up_arrow,
                 "down": K.down_arrow, "home": K.home, "end": K.end, "page_up": K.page_up, "page_down": K.page_down}
        if name in table:
            return table[name]
        if len(name) == 1 and name.isdigit():
            return getattr(K, f"_{name}")
        return getattr(K, name)

    def key(self, name, down):
        assert name in KEY_NAMES
        self._io().add_key_event(self._key(name), bool(down))

    def mods(self, names, down):
        from imgui_bundle import imgui

        K = imgui.Key
        for n in names:
            self._io().add_key_event({"ctrl": K.mod_ctrl, "shift": K.mod_shift, "alt": K.mod_alt,
                                      "super": K.mod_super}[n], bool(down))

    def wheel(self, dy):
        self._io().add_mouse_wheel_event(0.0, float(dy))

    def text(self, s):
        self._io().add_input_characters_utf8(s)

    def screenshot(self, name, crop):
        self.app._pending_shot = (name, crop, False)

    def settled(self):
        return self.app.thumbs.complete() if self.app.ctx is not None else False

    def mark(self, note):
        self.app._marks[note] = len(self.app._frame_times)


def _ignore(*_args) -> None:
    """A glfw callback that drops the event (scripted runs: the script is the only input)."""
