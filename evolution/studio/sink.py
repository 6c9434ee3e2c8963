"""Script input into ImGui's event queue: what the glfw backend does for real input."""

from __future__ import annotations

from .script import KEY_NAMES

__all__ = ["ScriptSink"]


class ScriptSink:
    """Script input into ImGui's event queue (what the glfw backend does for real input)."""

    def __init__(self, app):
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

    def resize(self, w, h):
        from imgui_bundle import hello_imgui

        hello_imgui.change_window_size((int(w), int(h)))

    def size(self) -> tuple[int, int]:
        """The window's size now (ImGui's display size)."""
        io = self._io()
        return round(io.display_size.x), round(io.display_size.y)

    def screenshot(self, name, crop):
        self.app._pending_shot = (name, crop, False)

    def settled(self):
        gl = self.app.state.gl
        return gl.thumbs.complete() if gl.ctx is not None else False

    def mark(self, note):
        st = self.app.state
        st.marks[note] = len(st.frame_times)


def _ignore(*_args) -> None:
    """A glfw callback that drops the event (scripted runs: the script is the only input)."""
