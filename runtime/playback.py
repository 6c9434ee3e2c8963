"""Playing weights over time through blend → render → outputs.

Both go through the frame pump (`runtime.pump`), like the live show.
``render_timeline`` is the offline, deterministic path (`OfflineClock`: every
slot at t = i / fps, nothing dropped, read-back pipelined one frame behind):
golden data for testers and the demo's video. ``play_window`` shows a timeline
in a window in real time (`WallClock`: frames at the display's pace sample the
time; the user orbits with the mouse and closes with Esc).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .blend import Blender
from .mesh import Mesh
from .motion import Library

WeightsAt = Callable[[float], np.ndarray]


@dataclass
class PlaybackReport:
    frames: int = 0
    files: list[Path] = field(default_factory=list)
    backend: str = ""
    renderer: str = "none"
    seconds: float = 0.0
    msaa: int = 0
    aa: str = "off"  # the renderer's anti-aliasing in words
    dropped: int = 0
    lod: int = 0  # the level of detail drawn (runtime.lod)
    lod_reason: str = ""

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


def render_timeline(mesh: Mesh, library: Library, weights_at: WeightsAt, *, duration: float, fps: float,
                    outputs: list[str], size=(1280, 720), blend: str | None = None,
                    positions_path: str | os.PathLike | None = None, contact_sheet: str | os.PathLike | None = None,
                    transparent: bool | None = None, on_frame=None, msaa: int | None = None,
                    supersample: float | None = None, timecode=None, sound=None,
                    lod=0, closeup=None) -> PlaybackReport:
    """Render frames i = 0 .. round(duration·fps) at t = i / fps to every output URL.

    positions_path : write ``positions`` and ``normals`` (frames, V, 3) float32 in the mesh's
                     vertex order (npz, streamed to disk frame by frame: memory stays flat);
                     the normals are those the renderer shades with
    transparent    : clear to alpha 0 (default: when an output is keyfill://)
    msaa, supersample : anti-aliasing (see Renderer; both None = the renderer's auto choice)
    timecode       : frame 0's `runtime.timecode.Timecode` (None: 00:00:00:00), in the movies' tmcd track
    sound          : (frame 0's time in ns, [(ns, rate, (n, channels) int16)]): audio chunks on that clock
                     for the movies (`runtime.outputs.audiotrack`; ``?audio=0`` leaves it out)
    lod            : the level of detail drawn, "auto" or 0, 1, 2 (`runtime.lod`); the positions are the
                     full mesh's whatever is drawn
    closeup        : (N, 3) points (the rig's closeup_points: the face) — the contact sheet's frames are
                     drawn again by a camera fitting them, a face close-up; None: the frames as output
    Only null:// outputs and no contact sheet: blends on the cpu without any GL context.
    """
    from .outputs import DISPLAYS, OutputError, open_output, parse_output_url, wants_alpha

    specs = [parse_output_url(u) for u in outputs]
    if any(s.kind in DISPLAYS for s in specs):
        raise ValueError("window:// plays in real time: use play_window (mimesys demo / perform)")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    if not (np.isfinite(duration) and duration >= 0):
        raise ValueError(f"duration must be a finite number of seconds >= 0, got {duration!r}")
    n_frames = int(round(duration * fps)) + 1
    report = PlaybackReport()
    headless = not (all(s.kind == "null" for s in specs) and contact_sheet is None)
    hc = renderer = reader = None
    if headless:
        from .render import HeadlessContext, Renderer

        hc = HeadlessContext(size)
    if transparent is None:
        transparent = any(wants_alpha(s) for s in specs)
    from .lod import for_drawing

    ctx = hc.ctx if hc else None
    drawn, drawn_library, report.lod, report.lod_reason = for_drawing(mesh, library, lod, ctx)
    draw = blender = None
    try:
        if drawn is not mesh:  # a level of detail is drawn; the full mesh is blended for the positions only
            draw = Blender(drawn, drawn_library, backend=blend, ctx=ctx)
            if positions_path:
                blender = Blender(mesh, library, backend=blend, ctx=ctx)
        else:
            draw = blender = Blender(mesh, library, backend=blend, ctx=ctx)
    except BaseException:
        if draw is not None:
            draw.release()
        raise
    blenders = [draw] if blender is None or blender is draw else [blender, draw]
    report.backend = draw.describe()
    if hc:
        renderer = Renderer(hc.ctx, drawn, draw.vertex_buffer, size=size, transparent=transparent,
                            samples=msaa, supersample=supersample)
        reader = renderer.reader()
        report.renderer = str(hc.ctx.info.get("GL_RENDERER"))
        report.msaa = renderer.samples
        report.aa = renderer.aa
    outs = [open_output(s, width=size[0], height=size[1], fps=fps, alpha=transparent) for s in specs]
    if sound is not None and sound[1]:
        for o in outs:
            if getattr(o, "enable_audio", lambda: False)():
                o.set_audio_clock(sound[0])
                for chunk in sound[1]:
                    o.add_audio(*chunk)
    positions = None
    if positions_path:
        from .outputs.npz import FrameArrays

        try:
            positions = FrameArrays(positions_path, n_frames, positions=(mesh.n_vertices, 3),
                                    normals=(mesh.n_vertices, 3))
        except BaseException:
            for o in outs:
                o.abort()
            raise
    sheet_frames = set(np.linspace(0, n_frames - 1, 12).round().astype(int).tolist()) if contact_sheet else set()
    thumbs: list[np.ndarray] = []
    from .pump import FramePump, OfflineClock

    close = None
    if sheet_frames and closeup is not None and renderer is not None:
        from .render import Camera

        close = Camera.fitting(closeup, aspect=min(size[0] / size[1], CLOSEUP_ASPECT), margin=CLOSEUP_MARGIN,
                               pitch=renderer.camera.pitch)

    def keep(info, image) -> None:
        if info.slot in sheet_frames and close is None:
            thumbs.append(image)

    failures: list[str] = []
    pump = FramePump(OfflineClock(fps, end=n_frames), outs, reader=reader, timecode=timecode,
                     on_failure=lambda out, line: failures.append(line), on_picture=keep if sheet_frames else None)
    t0 = time.perf_counter()
    try:
        for slot in pump.slots():
            i = slot.index
            w = weights_at(i / fps)
            for b in blenders:
                b.update(w)
            if positions is not None:
                p, n = blender.frame()
                positions.write(positions=p, normals=n)
            if renderer is not None:
                pump.deliver(slot, renderer.render())  # read back as it is handed on: the fbo is free again
                if close is not None and i in sheet_frames:
                    thumbs.append(_closeup(renderer, close))
            else:
                pump.deliver_picture(slot, _blank(size))
            if failures:  # offline there is no show to keep going: the first failure ends the render
                raise OutputError(failures[0])
            if on_frame:
                on_frame(i, n_frames)
        pump.finish()
        if failures:
            raise OutputError(failures[0])
        for o in outs:
            report.files += o.close()
            report.dropped += o.dropped
        if positions is not None:
            report.files.append(positions.close())
    except BaseException:
        for o in outs:
            o.abort()
        if positions is not None:
            positions.abort()
        raise
    finally:
        report.seconds = time.perf_counter() - t0
        report.frames = n_frames
        if renderer is not None:
            reader.release()
            renderer.release()
        for b in blenders:
            b.release()
        if hc:
            hc.release()
    if contact_sheet is not None and thumbs:
        report.files.append(write_contact_sheet(contact_sheet, thumbs))
    return report


CLOSEUP_MARGIN = 1.4  # the face close-up's room round the face lines' anchors (a raised brow stays in)
CLOSEUP_ASPECT = 4 / 3  # a close-up's width over height on the contact sheet


def _closeup(renderer, camera) -> np.ndarray:
    """The renderer's current frame drawn again by `camera`, read back, its middle 4:3 (a face is
    taller than a wide frame's sides: the camera fits its height, the sides are background)."""
    renderer.render(camera)
    image = renderer.read()
    h, w = image.shape[:2]
    keep = min(w, int(round(h * CLOSEUP_ASPECT)))
    x0 = (w - keep) // 2
    return np.ascontiguousarray(image[:, x0:x0 + keep])


_blank_cache: dict = {}


def _blank(size) -> np.ndarray:
    if size not in _blank_cache:
        _blank_cache[size] = np.zeros((size[1], size[0], 4), np.uint8)
    return _blank_cache[size]


def write_contact_sheet(path, images: list[np.ndarray], columns: int = 4, thumb_width: int = 400) -> Path:
    """A grid of downscaled frames as one PNG (written atomically)."""
    from PIL import Image

    p = Path(path)
    h, w = images[0].shape[:2]
    tw, th = thumb_width, int(round(thumb_width * h / w))
    rows = (len(images) + columns - 1) // columns
    sheet = Image.new("RGB", (columns * tw, rows * th), (20, 24, 32))
    for i, img in enumerate(images):
        thumb = Image.fromarray(img[..., :3]).resize((tw, th), Image.LANCZOS)
        sheet.paste(thumb, ((i % columns) * tw, (i // columns) * th))
    tmp = p.with_name(p.name + ".partial.png")
    sheet.save(tmp)
    os.replace(tmp, p)
    return p


def play_window(mesh: Mesh, library: Library, weights_at: WeightsAt, *, duration: float | None, loop_length: float,
                size=(1280, 720), blend: str | None = None, title: str = "Mimesys", msaa: int | None = None,
                supersample: float | None = None, on_frame=None) -> PlaybackReport:
    """Show the timeline in a window in real time, looping, until closed or `duration` seconds pass.

    on_frame(i, window) : called after frame i is on the window's back buffer, before the
    swap (``window.read_screen()`` reads what is shown).
    """
    from .render import Renderer, WindowContext

    wc = WindowContext(size, title=title)
    report = PlaybackReport()
    blender = Blender(mesh, library, backend=blend, ctx=wc.ctx)
    aa = dict(samples=msaa, supersample=supersample)
    renderer = Renderer(wc.ctx, mesh, blender.vertex_buffer, size=wc.size, **aa)
    report.backend = blender.describe()
    report.renderer = str(wc.ctx.info.get("GL_RENDERER"))
    report.msaa = renderer.samples
    report.aa = renderer.aa
    from .pump import FramePump, WallClock

    pump = FramePump(WallClock(60, duration=duration))  # the window is a display, not an output: no read-back
    start = time.perf_counter()
    try:
        for slot in pump.slots():
            if not wc.poll():
                break
            now = (slot.start_ns - pump.clock.t0_ns) / 1e9
            if tuple(wc.size) != renderer.size and min(wc.size) > 0:  # the window was resized
                camera = renderer.camera
                renderer.release()
                renderer = Renderer(wc.ctx, mesh, blender.vertex_buffer, size=wc.size, **aa)
                renderer.camera = camera
            d_yaw, d_pitch, zoom = wc.take_input()
            renderer.camera.orbit(d_yaw, d_pitch)
            renderer.camera.zoom(zoom)
            blender.update(weights_at(now % loop_length if loop_length > 0 else now))
            wc.show(renderer.render())
            if on_frame:
                on_frame(report.frames, wc)
            wc.swap()
            pump.deliver(slot, None)
            report.frames += 1
    finally:
        report.seconds = time.perf_counter() - start
        renderer.release()
        blender.release()
        wc.release()
    return report
