"""GL contexts behind one interface: headless (EGL standalone + FBO) and window (glfw).

Both give ``.ctx`` (a moderngl context), ``.size``, ``.poll() -> bool`` (False once
the user closed the window), ``.present(fbo)`` (a window shows the resolved frame;
headless does nothing) and ``.release()``.
"""

from __future__ import annotations

import os

from ..errors import RenderError, require
from ..heap import keep_freed_memory

__all__ = ["HeadlessContext", "WindowContext", "create_context", "display_available"]


def display_available() -> bool:
    """True where a window can be opened (an X or Wayland display is set)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class HeadlessContext:
    kind = "headless"

    def __init__(self, size: tuple[int, int] = (1280, 720)):
        import moderngl

        keep_freed_memory()  # the driver's per-frame memory reused, not faulted in anew (runtime.heap)
        self.size = (int(size[0]), int(size[1]))
        try:
            self.ctx = moderngl.create_standalone_context(backend="egl")
        except Exception as egl_exc:
            try:  # GLX/WGL/CGL standalone where EGL is missing
                self.ctx = moderngl.create_standalone_context()
            except Exception:
                raise RenderError(
                    f"cannot create a headless OpenGL context ({egl_exc}); on Debian install "
                    "libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri"
                ) from egl_exc
        if self.ctx.version_code < 330:
            raise RenderError(f"OpenGL 3.3 or newer is needed, this context is {self.ctx.version_code}")

    def poll(self) -> bool:
        return True

    def present(self, fbo) -> None:
        pass

    def release(self) -> None:
        self.ctx.release()


class WindowContext:
    """A glfw window. Mouse drag orbits, wheel zooms, Esc or Q closes; `events` collects them."""

    kind = "window"

    def __init__(self, size: tuple[int, int] = (1280, 720), title: str = "Mimesys", vsync: bool = True):
        import moderngl

        glfw = require("glfw", "window", "window output")
        keep_freed_memory()
        self.glfw = glfw
        if not glfw.init():
            raise RenderError("glfw could not initialise: no display? (use png://, video:// or null://)")
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        self.window = glfw.create_window(int(size[0]), int(size[1]), title, None, None)
        if not self.window:
            glfw.terminate()
            raise RenderError("glfw could not open a window")
        glfw.make_context_current(self.window)
        glfw.swap_interval(1 if vsync else 0)
        self.ctx = moderngl.create_context()
        self.size = glfw.get_framebuffer_size(self.window)
        self.orbit = [0.0, 0.0]
        self.zoom = 1.0
        self.keys: list[int] = []
        self._last = None
        glfw.set_cursor_pos_callback(self.window, self._on_cursor)
        glfw.set_scroll_callback(self.window, self._on_scroll)
        glfw.set_key_callback(self.window, self._on_key)

    def _on_cursor(self, window, x, y) -> None:
        if self.glfw.get_mouse_button(window, self.glfw.MOUSE_BUTTON_LEFT) == self.glfw.PRESS:
            if self._last is not None:
                self.orbit[0] -= (x - self._last[0]) * 0.4
                self.orbit[1] += (y - self._last[1]) * 0.4
            self._last = (x, y)
        else:
            self._last = None

    def _on_scroll(self, window, dx, dy) -> None:
        self.zoom *= 1.1 ** dy

    def _on_key(self, window, key, scancode, action, mods) -> None:
        if action == self.glfw.PRESS:
            if key in (self.glfw.KEY_ESCAPE, self.glfw.KEY_Q):
                self.glfw.set_window_should_close(window, True)
            self.keys.append(key)

    def take_input(self) -> tuple[float, float, float]:
        """(d_yaw, d_pitch, zoom factor) accumulated since the last call."""
        out = (self.orbit[0], self.orbit[1], self.zoom)
        self.orbit = [0.0, 0.0]
        self.zoom = 1.0
        return out

    def poll(self) -> bool:
        self.glfw.poll_events()
        self.size = tuple(self.glfw.get_framebuffer_size(self.window))
        return not self.glfw.window_should_close(self.window)

    def present(self, fbo) -> None:
        """Show the frame in `fbo` (the renderer's output): copy it to the window and swap."""
        self.show(fbo)
        self.swap()

    def show(self, fbo) -> None:
        """Copy the frame to the window's back buffer (``swap()`` shows it)."""
        self.ctx.copy_framebuffer(self.ctx.screen, fbo)

    def swap(self) -> None:
        self.glfw.swap_buffers(self.window)

    def read_screen(self) -> "np.ndarray":
        """(H, W, 3) uint8 of the window's back buffer, top row first (after show(), before swap())."""
        import numpy as np

        w, h = self.glfw.get_framebuffer_size(self.window)
        data = self.ctx.screen.read(viewport=(0, 0, w, h), components=3, alignment=1)
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    def release(self) -> None:
        self.ctx.release()
        self.glfw.destroy_window(self.window)
        self.glfw.terminate()


def create_context(kind: str = "headless", size: tuple[int, int] = (1280, 720), **kwargs):
    if kind == "headless":
        return HeadlessContext(size)
    if kind == "window":
        return WindowContext(size, **kwargs)
    raise ValueError(f"unknown context kind {kind!r}: expected 'headless' or 'window'")
