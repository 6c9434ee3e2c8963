"""The show loop: device channels → mapping → weights → blend → render → outputs, live.

Each frame slot k has a deadline ``t0 + k / fps`` on the monotonic clock. At
the start of a frame the loop takes one snapshot of the `ChannelStore` (devices
write to it from their own threads; the loop never waits on a device), maps it
to weights, lets the layers (expressions, overrides, ...) adjust them, blends,
renders, and hands the frame to the frame pump (`runtime.pump`), which reads it
back and gives every output every slot with its timecode, never blocking. A frame
that starts more than a period late skips the slots it missed: they are counted
as dropped, never queued, so a slow moment costs frames, not latency; the frame
outputs hold the previous picture over them, so files keep the show's time.

The store stamps every sample as it enters (under its lock), so "a sample
that arrives before a frame starts is in that frame" holds by construction,
and a recorded take replays frame for frame (see `runtime.show.takes`).

Outputs: ``window://`` (a glfw window: drag orbits, wheel zooms, Esc closes
the show), ``preview://`` (the program picture with the monitor over it, for the
operator: it never changes the program and closing it ends only the preview),
``png://``, ``video://``, ``keyfill://``, ``null://`` (frames), and
``vmc://`` / ``osc://`` (weights over UDP, `runtime.show.netout`). With only
network outputs no GL context is made at all.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from devices.base import RETIRE_AFTER, ChannelStore, Device, DeviceState, Snapshot

from ..blend import Blender
from ..mesh import Mesh
from ..motion import Library
from .control import reload_refused
from .netout import is_weight_output, open_weight_output
from .pipeline import CONTROL, WINDOW, WeightPipeline
from .stats import LiveLine, ShowStats, device_stats
from .takes import END_SCHEMA, END_SCHEMA_NAME, END_TOPIC, SHOW_SCHEMA, SHOW_SCHEMA_NAME, SHOW_TOPIC, \
    WEIGHTS_SCHEMA, WEIGHTS_SCHEMA_NAME, WEIGHTS_TOPIC, encode_frame

log = logging.getLogger("mimesys.show")


@dataclass
class Frame:
    """What one frame did, handed to `Show.on_frame` callbacks (tests, benchmarks, monitors)."""

    index: int              # frame slot: its deadline is t0 + index / fps
    snapshot: Snapshot
    weights: np.ndarray     # (K,) float64 weights blended this frame (after the layers)
    start_ns: int           # snapshot time (monotonic ns)
    weights_ns: int         # when mapping and layers were done
    output_ns: int          # when the frame was handed on (read-back started, weights sent)
    timecode: str = ""      # the slot's SMPTE timecode


Layer = Callable[[Snapshot, np.ndarray, float], None]
"""``layer(snapshot, weights, t)`` adjusts the (K,) weights in place at show time t (s)."""


class _StopOnCtrlC:
    """While a show runs in the main thread, Ctrl-C (SIGINT) ends it at the next frame boundary instead of
    wherever the frame is: the take then holds whole frames, as many as the show counts (an interrupt
    between a frame's take message and its count left one frame in the take the summary did not count).
    A second Ctrl-C while the show winds down interrupts at once. Elsewhere (a thread) it does nothing."""

    def __init__(self, stop: threading.Event):
        import signal

        self.pressed = False
        self._previous = None
        self._stop = stop
        if threading.current_thread() is threading.main_thread():
            try:
                self._previous = signal.signal(signal.SIGINT, self._on_sigint)
            except (ValueError, OSError):  # pragma: no cover - no signals here
                self._previous = None

    def _on_sigint(self, signum, frame) -> None:
        if self.pressed:
            raise KeyboardInterrupt
        self.pressed = True
        self._stop.set()

    def restore(self) -> None:
        if self._previous is not None:
            import signal

            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


class Show:
    """A live show of one character.

    mesh, library : the character; mapping : a `runtime.show.mapping.Mapping`
    inputs  : alias -> device URL, the devices to run (`runtime.show.lineup`)
    absent  : alias -> why: the mapping's devices this show does not run (their motions rest)
    outputs : output URLs (frames and/or weights)
    record  : a take path: every device sample plus a weights message per frame, the whole show
    take_dir : where punched-in takes go (default: beside `record`, else the working directory)
    """

    def __init__(self, mesh: Mesh, library: Library, mapping, *, inputs: dict[str, str], outputs: list[str],
                 fps: float = 30.0, size=(1280, 720), blend: str | None = None, record: str | None = None,
                 rig_name: str = "", live_line: bool | None = None, title: str = "Mimesys",
                 msaa: int | None = None, mirror: bool = False, control: str | None = None,
                 mapping_path: str | None = None, mapping_loader=None, profile: str | None = None,
                 monitor: bool = False, supersample: float | None = None, absent: dict | None = None,
                 take_dir: str | None = None, timecode: str | None = None,
                 retire_after: float | None = RETIRE_AFTER, lod=0):
        if not np.isfinite(fps) or not 0 < fps <= 1000:
            raise ValueError(f"--fps {fps}: expected a frame rate in (0, 1000]")
        self.mesh, self.library, self.mapping = mesh, library, mapping
        self.names = library.names
        self.inputs = dict(inputs)
        self.absent = dict(absent or {})
        self.take_dir = take_dir
        self.output_urls = list(outputs)
        from ..outputs import frame_rate
        from ..timecode import Timecode

        self.fps = float(fps)
        self.rate = frame_rate(fps)  # exact: 29.97 is 30000/1001
        self.timecode = None if timecode is None else Timecode.parse(timecode, self.rate)  # slot 0's; None: the wall clock's
        self.pump = None
        self._next_slot = 0             # the slot after the latest frame
        self.size = tuple(size)
        self.blend = blend
        self.msaa = msaa
        self.supersample = supersample
        self.record_path = record
        self.rig_name = rig_name
        self.title = title
        self.layers: list[Layer] = []
        self.control_url = control
        self.control = None
        self.mapping_path = mapping_path
        self.mapping_loader = mapping_loader  # (text) -> Mapping, for hot reload
        self.watcher = None
        self.commands: queue.SimpleQueue = queue.SimpleQueue()
        self.takes: list[str] = []     # every take the show opened (--record's, then each punch-in)
        self.recorded: list[dict] = []  # every file written, with its span: Recorder.parts of closed takes
        self.record_failures: list[str] = []  # one line per write failure, for the CLI's exit status
        self.takes_refused = 0          # punch-ins refused by the control port's max_takes
        self._closing: list = []        # punched-out takes still being finished by their threads
        self._failed_ns: int | None = None  # when the latest closed take failed (monotonic ns)
        self._take_seen: dict = {}      # id(recorder) -> (its failures, recording) as last seen
        self._state_lock = threading.Lock()
        self._state: dict = {}
        self._keys_down: dict[int, str] = {}
        self._captures: dict = {}
        self.monitor = monitor
        self.window_monitor = None
        self.terminal_monitor = None
        self.monitor_device = 0
        self.muted: frozenset = frozenset()  # devices the director muted, as of the last frame
        self.profile = profile
        self.on_frame: list[Callable[[Frame], None]] = []
        self.stats = ShowStats(fps_target=self.fps)
        self.live = LiveLine(enabled=live_line)
        self.store = ChannelStore(stamp=True, retire_after=retire_after)  # unread channels quiet that long go
        self.mirror = mirror
        self.pipeline = WeightPipeline(mapping, self.names, [m.clamp for m in library], mirror=mirror)
        self.store.keep(self.pipeline.reads())  # a mapped channel is never retired, however long quiet
        self.state = self.pipeline.state
        self.devices: list[Device] = []
        self.recorder = None            # --record's take: open for the whole show
        self.punch = None               # the take /mimesys/record start opened (beside --record's)
        self.frame_outputs: list = []
        self.output_failures: list[str] = []  # one line per frame output that failed, for the CLI's exit status
        self.outputs_kept: list[dict] = []    # {"url", "files", "error"} of failed outputs, what they kept
        self.weight_outputs: list = []
        self.window = None
        self.preview = None            # the preview:// window (`runtime.show.preview`): program + monitor
        self.gl = None
        self.renderer = None
        self.blender: Blender | None = None  # what is drawn: the full mesh, or the level of detail `lod` picks
        self.lod, self.lod_level, self.lod_reason, self.drawn_mesh = lod, 0, "", mesh
        self.t0_ns = 0
        self._stop = threading.Event()
        self._reported: set[str] = set()
        self._started = False
        self.backend_description = ""

    # -- set-up ---------------------------------------------------------------
    def start(self) -> "Show":
        """Open devices, the take, the outputs and GL. Errors here are the user's to fix (exit 2)."""
        from devices import registry

        from ..outputs import open_output, parse_output_url, wants_alpha

        specs, weight_urls = [], []
        for url in self.output_urls:
            (weight_urls if is_weight_output(url) else specs).append(url)
        specs = [parse_output_url(u) for u in specs]
        # devices are built (URLs checked) before anything is opened
        self.devices = [registry.make(url, alias=alias, store=self.store) for alias, url in self.inputs.items()]
        try:
            self.weight_outputs = [open_weight_output(u, self.names) for u in weight_urls]
            windows = [s for s in specs if s.kind in ("window", "preview")]
            if len(windows) > 1:
                raise ValueError("one window:// or preview:// output per show")
            files = [s for s in specs if s.kind not in ("window", "preview")]
            transparent = any(wants_alpha(s) for s in files)
            if windows:
                from ..render import WindowContext

                preview = windows[0].kind == "preview"
                title = windows[0].options["title"] if preview else self.title
                self.window = WindowContext(self.size, title=title, vsync=False)
                self.gl = self.window
                if preview:
                    from .preview import Preview

                    self.preview = Preview(windows[0], self.window)
            elif files:
                from ..render import HeadlessContext

                self.gl = HeadlessContext(self.size)
            ctx = self.gl.ctx if self.gl else None
            from ..lod import for_drawing

            self.drawn_mesh, drawn_library, self.lod_level, self.lod_reason = for_drawing(
                self.mesh, self.library, self.lod, ctx)
            self.blender = Blender(self.drawn_mesh, drawn_library, backend=self.blend, ctx=ctx)
            self.backend_description = self.blender.describe()
            if ctx is not None:
                self._make_renderer(transparent)
            if self.monitor:  # --monitor: in the terminal, and over the window
                from .monitor import TerminalMonitor

                self.terminal_monitor = TerminalMonitor()
                self.live.enabled = False
            if self.window is not None and (self.monitor or (self.preview and self.preview.monitor)):
                from .monitor import WindowMonitor

                self.window_monitor = WindowMonitor(ctx)
            size = self.renderer.size if self.renderer else self.size
            self.frame_outputs = [open_output(s, width=size[0], height=size[1], fps=self.rate, alpha=transparent,
                                              live=True) for s in files]
            if any(hasattr(d, "subscribe_audio") for d in self.devices):  # the voice goes into the movies too
                for out in self.frame_outputs:
                    getattr(out, "enable_audio", lambda: False)()
            for d in self.devices:
                if d.alias in (CONTROL, WINDOW):
                    raise ValueError(f"input alias {d.alias!r} is reserved (director messages, window keys)")
                d.subscribe(self._on_samples)
                if hasattr(d, "subscribe_audio"):  # audio inputs: their PCM into the takes and the video files
                    d.subscribe_audio(self._on_audio)
            if self.record_path:
                self._start_take(self.record_path)
            if self.control_url:
                from .control import ControlServer

                self.control = ControlServer(
                    self.control_url, store=self.store, names=self.names,
                    expressions=[e.name for e in self.pipeline.expressions.exprs],
                    aliases=[d.alias for d in self.devices], commands=self.commands, state=self.public_state,
                    on_samples=self._on_samples).start()
                for w in self.control.warnings:
                    self.stats.warnings.append(w)
                    log.warning("warning: %s", w)
            if self.mapping_path and self.mapping_loader:
                from .control import MappingWatcher

                self.watcher = MappingWatcher(self.mapping_path, self.mapping_loader, self.commands).start()
            for d in self.devices:
                d.open()
        except BaseException:
            self.close(aborted=True)
            raise
        self._started = True
        return self

    def _make_renderer(self, transparent: bool) -> None:
        from ..render import Renderer
        from ..render.renderer import auto_aa

        kw = {k: v for k, v in (("samples", self.msaa), ("supersample", self.supersample)) if v is not None}
        if not kw:  # a show's frames have a deadline: the renderer's live default (none on a software GL)
            kw = dict(zip(("samples", "supersample"), auto_aa(self.gl.ctx, live=True)))
        size = tuple(self.window.size) if self.window and self.preview is None else self.size
        camera = self.renderer.camera if self.renderer else None
        if self.renderer:
            self.renderer.release()
        # frames only read back (no window): drawn top row first, so they are read as they are
        self.renderer = Renderer(self.gl.ctx, self.drawn_mesh, self.blender.vertex_buffer, size=size,
                                 transparent=transparent, top_first=self.window is None, **kw)
        if camera is not None:
            self.renderer.camera = camera

    def _on_samples(self, alias: str, samples: list) -> None:
        """Every stored batch (device threads, the control server, window keys): into the take, if one is open."""
        rec, punch = self.recorder, self.punch
        if rec is not None:
            rec.write(alias, samples)
        if punch is not None:
            punch.write(alias, samples)

    def _on_audio(self, alias: str, host_ns: int, rate: int, pcm) -> None:
        """An audio input's chunk (its device thread): into the takes, and the frame outputs that carry sound."""
        from devices.voice.audiotake import encode_chunk, topic

        takes = self._open_takes()
        if takes:
            data = encode_chunk(rate, pcm)
            for rec in takes:
                rec.write_message(topic(alias), host_ns, data)
        for out in self.frame_outputs:
            add = getattr(out, "add_audio", None)
            if add is not None:
                add(host_ns, rate, pcm)

    def _open_takes(self) -> list:
        """The recorders writing now: --record's, then the punched-in one."""
        return [r for r in (self.recorder, self.punch) if r is not None]

    def _start_take(self, path: str, punch: bool = False) -> None:
        from devices.recording import Recorder

        rec = Recorder(path, continue_after_failure=True)
        rec.add_topic(WEIGHTS_TOPIC, WEIGHTS_SCHEMA_NAME, WEIGHTS_SCHEMA)
        rec.add_topic(SHOW_TOPIC, SHOW_SCHEMA_NAME, SHOW_SCHEMA)
        rec.add_topic(END_TOPIC, END_SCHEMA_NAME, END_SCHEMA)
        for d in self.devices:
            rec.add_device(d.alias, d.url)
            if hasattr(d, "subscribe_audio"):
                from devices.voice.audiotake import SCHEMA, SCHEMA_NAME, topic

                rec.add_topic(topic(d.alias), SCHEMA_NAME, SCHEMA)
        self._write_prelude(rec)
        rec.on_new_file = lambda: self._write_prelude(rec)  # a continuation after a write error: the same start
        if punch:
            self.punch = rec
            log.info("punched in: recording %s", path)
        else:
            self.recorder = rec
        self.takes.append(path)

    def _write_prelude(self, rec) -> None:
        """What a take starts with: the show's set-up and the latest value of every channel."""
        import json

        from devices.base import Sample

        from .. import __version__

        rec.write_message(SHOW_TOPIC, time.monotonic_ns(), json.dumps(self._show_info(__version__)).encode())
        # a take punched in mid-show starts with the latest value of every channel, at its own stamp, so a
        # fader that has not moved since is in the take too (a take opened at the start gets nothing here)
        held: dict[str, list] = {}
        for name, e in self.store.snapshot().values.items():
            alias, _, channel = name.partition(".")
            held.setdefault(alias, []).append(Sample(channel, e.value, e.host_ns))
        for alias, samples in held.items():
            rec.write(alias, sorted(samples, key=lambda x: x.host_ns))

    def _show_info(self, version: str) -> dict:
        info = {"rig": self.rig_name, "fps": self.fps, "motions": self.names, "devices": self.inputs,
                "stale_after": {**{d.alias: d.stale_after for d in self.devices}, CONTROL: None, WINDOW: None},
                "mirror": self.mirror, "profile": self.profile,
                "mapping_source": str(getattr(self.mapping, "source", "")),
                "version": version}
        text = getattr(self.mapping, "text", None)
        if text is not None:
            info["mapping"] = text
        return info

    def _stop_take(self, wait: bool = True, punch_only: bool = False) -> None:
        """End the punched-in take (punch_only), else every take. wait=False (a punch-out during the
        show): the recorder's thread finishes the file, the render loop never waits on the disk;
        `close` collects it."""
        closing = [self.punch] if punch_only else [self.recorder, self.punch]
        self._write_end([r for r in closing if r is not None], show_ended=not punch_only)
        self.punch = None
        if not punch_only:
            self.recorder = None
        for rec in closing:
            if rec is not None:
                rec.close(wait=False)
                self._closing.append(rec)
                self._take_seen.pop(id(rec), None)
        if wait:
            closing, self._closing = self._closing, []
            for rec in closing:
                try:
                    rec.close()
                except Exception as exc:
                    self._record_failed(rec, str(exc))
                self.recorded.extend(p for p in rec.parts if p["kept"])

    def _write_end(self, takes: list, show_ended: bool) -> None:
        """Each ending take's last message: how many slots the show ran (its last slots may have been
        dropped: no frame message says so), so a render of the take lasts as long as the show."""
        import json

        if not takes or self.pump is None:
            return
        end = max(self.pump.end, self._next_slot) if show_ended else self._next_slot
        msg = {"slots": end, "timecode": self.pump.timecode(max(0, end - 1))}
        for rec in takes:
            rec.write_message(END_TOPIC, time.monotonic_ns(), json.dumps(msg).encode())

    def _record_failed(self, rec, text: str) -> None:
        self.record_failures.append(text)  # the CLI ends with it (exit 2); the log said it when it happened
        self._failed_ns = rec.failed_ns or time.monotonic_ns()

    def _watch_take(self, rec) -> None:
        """Say at once when a take fails (and when a continuation starts): the log, and from there the
        status line, the monitor and /mimesys/state, which read the recorder each frame."""
        failures, recording = self._take_seen.get(id(rec), (0, True))
        n, now = len(rec.failures), rec.recording
        if (n, now) == (failures, recording):
            return
        self._take_seen[id(rec)] = (n, now)
        if n > failures:
            log.error("%s%s", rec.failures[-1],
                      "" if now else "; not recording (a new take file starts when the disk has room)")
        if now and not recording:
            log.warning("recording again, in %s", rec.path)

    def record_status(self) -> str | None:
        """The take in one phrase, for the status line and the monitor (None: no take in this show)."""
        open_takes = self._open_takes()
        if open_takes:
            failed = [r for r in open_takes if not r.recording]
            if not failed:
                return "rec " + " + ".join(r.path for r in open_takes)
            error = failed[0].parts[-1].get("error") if failed[0].parts else None
            return f"NOT RECORDING ({error or 'stopped'})" + "".join(f" + rec {r.path}" for r in open_takes
                                                                    if r.recording)
        if self.record_failures:
            return "NOT RECORDING (take failed)"
        return "not recording" if self.takes else None

    def _punch_path(self) -> str:
        from pathlib import Path

        base = Path(self.record_path or "take.mcap")
        where = Path(self.take_dir) if self.take_dir else base.parent
        k = len(self.takes)
        while True:
            k += 1
            p = where / f"{base.stem}-{k:03d}{base.suffix or '.mcap'}"
            if not p.exists():
                return str(p)

    # -- running --------------------------------------------------------------
    def stop(self) -> None:
        """Ask the loop to end after the current frame (any thread, a signal handler)."""
        self._stop.set()

    def run(self, duration: float | None = None) -> ShowStats:
        """Run frames until `duration` seconds pass, the window closes, stop() or Ctrl-C."""
        from ..pump import FramePump, LiveClock

        if not self._started:
            self.start()
        stats = self.stats
        end_slot = None if duration is None else max(1, int(round(duration * self.rate)))
        reader = self.renderer.reader() if self.renderer is not None and self.frame_outputs else None
        self.pump = pump = FramePump(LiveClock(self.rate, end=end_slot), self.frame_outputs, reader=reader,
                                     timecode=self.timecode, on_failure=self._output_failed)
        last_start = None
        ctrl_c = _StopOnCtrlC(self._stop)
        try:
            try:
                for slot in pump.slots():
                    if last_start is None:
                        self.t0_ns = pump.clock.t0_ns
                        for out in self.frame_outputs:  # the movies' sound is placed on the show's clock
                            getattr(out, "set_audio_clock", lambda t: None)(self.t0_ns)
                    stats.dropped = pump.dropped
                    if self._stop.is_set():
                        break
                    if self.window is not None and not self._poll_window():
                        break
                    frame = self._frame(slot)
                    if last_start is not None:
                        stats.max_gap_ms = max(stats.max_gap_ms, (frame.start_ns - last_start) / 1e6)
                    last_start = frame.start_ns
            except KeyboardInterrupt:  # the performer ends the show: a clean stop, take closed, stats written
                ctrl_c.pressed = True
            if ctrl_c.pressed:
                stats.warnings.append("stopped by Ctrl-C")
            try:
                pump.finish()  # the last picture, and repeats over the slots dropped at the end
            except KeyboardInterrupt:
                pass
        finally:
            ctrl_c.restore()
            self.t0_ns = pump.clock.t0_ns
            stats.seconds = (time.monotonic_ns() - pump.clock.t0_ns) / 1e9
            stats.dropped = pump.dropped
            stats.slots = pump.end
            if reader is not None:
                reader.release()
            self.live.close()
        return stats

    def _output_failed(self, out, line: str) -> None:
        """A frame output stopped (the pump took it out): say so at once; the show goes on."""
        at = (time.monotonic_ns() - self.t0_ns) / 1e9
        msg = f"output {out.url} failed at {at:.1f} s: {line.split(' failed: ', 1)[-1]}"
        self.output_failures.append(msg)
        self.stats.warnings.append(msg + "; the show goes on without it")

    def _frame(self, slot) -> Frame:
        k, t0 = slot.index, self.t0_ns
        if not self.commands.empty():
            self._run_commands()
        snap = self.store.snapshot()
        start = snap.taken_ns
        t = (start - t0) / 1e9
        timecode = self.pump.timecode(k)
        self._next_slot = k + 1
        w = self.pipeline.evaluate(snap)
        if self._captures:
            for cap in self._captures.values():
                cap.add(snap)
        if self.layers:  # the pipeline's weights are finite; an extra layer's fault never reaches the mesh
            for layer in self.layers:
                layer(snap, w, t)
            np.nan_to_num(w, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
        weights_ns = time.monotonic_ns()
        self.blender.update(w)
        if self.renderer is not None:
            fbo = self.renderer.render()
            if self.window is not None:
                self._present(fbo)
            self.pump.deliver(slot, fbo)  # read-back starts; the outputs get it before the next wait
        self.pump.check()
        for sender in self.weight_outputs:
            sender.send_frame(k, t, w)
        output_ns = time.monotonic_ns()
        self.muted = self.pipeline.muted(snap)  # director mutes: lost to the mapping, to the take and to the state
        takes = self._open_takes()
        if takes:
            message = encode_frame(k, t, self.names, w, snap._lost | self.muted, timecode)
            for rec in takes:
                rec.write_message(WEIGHTS_TOPIC, start, message)
        st = self.stats
        st.frames += 1
        st.frame_ms.add((output_ns - start) / 1e6)
        if snap.arrivals:
            st.add_arrivals(snap.arrivals, start, output_ns)
        frame = Frame(k, snap, w, start, weights_ns, output_ns, timecode)
        for cb in self.on_frame:
            cb(frame)
        self._watch_devices()
        for rec in takes:
            self._watch_take(rec)
        self.live.update(st, self.devices, self.names, w, record=self.record_status(), muted=self.muted,
                         alert=self.output_status())
        if self.terminal_monitor is not None:
            self.terminal_monitor.update(self, self.monitor_device)
        if self.control is not None:
            self._publish_state(k, w, timecode)
        return frame

    # -- show control ---------------------------------------------------------
    def _run_commands(self) -> None:
        """Commands from the control server and the mapping watcher, between frames."""
        while True:
            try:
                cmd = self.commands.get_nowait()
            except queue.Empty:
                return
            try:
                self._command(cmd)
            except Exception as exc:  # a command that fails is reported; the show goes on
                msg = f"command {cmd[0]} failed: {type(exc).__name__}: {exc}"
                self.stats.warnings.append(msg)
                log.error(msg)

    def _command(self, cmd: tuple) -> None:
        kind = cmd[0]
        if kind == "mapping":
            problem = reload_refused(self.mapping, cmd[1])
            if problem:
                self._command(("mapping-error", problem))
            else:
                self.swap_mapping(cmd[1])
        elif kind == "mapping-error":
            self.stats.warnings.append(f"mapping not reloaded: {cmd[1]}")
            log.error("mapping not reloaded (the running one stays): %s", cmd[1])
        elif kind == "reload":
            if self.watcher is not None:
                self.watcher.check(force=True)
        elif kind == "record":
            self._punch(cmd[1], cmd[2] if len(cmd) > 2 else None)
        elif kind == "calibrate":
            self._calibrate(cmd[1], cmd[2])

    def _punch(self, action: str, sender) -> None:
        """``/mimesys/record start``: a new take beside any open one (--record's goes on); ``stop``: end
        the take `start` opened. Anything else is answered with /mimesys/error."""
        problem = None
        if action == "start":
            limit = self.control.max_takes if self.control is not None else None
            if self.punch is not None:
                problem = f"record start: already recording {self.punch.path} (send stop first)"
            elif limit is not None and len(self.takes) >= limit:
                self._refuse_take(limit, sender)
                return
            else:
                self._start_take(self._punch_path(), punch=True)
        elif self.punch is not None:
            log.info("punched out: %s", self.punch.path)
            self._stop_take(wait=False, punch_only=True)
        else:
            problem = ("record stop: no punched-in take is open" +
                       (f" ({self.recorder.path}, from --record, runs until the show ends)" if self.recorder else ""))
        if problem and sender is not None and self.control is not None:
            self.control.reply(sender, "/mimesys/error", problem)

    def _refuse_take(self, limit: int, sender) -> None:
        self.takes_refused += 1
        msg = (f"record start refused: this show has made {len(self.takes)} takes, the most the control port "
               f"allows (max_takes={limit}; e.g. --control osc://127.0.0.1:9100?max_takes=50)")
        if self.takes_refused == 1:
            self.stats.warnings.append(msg)
            log.error(msg)
        if sender is not None and self.control is not None:
            self.control.reply(sender, "/mimesys/error", msg)

    def _calibrate(self, alias: str, action: str) -> None:
        """Live calibration: capture `alias` between start and stop, then write its ranges and channel spans
        (`runtime.show.calibrate`); the watcher reloads the file."""
        from .calibrate import Capture, analyse, plan, write_calibration

        if action == "start":
            pl = plan(self.mapping, {alias})
            if not pl:
                raise ValueError(f"no mapping entry reads {alias}: nothing to calibrate")
            self._captures[alias] = Capture({alias})
            log.info("calibrating %s: move through the whole range, then send stop", alias)
            return
        cap = self._captures.pop(alias, None)
        if cap is None:
            raise ValueError(f"calibrate/{alias} stop without start")
        if not self.mapping_path:
            raise ValueError("calibration needs the mapping file (perform without --no-reload)")
        found = analyse(self.mapping, {alias}, [], cap.snapshots)
        for line in found.warnings:
            self.stats.warnings.append(f"calibrating {alias}: {line}")
            log.warning("calibrating %s: %s", alias, line)
        if not found:
            raise ValueError(f"{alias} did not move between start and stop: nothing written")
        write_calibration(self.mapping_path, found.ranges, found.channels, self.profile)
        self.stats.warnings.append(f"calibrated {alias}: {'; '.join(found.lines())} written to {self.mapping_path}")

    def swap_mapping(self, mapping) -> None:
        """Use `mapping` from the next frame on, going on from the running pipeline's state (filters,
        expressions, overrides: `WeightPipeline.carry`); devices stay as they are; a take records the change."""
        self.mapping = mapping
        pipeline = WeightPipeline(mapping, self.names, [m.clamp for m in self.library], mirror=self.mirror)
        restarted = pipeline.carry(self.pipeline)
        self.store.keep(pipeline.reads())
        self.pipeline = pipeline
        self.state = self.pipeline.state
        if restarted:
            log.info("mapping reload: the filters of %s restart (their input, range or filter changed)",
                     ", ".join(restarted[:8]) + (" ..." if len(restarted) > 8 else ""))
        if self.control is not None:
            self.control.expressions = {e.name for e in self.pipeline.expressions.exprs}
        takes = self._open_takes()
        if takes:
            import json

            from .. import __version__

            info = json.dumps(self._show_info(__version__)).encode()
            now = time.monotonic_ns()
            for rec in takes:
                rec.write_message(SHOW_TOPIC, now, info)
        changed = set(mapping.devices) - set(self.inputs) - set(self.absent)
        if changed:
            self.stats.warnings.append(f"mapping reload names new devices {sorted(changed)}: restart the show "
                                       "to open them")
        log.info("mapping reloaded from %s", getattr(mapping, "source", "?"))

    def public_state(self) -> dict:
        """What /mimesys/state answers (any thread)."""
        with self._state_lock:
            return dict(self._state)

    def _publish_state(self, k: int, w: np.ndarray, timecode: str = "") -> None:
        st = self.stats
        state = {"frame": k, "timecode": timecode, "t": round((time.monotonic_ns() - self.t0_ns) / 1e9, 3),
                 "frames": st.frames,
                 "dropped": st.dropped,
                 "fps": round(st.frames / max(1e-9, (time.monotonic_ns() - self.t0_ns) / 1e9), 2),
                 "devices": {d.alias: "muted" if d.alias in self.muted else d.state.value for d in self.devices},
                 "absent": sorted(self.absent), "muted": sorted(self.muted),
                 "channels": {d.alias: {"held": self.store.count(d.alias), "refused": d.counters.channels_refused}
                              for d in self.devices},
                 "latency_ms": {"input_to_frame": st.recent_to_frame_ms.summary(),
                                "input_to_output": st.recent_to_output_ms.summary()},
                 "expressions": self.pipeline.expressions.active(),
                 "overrides": {self.names[i]: v for i, v in self.pipeline.overrides.active().items()},
                 **self._record_state(), **self._output_state(),
                 "control": self.control.counters() if self.control is not None else {}}
        with self._state_lock:
            self._state = state

    def _output_state(self) -> dict:
        """The frame outputs in /mimesys/state: each one's slots, repeats and error (None: writing)."""
        outs = [{"url": o.url, "frames": o.frames, "repeated": o.repeated, "dropped": o.dropped,
                 "error": o.failure} for o in self.frame_outputs]
        return {"outputs": outs, "output_error": (self.output_failures or [None])[-1]}

    def output_status(self) -> str | None:
        """Failed frame outputs in one phrase, for the status line and the monitor (None: all well)."""
        if not self.output_failures:
            return None
        failed = self.pump.failed if self.pump is not None else []
        return "OUTPUT FAILED " + ", ".join(f"{o.url} ({(o.failure or '').split(' failed: ', 1)[-1]})"
                                              for o in failed)

    def _record_state(self) -> dict:
        """The take in /mimesys/state: ``recording`` is the file being written, None when not recording
        (never started, punched out, or failed); ``record_error`` the latest write failure."""
        rec = self.recorder or self.punch
        failed = [r for r in (*self._closing, *self._open_takes()) if r.failures]  # open or being finished
        if failed:
            latest = max(failed, key=lambda r: r.failed_ns)
            error, failed_ns = latest.failures[-1], latest.failed_ns
        else:
            error, failed_ns = (self.record_failures or [None])[-1], self._failed_ns
        punch = self.punch
        return {"recording": rec.path if rec is not None and rec.recording else None,
                "punched_in": punch.path if punch is not None and punch.recording else None,
                "record_error": error,
                "record_failed_at": None if failed_ns is None else round((failed_ns - self.t0_ns) / 1e9, 3),
                "takes": len(self.takes), "takes_refused": self.takes_refused}

    def _poll_window(self) -> bool:
        w = self.window
        if self.preview is not None:
            return self.preview.poll(self._window_keys)
        if not w.poll():
            return False
        if tuple(w.size) != self.renderer.size and min(w.size) > 0:  # resized: frame outputs keep their size
            if not self.frame_outputs:
                self._make_renderer(self.renderer.transparent)
        self._window_keys(w)
        d_yaw, d_pitch, zoom = w.take_input()
        self.renderer.camera.orbit(d_yaw, d_pitch)
        self.renderer.camera.zoom(zoom)
        return True

    def _present(self, fbo) -> None:
        """Show the frame in the window, with the monitor panel over it (the window only, never an output)."""
        w = self.window
        if self.preview is not None:
            self.preview.present(fbo, self.renderer.size, self.window_monitor, self)
            return
        if self.window_monitor is None:
            w.present(fbo)
            return
        w.ctx.copy_framebuffer(w.ctx.screen, fbo)
        self.window_monitor.draw(self, tuple(w.size))
        w.glfw.swap_buffers(w.window)

    def _window_keys(self, w) -> None:
        """Key presses and releases in the show window become ``window.key.NAME`` samples (1 / 0)."""
        from devices.base import Sample

        glfw = w.glfw
        samples = []
        pressed, w.keys = list(w.keys), []
        for key in pressed:
            name = key_name(glfw, key)
            if name and key not in self._keys_down:
                self._keys_down[key] = name
                samples.append(Sample(f"key.{name}", 1.0, 0))
                if name == "f1" and self.window_monitor is not None:
                    self.window_monitor.visible = not self.window_monitor.visible
                elif name == "tab":
                    self.monitor_device += 1
                    if self.window_monitor is not None:
                        self.window_monitor.device = self.monitor_device
        for key, name in list(self._keys_down.items()):
            if glfw.get_key(w.window, key) == glfw.RELEASE:
                del self._keys_down[key]
                samples.append(Sample(f"key.{name}", 0.0, 0))
        if samples:
            self._on_samples(WINDOW, self.store.update(WINDOW, samples))

    def _watch_devices(self) -> None:
        """Report each device that failed for good once; the show goes on with the others."""
        for d in self.devices:
            if d.state is DeviceState.FAILED and d.alias not in self._reported:
                self._reported.add(d.alias)
                msg = f"input {d.alias} ({d.url}) cannot open: {d.failure}; the show goes on without it"
                self.stats.warnings.append(msg)
                log.error(msg)

    # -- ending ---------------------------------------------------------------
    def close(self, aborted: bool = False) -> ShowStats:
        """Close devices, outputs, the take and GL (idempotent); fills the stats' device counters."""
        st = self.stats
        states = {d.alias: d.state.value for d in self.devices}  # as the show ended, not "closed"
        for d in self.devices:
            d.close()
        st.devices = {d.alias: {**device_stats(d), "state": states[d.alias]} for d in self.devices}
        st.nonfinite_inputs = self.pipeline.nonfinite + sum(d.counters.nonfinite for d in self.devices)
        outs, self.frame_outputs = self.frame_outputs, []
        for out in outs:
            if aborted:
                out.abort()
                continue
            entry = {"url": out.url, "frames": out.frames, "repeated": out.repeated, "dropped": out.dropped}
            try:
                entry["files"] = [str(f) for f in out.close()]
            except Exception as exc:  # one output failing must not lose the take or the others
                entry.update(files=[str(f) for f in out.files], error=str(exc))
                if not any(out.url in line for line in self.output_failures):  # it failed as it finished
                    self.output_failures.append(f"output {out.url} failed: {exc}")
                    st.warnings.append(f"output {out.url} failed: {exc}")
                for f in out.files:
                    span = movie_span(f)
                    self.outputs_kept.append({"url": out.url, "path": str(f), "to_s": span})
            st.outputs.append(entry)
            st.output_dropped += out.dropped
        for s in self.weight_outputs:
            st.outputs.append(s.stats())
            s.close()
        self.weight_outputs = []
        if self.control is not None:
            st.control = self.control.counters()
        for server in (self.control, self.watcher):
            if server is not None:
                server.close()
        self.control = self.watcher = None
        self._stop_take()
        st.recording = {"takes": self.recorded, "failures": self.record_failures,
                        "takes_refused": self.takes_refused}
        if self.window_monitor is not None:
            self.window_monitor.release()
            self.window_monitor = None
        if self.preview is not None:
            self.preview.release()
        if self.terminal_monitor is not None:
            self.terminal_monitor.close()  # the terminal's mode back as it was
        if self.renderer is not None:
            self.renderer.release()
            self.renderer = None
        if self.blender is not None:
            self.blender.release()
            self.blender = None
        if self.gl is not None:
            self.gl.release()
            self.gl = None
            self.window = None
        return st

    def __enter__(self) -> "Show":
        return self.start()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(aborted=exc_type is not None and not issubclass(exc_type, KeyboardInterrupt))


def movie_span(path) -> float | None:
    """Seconds of video in a movie file (None: not a movie, or unreadable)."""
    if str(path).lower().endswith(".png"):
        return None
    try:
        import av

        with av.open(str(path)) as c:
            return round(c.duration / 1e6, 2) if c.duration else 0.0
    except Exception:
        return None


def key_name(glfw, key: int) -> str:
    """A key's trigger name: printable keys by their character ("h", "1"), others by glfw's name ("f1")."""
    try:
        printable = glfw.get_key_name(key, 0)
    except Exception:
        printable = None
    if printable:
        return printable.lower()
    for attr in dir(glfw):
        if attr.startswith("KEY_") and getattr(glfw, attr) == key:
            return attr[4:].lower()
    return ""
