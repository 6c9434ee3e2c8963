"""The studio's left and middle panels: controls, the grid, the lineage, the line editor.

A mixin of ``StudioApp`` (``app.py``): it reads and changes the app's state and registers
each widget's rectangle with ``self._reg(id)`` for scripts.
"""

from __future__ import annotations

import json

from ..errors import EvolutionError
from ..lines import trace_line
from ..operators import SHAPES
from .model import LINKS

__all__ = ["Panels"]

GRID_TILE = 184
WHITE, YELLOW = 0xFFFFFFFF, 0xFF33DDFF  # ImGui ABGR


class Panels:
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
                _, s.qualities[k] = imgui.slider_float("##q", s.qualities[k], 0.0, 1.0, f"point {k}: q %.2f")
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
