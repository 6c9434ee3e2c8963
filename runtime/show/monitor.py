"""The show monitor (``perform --monitor``): devices, one device's channels as bars, active expressions.

In the show window it is a panel over the character, toggled with F1 (Tab
picks the device whose channels are shown); it is drawn on the window only,
never into the frame outputs. In a terminal the same text replaces the
one-line status, refreshed in place, and the same keys work there: the
terminal is put in cbreak mode while the show runs (Ctrl-C still ends it) and
its keys are read without waiting, once per refresh. The panel is re-drawn a
few times a second, not every frame: text rendering must not cost the show
frames.

The latency row is the last ~1000 reads the frames used: from each
datagram's arrival at the socket (or the serial read) to the frame that used
it, and to that frame handed to the outputs, p50 and p99.
"""

from __future__ import annotations

import os
import select
import sys
import time

import numpy as np

BAR = 24
MAX_CHANNELS = 24


class Ranges:
    """Running min/max per channel, so a bar shows any channel (degrees, metres, 0..1) over what it spans."""

    def __init__(self):
        self.lo: dict[str, float] = {}
        self.hi: dict[str, float] = {}

    def fraction(self, name: str, v: float) -> float:
        lo = min(self.lo.get(name, 0.0), v)
        hi = max(self.hi.get(name, 1.0), v)
        self.lo[name], self.hi[name] = lo, hi
        return (v - lo) / (hi - lo) if hi > lo else 0.0


def monitor_rows(show, device_index: int = 0, ranges: Ranges | None = None) -> list[tuple]:
    """The monitor's content right now: rows of (label, bar fraction or None, text)."""
    ranges = ranges or Ranges()
    st = show.stats
    secs = max(1e-9, (time.monotonic_ns() - show.t0_ns) / 1e9) if show.t0_ns else 0.0
    rows = [(f"{st.frames} frames", None, f"{st.frames / secs if secs else 0:5.1f} fps, dropped {st.dropped}")]
    to_frame, to_output = st.recent_to_frame_ms.summary(), st.recent_to_output_ms.summary()
    rows.append(("latency", None, "no input yet" if to_frame["p50"] is None else
                 f"in→frame p50 {to_frame['p50']:.1f} ms p99 {to_frame['p99']:.1f} ms, "
                 f"in→output p50 {to_output['p50']:.1f} ms p99 {to_output['p99']:.1f} ms"))
    record = show.record_status()
    if record is not None:
        rows.append(("take", None, record))
    alert = show.output_status() if hasattr(show, "output_status") else None
    if alert:
        rows.append(("outputs", None, alert))
    pump = getattr(show, "pump", None)
    if pump is not None and pump.last is not None:
        rows.append(("timecode", None, f"{pump.last.timecode} (slot {pump.last.slot})"))
    muted = getattr(show, "muted", frozenset())
    for d in show.devices:
        c = d.counters
        state = f"muted ({d.state.value})" if d.alias in muted else d.state.value
        refused = f", {c.channels_refused} refused (over {d.max_channels} names)" if c.channels_refused else ""
        rows.append((f"{d.alias}: {state}", None,
                     f"{c.samples} samples, {c.parse_errors} errors, {c.reconnects} reconnects{refused}"))
    if show.devices:
        dev = show.devices[device_index % len(show.devices)]
        prefix = dev.alias + "."
        snap = show.store.snapshot()
        names = sorted(snap.channels(dev.alias))
        rows.append((f"-- {dev.alias}", None, f"{len(names)} channels (Tab: next device)"))
        for n in names[:MAX_CHANNELS]:
            v = snap.values[n].value
            label = n[len(prefix):]
            if isinstance(v, tuple):
                rows.append((label, None, ", ".join(f"{x:.3f}" for x in v[:4])))
            elif isinstance(v, (int, float)) and np.isfinite(v):
                rows.append((label, ranges.fraction(n, float(v)), f"{float(v):.3f}"))
        if len(names) > MAX_CHANNELS:
            rows.append((f"... {len(names) - MAX_CHANNELS} more", None, ""))
    active = show.pipeline.expressions.active()
    rows.append(("expressions", None, ", ".join(f"{k} {v:.2f}" for k, v in active.items()) or "none"))
    held = show.pipeline.overrides.active()
    if held:
        rows.append(("held", None, ", ".join(f"{show.names[k]} {v:.2f}" for k, v in held.items())))
    return rows


def monitor_lines(show, device_index: int = 0, width: int = 100, ranges: Ranges | None = None) -> list[str]:
    """The monitor as text lines (the terminal form)."""
    out = []
    for label, frac, text in monitor_rows(show, device_index, ranges):
        bar = "" if frac is None else "[" + "#" * int(round(frac * BAR)) + " " * (BAR - int(round(frac * BAR))) + "] "
        out.append(f"{label:<22} {bar}{text}"[:width])
    return out


def _font(size: int):
    from PIL import ImageFont

    for path in ("/usr/share/fonts/truetype/dejavu/DejaVuSansMono.ttf", "DejaVuSansMono.ttf"):
        try:
            return ImageFont.truetype(path, size)
        except OSError:
            continue
    return ImageFont.load_default()


def panel_image(rows: list[tuple]) -> np.ndarray:
    """(H, W, 4) uint8 premultiplied RGBA: labels, bars and values on a translucent dark panel."""
    from PIL import Image, ImageDraw

    font = _font(13)
    line_h, label_w, bar_w = 17, 170, 150
    text_w = max([int(font.getlength(t)) for _, _, t in rows] + [40])
    w, h = 12 + label_w + bar_w + 10 + text_w, 10 + line_h * len(rows)
    img = Image.new("RGBA", (w, h), (12, 14, 20, 205))
    draw = ImageDraw.Draw(img)
    for i, (label, frac, text) in enumerate(rows):
        y = 5 + i * line_h
        draw.text((6, y), label, fill=(235, 240, 245, 255), font=font)
        x = 6 + label_w
        if frac is not None:
            draw.rectangle((x, y + 3, x + bar_w, y + line_h - 4), outline=(90, 100, 120, 255))
            draw.rectangle((x, y + 3, x + int(frac * bar_w), y + line_h - 4), fill=(120, 200, 140, 255))
            x += bar_w + 10
        draw.text((x, y), text, fill=(200, 210, 220, 255), font=font)
    a = np.asarray(img, np.float32)
    a[..., :3] *= a[..., 3:4] / 255.0  # premultiplied, for ONE, ONE_MINUS_SRC_ALPHA blending
    return a.astype(np.uint8)


class WindowMonitor:
    """Draws the panel over the window's default framebuffer."""

    def __init__(self, ctx, every: float = 0.2):
        from ..shaders import load_shader

        self.ctx = ctx
        self.program = ctx.program(vertex_shader=load_shader("overlay.vert"),
                                   fragment_shader=load_shader("overlay.frag"))
        self.vao = ctx.vertex_array(self.program, [])
        self.texture = None
        self.every = every
        self._last = 0.0
        self.visible = True
        self.device = 0
        self.ranges = Ranges()

    def draw(self, show, screen_size) -> None:
        if not self.visible:
            return
        now = time.monotonic()
        if self.texture is None or now - self._last >= self.every:
            self._last = now
            img = panel_image(monitor_rows(show, self.device, self.ranges))
            h, w = img.shape[:2]
            if self.texture is None or self.texture.size != (w, h):
                if self.texture is not None:
                    self.texture.release()
                self.texture = self.ctx.texture((w, h), 4)
            self.texture.write(np.ascontiguousarray(img).tobytes())
        sw, sh = screen_size
        w, h = self.texture.size
        x0, y1 = -1.0 + 16 / sw, 1.0 - 16 / sh
        x1, y0 = x0 + 2.0 * w / sw, y1 - 2.0 * h / sh
        ctx = self.ctx
        ctx.screen.use()
        ctx.viewport = (0, 0, sw, sh)
        ctx.enable(ctx.BLEND)
        ctx.blend_func = ctx.ONE, ctx.ONE_MINUS_SRC_ALPHA
        self.texture.use(0)
        self.program["u_panel"] = 0
        self.program["u_rect"] = (x0, y0, x1, y1)
        self.vao.render(ctx.TRIANGLES, vertices=6)
        ctx.disable(ctx.BLEND)

    def release(self) -> None:
        for obj in (self.vao, self.program, self.texture):
            if obj is not None:
                obj.release()


F1_SEQUENCES = (b"\x1bOP", b"\x1b[11~", b"\x1b[[A")  # xterm and most emulators, vt220/rxvt, the Linux console


def parse_keys(data: bytes) -> list[str]:
    """The monitor's keys in bytes a terminal sent: "tab" and "f1", in order (anything else is ignored)."""
    keys, i = [], 0
    while i < len(data):
        if data[i:i + 1] == b"\t":
            keys.append("tab")
            i += 1
            continue
        for seq in F1_SEQUENCES:
            if data.startswith(seq, i):
                keys.append("f1")
                i += len(seq)
                break
        else:
            i += 1
    return keys


class TerminalKeys:
    """Keys from a terminal without waiting: cbreak mode (no line buffering, no echo; Ctrl-C still
    interrupts) until `close`, which puts the terminal back as it was."""

    def __init__(self, fd: int):
        import termios
        import tty

        self.fd = fd
        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)

    def read(self) -> list[str]:
        if self.fd is None or not select.select([self.fd], [], [], 0)[0]:
            return []
        try:
            data = os.read(self.fd, 256)
        except OSError:
            return []
        return parse_keys(data)

    def close(self) -> None:
        import termios

        if self.fd is not None:
            try:
                termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            except termios.error:
                pass
            self.fd = None


class TerminalMonitor:
    """The monitor's text in a terminal, redrawn in place (a pipe gets nothing). Tab shows the next
    device's channels, F1 hides and shows the panel (keys from `stdin` when it is a terminal)."""

    def __init__(self, stream=None, every: float = 0.25, stdin=None):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty()
        self.every = every
        self._last = 0.0
        self._lines = 0
        self.ranges = Ranges()
        self.visible = True
        self.keys = None
        stdin = sys.stdin if stdin is None else stdin
        if self.enabled:
            try:
                if stdin.isatty():
                    self.keys = TerminalKeys(stdin.fileno())
            except (AttributeError, OSError, ValueError):
                self.keys = None  # no terminal to read keys from: the panel says so

    def _keys(self, show) -> None:
        for key in self.keys.read() if self.keys is not None else ():
            if key == "tab":
                show.monitor_device += 1
                if show.window_monitor is not None:
                    show.window_monitor.device = show.monitor_device
            elif key == "f1":
                self.visible = not self.visible
                self._last = 0.0

    def update(self, show, device_index: int | None = None) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < self.every:
            return
        self._last = now
        self._keys(show)
        if self.visible:
            lines = monitor_lines(show, show.monitor_device, width=110, ranges=self.ranges)
            if self.keys is None:  # no keys from this terminal: only the show window's Tab, if there is one
                hint = "(Tab in the show window: next device)" if show.window is not None else ""
                lines = [ln.replace(" (Tab: next device)", f" {hint}".rstrip()) for ln in lines]
        else:
            lines = ["monitor hidden (F1 shows it)"]
        up = f"\x1b[{self._lines}F" if self._lines else ""
        self.stream.write(up + "".join(f"{ln}\x1b[K\n" for ln in lines) + "\x1b[J")
        self.stream.flush()
        self._lines = len(lines)

    def close(self) -> None:
        if self.keys is not None:
            self.keys.close()
            self.keys = None
