"""The studio's window backgrounds as the clear colour: the same picture, without a blended quad under every pixel.

The four windows tile the whole framebuffer. Drawn by ImGui, each window's background is a
translucent quad (``WindowBg``, alpha 0.86) blended over the runner's clear colour, under
everything else the window draws. Mesa's llvmpipe rasterizes a 64×64 tile with its fast
(linear) path only while every primitive in it is a rectangle; one triangle in the tile (a
glyph's neighbour circle, a checkmark, an anti-aliased line, the 3D view's overlay) sends the
whole tile, background quad and pictures included, through the general shader path. With the
studio's widgets in most tiles, the four backgrounds cost about 25 ms of CPU a frame here
(llvmpipe, 2 cores; an empty ImGui window's whole frame about 40).

So the windows draw no background (their background alpha is 0: ImGui skips the quad, the
borders stay) and the frame is cleared to what the background blended over the clear colour
gives (`composite`). Two places showed the clear colour itself and are put back as they were,
in the background draw list under the windows: the strip under each (translucent) title bar,
which the background does not cover, and the pixels outside its rounded bottom corners (the
clear colour, then the background's rounded corner over it, in each corner's square). `CLEAR` is
what the runner clears with.
"""

from __future__ import annotations

__all__ = ["composite", "begin_frame", "CLEAR"]

CLEAR = (0.0, 0.0, 0.0, 0.0)  # hello_imgui's default clear colour (transparent black)


def _blend8(src: int, alpha: int, dst: int) -> int:
    """One 8-bit channel of src over dst at alpha (all 0..255), rounded as the rasterizer's unorm8 blend."""
    return (src * alpha + dst * (255 - alpha) + 127) // 255


def composite(window_bg: int, clear=CLEAR) -> tuple[float, float, float, float]:
    """The RGBA (0..1) of a window background `window_bg` (ImGui's packed ABGR) blended over `clear`:
    the clear colour that shows the same pixels as the background quad did."""
    alpha = (window_bg >> 24) & 0xFF
    channels = [_blend8((window_bg >> (8 * k)) & 0xFF, alpha, round(255 * clear[k])) for k in range(3)]
    a = alpha + round(255 * clear[3]) * (255 - alpha) // 255  # the backend blends alpha (ONE, 1 − src alpha)
    return tuple(c / 255.0 for c in channels) + (a / 255.0,)


def begin_frame(windows) -> None:
    """Before the windows: the clear colour and the rounded corners for `windows` [(pos, size)] in
    pixels; each window is then begun after ``imgui.set_next_window_bg_alpha(0.0)``."""
    from imgui_bundle import hello_imgui, imgui

    style = imgui.get_style()
    bg = imgui.get_color_u32(imgui.Col_.window_bg)
    clear = imgui.ImVec4(*composite(bg))
    params = hello_imgui.get_runner_params().imgui_window_params
    if tuple(params.background_color) != tuple(clear):
        params.background_color = clear
    if not windows:
        return
    dl = imgui.get_background_draw_list()
    clear_rgb = 0xFF000000 | _pack(CLEAR)  # opaque: a blend over it gives what a blend over the clear gave
    title = imgui.get_frame_height()  # the title bar, which the background does not cover
    r = float(style.window_rounding)
    e = r + 1.0  # a rounded corner's square, with its anti-aliased fringe
    for (x, y), (w, h) in windows:
        x1, y1 = x + w, y + h
        dl.add_rect_filled((x, y), (x1, y + title), clear_rgb)  # under the (translucent) title bar
        if r <= 0.0:
            continue
        for cx in (x, x1 - e):
            dl.add_rect_filled((cx, y1 - e), (cx + e, y1), clear_rgb)
            dl.push_clip_rect((cx, y1 - e), (cx + e, y1))
            dl.add_rect_filled((x, y + title), (x1, y1), bg, r, imgui.ImDrawFlags_.round_bottom)
            dl.pop_clip_rect()


def _pack(rgba) -> int:
    """RGB (0..1) → ImGui's packed ABGR without alpha."""
    return sum(int(round(255 * c)) << (8 * k) for k, c in enumerate(rgba[:3]))
