"""The studio's pictures copied into the window's framebuffer, not drawn by ImGui as textured quads.

`imgui.image` draws a picture as a textured, blended quad. On Mesa's llvmpipe that quad is
shaded pixel by pixel through the general path (a tile holding any other primitive — a
glyph, a frame's border, the 3D view's overlay — cannot use the fast rectangle path): the
nine thumbnails and the 3D view (0.6 Mpixel) cost a studio frame 3.6 ms here (1600×900 window,
two cores, no multisampling: 10.4 ms with them, 6.7 without), a copy of the same pixels 1.3 ms.
Nothing is blended in them (they are opaque, one texel a pixel), so a copy gives the same
pixels: `Pictures.image` keeps the layout and the item (an `imgui.dummy` of the same size:
clicks, hovering and the overlays drawn over it work as before) and notes the texture, its
rectangle and the window's clip rectangle; `Pictures.flush`, called after the GUI code and
before ImGui renders (`RunnerCallbacks.before_imgui_render`), blits each into the window's
framebuffer (a copy of the pixels, scissored to the clip rectangle). ImGui
then draws the frame over them: borders, overlays, tooltips and popups stay on top.

Where the GL entry points cannot be had (no libGL to ask), in a multisampled window (a copy into it
is not allowed), or with ``MIMESYS_STUDIO_BLIT=0`` (a driver that copies wrongly; the tests'
reference), `image` is `imgui.image`.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

from .state import window_px

__all__ = ["Pictures"]

GL_READ_FRAMEBUFFER = 0x8CA8
GL_DRAW_FRAMEBUFFER = 0x8CA9
GL_COLOR_BUFFER_BIT = 0x4000
GL_NEAREST = 0x2600
GL_LINEAR = 0x2601
GL_SCISSOR_TEST = 0x0C11


def _gl():
    """The four GL functions a blit needs, from the process's libGL (dispatched to the current
    context), or None."""
    for name in ("libGL.so.1", ctypes.util.find_library("GL"), "libOpenGL.so.0"):
        if not name:
            continue
        try:
            lib = ctypes.CDLL(name)
            fns = (lib.glBindFramebuffer, lib.glBlitFramebuffer, lib.glScissor, lib.glEnable, lib.glDisable)
        except (OSError, AttributeError):
            continue
        bind, blit, scissor, enable, disable = fns
        bind.argtypes = [ctypes.c_uint, ctypes.c_uint]
        blit.argtypes = [ctypes.c_int] * 8 + [ctypes.c_uint, ctypes.c_uint]
        scissor.argtypes = [ctypes.c_int] * 4
        enable.argtypes = disable.argtypes = [ctypes.c_uint]
        for f in fns:
            f.restype = None
        return bind, blit, scissor, enable, disable
    return None


class Pictures:
    """Pictures of this frame, copied into `screen` (the window's framebuffer) before ImGui draws.

    ctx    : the window's moderngl context
    screen : its framebuffer (`ctx.detect_framebuffer()`)
    copy   : False: ImGui draws the pictures (a multisampled window)
    """

    KEEP = 120  # frames a texture's read framebuffer outlives its last use

    def __init__(self, ctx, screen, copy: bool = True):
        self.ctx, self.screen = ctx, screen
        self.gl = _gl() if copy and os.environ.get("MIMESYS_STUDIO_BLIT", "").strip() != "0" else None
        self.pending: list = []  # (texture, (x, y, w, h), (clip x0, y0, x1, y1)) in screen units
        self._fbos: dict = {}  # id(texture) → [texture, framebuffer, frame last used]
        self._frame = 0
        self.copied = 0  # pictures copied so far

    def image(self, tex, size) -> None:
        """In place of ``imgui.image(tex, size, (0, 1), (1, 0))``: `tex` (GL rows bottom first) shown
        upright in a `size` rectangle at the cursor."""
        from imgui_bundle import imgui

        if self.gl is None:
            imgui.image(imgui.ImTextureRef(tex.glo), size, (0, 1), (1, 0))
            return
        p = imgui.get_cursor_screen_pos()
        dl = imgui.get_window_draw_list()
        lo, hi = dl.get_clip_rect_min(), dl.get_clip_rect_max()
        imgui.dummy(size)
        if imgui.is_item_visible():
            self.pending.append((tex, (p.x, p.y, float(size[0]), float(size[1])), (lo.x, lo.y, hi.x, hi.y)))

    def flush(self) -> None:
        """Blit this frame's pictures into the window's framebuffer (before ImGui renders over them)."""
        from imgui_bundle import imgui

        pending, self.pending = self.pending, []
        self._frame += 1
        if self.gl is None or not pending:
            self._expire()
            return
        bind, blit, scissor, enable, disable = self.gl
        io = imgui.get_io()
        sx, sy = io.display_framebuffer_scale.x, io.display_framebuffer_scale.y
        fb_h = window_px()[1]  # the window's now (a resized window's `screen.size` is its first)
        bind(GL_DRAW_FRAMEBUFFER, self.screen.glo)
        enable(GL_SCISSOR_TEST)
        try:
            for tex, (x, y, w, h), (cx0, cy0, cx1, cy1) in pending:
                fbo = self._fbo(tex)
                x0, x1 = round(x * sx), round((x + w) * sx)
                y0, y1 = fb_h - round((y + h) * sy), fb_h - round(y * sy)  # GL's rows: bottom first
                kx0, kx1 = round(max(cx0, x) * sx), round(min(cx1, x + w) * sx)
                ky0, ky1 = fb_h - round(min(cy1, y + h) * sy), fb_h - round(max(cy0, y) * sy)
                if kx1 <= kx0 or ky1 <= ky0:
                    continue
                scissor(kx0, ky0, kx1 - kx0, ky1 - ky0)
                bind(GL_READ_FRAMEBUFFER, fbo.glo)
                tw, th = tex.size
                same = (x1 - x0, y1 - y0) == (tw, th)
                blit(0, 0, tw, th, x0, y0, x1, y1, GL_COLOR_BUFFER_BIT, GL_NEAREST if same else GL_LINEAR)
                self.copied += 1
        finally:
            disable(GL_SCISSOR_TEST)
            self.screen.use()  # both bindings back to the window's, as moderngl and ImGui expect
        self._expire()

    def _fbo(self, tex):
        got = self._fbos.get(id(tex))
        if got is None or got[0] is not tex:
            got = self._fbos[id(tex)] = [tex, self.ctx.framebuffer(color_attachments=[tex]), self._frame]
        got[2] = self._frame
        return got[1]

    def _expire(self) -> None:
        """Release the read framebuffers of textures not shown for `KEEP` frames (the texture itself is its
        owner's: the thumbnails' books and the 3D view's cache release theirs)."""
        old = [k for k, (_, _, used) in self._fbos.items() if self._frame - used > self.KEEP]
        for k in old:
            self._fbos.pop(k)[1].release()

    def release(self) -> None:
        for _, fbo, _ in self._fbos.values():
            fbo.release()
        self._fbos.clear()
        self.pending = []
