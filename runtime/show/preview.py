"""``preview://``: the operator's window, the program picture scaled to fit with the monitor over it.

The program is drawn at the outputs' size into the renderer's framebuffer; the
preview only copies it into a texture and draws that letterboxed into the
window, then the monitor panel (`runtime.show.monitor.WindowMonitor`) over it,
so nothing of the preview reaches the program outputs. It never moves the
program's camera (drag and wheel are ignored), and closing it (Esc, the window's
button) hides it: the show and its outputs go on until Ctrl-C or --duration.
"""

from __future__ import annotations

import logging

log = logging.getLogger("mimesys.show")


class Preview:
    """The preview of a show whose GL context is `window`'s (a `WindowContext`)."""

    def __init__(self, spec, window):
        self.spec = spec
        self.window = window
        self.hidden = False
        self._texture = None
        self._blit = None  # (program, vertex array) of the textured quad

    @property
    def monitor(self) -> bool:
        return bool(self.spec.options["monitor"])

    def poll(self, on_keys) -> bool:
        """Events of the window (keys go to `on_keys(window)`); always True: the show goes on."""
        w = self.window
        if self.hidden:
            return True
        if not w.poll():
            w.glfw.set_window_should_close(w.window, False)
            w.glfw.hide_window(w.window)
            self.hidden = True
            log.warning("preview closed; the show goes on (Ctrl-C ends it)")
            return True
        on_keys(w)
        w.take_input()  # drag and wheel are the preview's, not the program's
        return True

    def present(self, fbo, size, monitor=None, show=None) -> None:
        """The program in `fbo` ((width, height) `size`) into the window, `monitor` over it, then swap."""
        if self.hidden:
            return
        w = self.window
        ctx = w.ctx
        if self._texture is None or self._texture.size != tuple(size):
            if self._texture is not None:
                self._texture.release()
            self._texture = ctx.texture(tuple(size), 4)
        ctx.copy_framebuffer(self._texture, fbo)
        ctx.screen.use()
        sw, sh = w.size
        ctx.viewport = (0, 0, sw, sh)
        ctx.screen.clear(0.0, 0.0, 0.0, 1.0)
        self._draw(ctx, (sw, sh))
        if monitor is not None:
            monitor.draw(show, (sw, sh))
        w.glfw.swap_buffers(w.window)

    def _draw(self, ctx, screen_size) -> None:
        """The texture (a framebuffer's copy: first row at the bottom) scaled into the screen, letterboxed."""
        from ..shaders import load_shader

        if self._blit is None:
            program = ctx.program(vertex_shader=load_shader("overlay.vert"),
                                  fragment_shader=load_shader("overlay.frag"))
            self._blit = (program, ctx.vertex_array(program, []))
        program, vao = self._blit
        sw, sh = screen_size
        tw, th = self._texture.size
        scale = min(sw / tw, sh / th)
        hw, hh = tw * scale / sw, th * scale / sh  # half extents in clip space
        self._texture.filter = (ctx.LINEAR, ctx.LINEAR)
        self._texture.use(0)
        program["u_panel"] = 0
        program["u_rect"] = (-hw, hh, hw, -hh)  # y flipped: the shader reads an image whose first row is its top
        vao.render(ctx.TRIANGLES, vertices=6)

    def release(self) -> None:
        for obj in (self._texture, *(self._blit or ())):
            if obj is not None:
                obj.release()
        self._texture = self._blit = None
