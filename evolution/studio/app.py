"""The studio window (Dear ImGui through imgui-bundle's runner, moderngl for the 3D).

Layout, after the paper's Fig. 4: controls on the left (lines, operators, shape priors,
qualities and locks, the material genes, undo/redo, keep, export, the line editor), the grid
of the current population in the middle with the kept motions and the lineage of the focused
individual below it, and the large 3D view on the right with the time slider and the view
options (wireframe, tint, comparison, preview with library motions).

The window's state is one `AppState` (``state.py``); each window is a function of it
(``panels``, ``keptpanel``, ``viewport``). Every widget registers its rectangle under a stable
id so a script (``script.py``) can click it through ordinary input events; ``layout.json`` in
the screenshot directory lists them.
"""

from __future__ import annotations

import json
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from ..errors import EvolutionError
from . import backdrop, keptpanel, panels, viewport
from .model import Studio
from .panels import GRID_TILE
from .script import Player
from .sink import ScriptSink
from .state import AppState, window_px

__all__ = ["StudioApp"]

PERIOD_S = 2.0  # one 0 → 1 → 0 play of the thumbnails and the view
SCRIPT_DT = 1.0 / 60.0  # a scripted run plays time by this much a frame, whatever the load: its pictures replay


class StudioApp:
    """The window around a ``Studio``; run() returns the exit status."""

    def __init__(self, studio: Studio, *, script=None, screenshot_dir: str | Path | None = None,
                 export_path: str | Path | None = None, size: tuple[int, int] = (1600, 900), log=None,
                 bare_blocks: int = 0):
        # a rig without a library gets its first one in its own folder (and rig.toml names it on
        # export); a rig that has one keeps it, the session's export goes beside the session
        default = (studio.session.directory / "library.glb") if studio.rig.library_path is not None \
            else (studio.rig.directory / "motions.glb")
        self.state = AppState(studio, str(export_path or default), log or (lambda line: print(line, flush=True)))
        self.state.status = studio.problems[0] if studio.problems else \
            "R random · M mutate · X mate · Ctrl+Z undo · Ctrl+Y redo · P pin · Space play"
        self.studio = studio
        self.size = size
        self.script = script
        self.shots = Path(screenshot_dir) if screenshot_dir is not None else None
        self.player = None
        self.exit_code = 0
        self.samples = 0  # the window's MSAA samples (`ui_samples`, set by run)
        self._pending_shot = None
        self._ending = False
        self._last_frame = None
        self._frames = 0  # frames drawn
        # `mimesys bench studio`: after the script's "measure" note, blocks of this many frames alternate
        # between the studio and a bare imgui window (one empty full-window panel) in the same window, so
        # both are timed under the same load; 0: never
        self.bare_blocks = int(bare_blocks)
        self._measured_from = None  # the frame the "measure" note came at
        self.kinds: list[str] = []  # per frame drawn: "studio" or "bare"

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
        self.samples = ui_samples()
        rp.renderer_backend_options.open_gl_options.anti_aliasing_samples = self.samples
        rp.ini_disable = True
        rp.callbacks.post_init = self._guarded(self._post_init)
        rp.callbacks.before_exit = self._guarded(self._before_exit)
        rp.callbacks.show_gui = self._guarded(self._gui)
        rp.callbacks.pre_new_frame = self._guarded(self._pre_new_frame)
        rp.callbacks.before_swap = self._guarded(self._before_swap)
        rp.callbacks.before_imgui_render = self._guarded(self._before_imgui_render)
        if self.script is not None:
            self.player = Player(self.script, ScriptSink(self), self._resolve, log=self.state.log)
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

    def _post_init(self) -> None:
        """The GL objects, once the window's context exists (released in _before_exit)."""
        import moderngl

        from runtime.heap import keep_freed_memory
        from runtime.motion import BasicMotion

        from .pictures import Pictures
        from .views import MainView, Thumbnails

        gl, s = self.state.gl, self.studio
        keep_freed_memory()  # the driver's per-frame memory reused (runtime.heap)
        gl.ctx = moderngl.create_context()
        gl.screen = gl.ctx.detect_framebuffer()
        gl.pictures = Pictures(gl.ctx, gl.screen, copy=self.samples == 0)  # no copy into a multisampled window
        gl.thumbs = Thumbnails(gl.ctx, s.mesh, (GRID_TILE, GRID_TILE))
        gl.view = MainView(gl.ctx, s.mesh, (640, 480))
        if s.lines:  # load the compiled kernels before the first click
            try:
                work = s.work()
            except EvolutionError:
                return
            rest = BasicMotion("rest", work.shapes.support, np.zeros((1, work.shapes.support.size, 3), np.float32))
            work.shapes.vertices([rest], [1.0])

    def _before_exit(self) -> None:
        gl = self.state.gl
        for obj in (gl.pictures, gl.thumbs, gl.view):
            if obj is not None:
                obj.release()
        gl.pictures = gl.thumbs = gl.view = None

    def _before_imgui_render(self) -> None:
        """After the GUI code, before ImGui draws: this frame's pictures into the window (`pictures`)."""
        if self.state.gl.pictures is not None:
            self.state.gl.pictures.flush()

    def _resolve(self, widget: str):
        """A widget id → the window pixel at its centre (or at fractions: ``view@0.25,0.5``)."""
        name, _, at = widget.partition("@")
        fx, fy = 0.5, 0.5
        if at:
            try:
                fx, fy = (float(v) for v in at.split(","))
            except ValueError:
                raise EvolutionError(f"widget position {widget!r}: expected NAME@FX,FY with two fractions") from None
        r = self.state.rects.get(name)
        return None if r is None else (r[0] + fx * (r[2] - r[0]), r[1] + fy * (r[3] - r[1]))

    def _pre_new_frame(self) -> None:
        now = time.perf_counter()
        if self._last_frame is not None:
            self.state.frame_times.append(now - self._last_frame)
        self._last_frame = now
        if self.player is not None and self._frames > 0:  # after the first frame is drawn: the window is up
            self.player.tick()
            if self.player.finished and self._pending_shot is None and not self._ending:
                self._ending = True
                self._pending_shot = ("final.png", None, True)

    def _before_swap(self) -> None:
        if self._pending_shot is None or self.state.gl.ctx is None:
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
        w, h = window_px()
        img = np.frombuffer(self.state.gl.screen.read(viewport=(0, 0, w, h), components=3, alignment=1),
                            np.uint8).reshape(h, w, 3)[::-1]
        if crop is not None:
            r = self.state.rects.get(crop)
            if r is None:
                raise EvolutionError(f"screenshot {name}: no widget {crop!r} to crop to")
            x0, y0, x1, y1 = (int(round(v)) for v in r)
            img = img[max(y0, 0):y1, max(x0, 0):x1]
        Image.fromarray(np.ascontiguousarray(img)).save(self.shots / name)
        layout = json.dumps(self._layout(), indent=1)
        (self.shots / "layout.json").write_text(layout)
        (self.shots / (Path(name).stem + ".layout.json")).write_text(layout)

    def _layout(self) -> dict:
        st, s = self.state, self.studio
        cam = st.gl.view.camera if st.gl.view is not None else None
        camera = None if cam is None else {"target": [float(x) for x in cam.target], "distance": float(cam.distance),
                                           "yaw": float(cam.yaw), "pitch": float(cam.pitch)}
        return {"window": list(window_px()), "widgets": {k: list(v) for k, v in sorted(st.rects.items())},
                "grid": s.grid(), "focus": s.focus, "selection": s.selection, "line": s.line,
                "lines": list(s.lines), "time": st.time, "shown_weight": st.shown_weight, "camera": camera,
                "handles": {str(k): list(v) for k, v in st.handles.items()}, "kept": s.session.saved(),
                "editing": st.editor.on, "anchors": list(st.editor.anchors), "hidden": sorted(st.editor.hidden),
                "keep_name": st.keep_name, "genes": s.genes, "status": st.status,
                "thumbnail_framing": st.gl.thumbs.framing() if st.gl.thumbs is not None else None}

    def _write_stats(self) -> None:
        if self.shots is None:
            return
        self.shots.mkdir(parents=True, exist_ok=True)
        st = self.state
        (self.shots / "stats.json").write_text(json.dumps(
            {"frame_ms": [round(1e3 * t, 3) for t in st.frame_times], "frame_kind": self.kinds,
             "gui_ms": [round(1e3 * t, 3) for t in st.gui_times], "generations": st.generations,
             "marks": st.marks}))

    # ------------------------------------------------------------------ per frame
    def _gui(self) -> None:
        st = self.state
        t0 = time.perf_counter()
        if self._bare_frame():
            self._gui_bare()
            self.kinds.append("bare")
            self._frames += 1
            st.gui_times.append(time.perf_counter() - t0)
            return
        self.kinds.append("studio")
        with st.studio.session.held_reads():  # one look for other writers a frame
            self._gui_studio(st)
        self._frames += 1
        st.gui_times.append(time.perf_counter() - t0)

    def _gui_studio(self, st: AppState) -> None:
        from imgui_bundle import imgui

        st.next_rects = {}
        io = imgui.get_io()
        _advance_time(st, io.delta_time if self.script is None else SCRIPT_DT)
        panels.sync_thumbnails(st)
        panels.keep_name_follows_lines(st)
        panels.keys(st)
        w, h = io.display_size.x, io.display_size.y
        left, mid = 330.0, 3 * (GRID_TILE + 12) + 24
        grid_h = 3 * (GRID_TILE + 34) + 40
        flags = (imgui.WindowFlags_.no_move | imgui.WindowFlags_.no_resize | imgui.WindowFlags_.no_collapse
                 | imgui.WindowFlags_.no_saved_settings)
        windows = (
            ("Evolution", (0, 0), (left, h), panels.gui_controls),
            ("Population", (left, 0), (mid, grid_h), panels.gui_grid),
            ("Motions", (left, grid_h), (mid, h - grid_h), keptpanel.gui_lower),
            ("View", (left + mid, 0), (w - left - mid, h), viewport.gui_view),
        )
        backdrop.begin_frame([(pos, size) for _, pos, size, _ in windows])  # the backgrounds: the clear colour
        for name, pos, size, fn in windows:
            imgui.set_next_window_pos(pos, imgui.Cond_.always)
            imgui.set_next_window_size(size, imgui.Cond_.always)
            imgui.set_next_window_bg_alpha(0.0)
            imgui.begin(name, None, flags)
            try:
                fn(st)
            except Exception as exc:
                if self.script is not None:  # a scripted run fails loudly
                    imgui.end()
                    raise
                # a person's session is committed action by action: say what broke, keep going
                self._panel_error(name, exc)
            imgui.end()
        st.rects = st.next_rects
        st.gl.screen.use()  # the UI draws into the window's framebuffer after us

    def _bare_frame(self) -> bool:
        if not self.bare_blocks or "measure" not in self.state.marks:
            return False
        if self._measured_from is None:
            self._measured_from = self._frames
        return (self._frames - self._measured_from) // self.bare_blocks % 2 == 1

    def _gui_bare(self) -> None:
        """A bare imgui frame: one empty window over the whole framebuffer (as `bench._BARE` draws)."""
        from imgui_bundle import imgui

        io = imgui.get_io()
        imgui.set_next_window_pos((0, 0), imgui.Cond_.always)
        imgui.set_next_window_size((io.display_size.x, io.display_size.y), imgui.Cond_.always)
        imgui.begin("bare", None, imgui.WindowFlags_.no_decoration | imgui.WindowFlags_.no_move
                    | imgui.WindowFlags_.no_saved_settings)
        imgui.text("an empty imgui-bundle window")
        imgui.end()
        self.state.gl.screen.use()

    def _panel_error(self, panel: str, exc: Exception) -> None:
        message = f"{panel}: {type(exc).__name__}: {exc}"
        if message != self.state.last_error:  # once per distinct error, not every frame
            print(traceback.format_exc(), file=sys.stderr)
            self.state.last_error = message
        self.state.status = message


def ui_samples() -> int:
    """The window's MSAA samples: 0 unless ``MIMESYS_STUDIO_MSAA=N`` asks for N (hello_imgui's own
    choice is 8 where the GL allows). ImGui anti-aliases its text and shapes itself, and the studio's
    3D pictures are anti-aliased offscreen: multisampling the window changes almost no pixel of the
    studio, while Mesa's llvmpipe pays for every sample of every pixel — a studio frame took 26 ms
    with it here (1600x900, two cores) and 10.5 ms without, a bare ImGui frame 22 and 8."""
    import os

    forced = os.environ.get("MIMESYS_STUDIO_MSAA", "").strip()
    if not forced:
        return 0
    try:
        n = int(forced)
    except ValueError:
        raise EvolutionError(f"MIMESYS_STUDIO_MSAA={forced!r}: expected a number of samples (0: off)") from None
    if n < 0:
        raise EvolutionError(f"MIMESYS_STUDIO_MSAA={forced!r}: samples are 0 (off) or more")
    return n


def _advance_time(st: AppState, dt: float) -> None:
    if st.play and st.drag is None:
        st.phase = (st.phase + dt / PERIOD_S) % 1.0
        st.time = 1.0 - abs(1.0 - 2.0 * st.phase)  # 0 → 1 → 0
