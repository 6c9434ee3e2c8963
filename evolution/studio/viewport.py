"""The studio's 3D view: the focused individual (or two side by side), its Active Line
and main points, orbit and zoom, dragging a main point, picking anchors, the view options.

A mixin of ``StudioApp`` (``app.py``).
"""

from __future__ import annotations

import numpy as np

from .pick import pick_vertex, project, ray, screen_delta_to_world

__all__ = ["Viewport"]

WHITE, YELLOW, CYAN, RED = 0xFFFFFFFF, 0xFF33DDFF, 0xFFFFDD55, 0xFF4444FF  # ImGui ABGR


class Viewport:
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
