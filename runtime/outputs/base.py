"""The Output interface: validated frames in, finished files out.

Frames are ``(height, width, 4) uint8`` RGBA, rows top to bottom, **straight**
(not premultiplied) alpha: colour channels hold the pixel's own colour, alpha
its coverage. Writers that need premultiplied colour (a fill composited on
black) compute it themselves.

Every frame belongs to a *slot* of the show (`FrameInfo`: slot, presentation time,
SMPTE timecode, repeated). ``write(frame, info)`` hands one slot; without `info`
a frame takes the slot after the last. Constant frame-rate files (the default)
hold one frame per slot: a slot with no new picture (``info.repeated``, or a gap
in the slots) repeats the previous picture, counted in ``repeated``, so a file
lasts as long as the show, whatever the machine managed. With ``?vfr=1`` repeats
are not written: each picture is stamped with its own slot's time.

An output encodes on a worker thread behind a bounded queue of *runs* (a picture
and the slots it covers, libobs's ``{timestamp, count}``), so the render loop
spends only the copy of a frame in ``write()``. With ``block=True`` (the default
for files) a full queue makes ``write()`` wait: an offline render never loses a
frame. With ``block=False`` (live shows) a full queue never waits: the new
picture is counted in ``dropped`` and its slot becomes a repeat of the last
queued picture (``write()`` returns False), so the file keeps time.

A worker that fails (a full disk, an encoder error) stops only this output: its
``failure`` says so in one line, ``write()`` raises `OutputError` from then on,
and ``close()`` keeps what the output can keep (a fragmented movie up to its last
whole fragment, the PNGs already written: ``files``) before raising.

Files are written as ``NAME.partial`` and renamed on ``close()``: a file with
its final name is always finished. Leaving a ``with`` block on an exception
(other than KeyboardInterrupt, which is how a performer ends a take) calls
``abort()``: the partial file stays, under its ``.partial`` name.
"""

from __future__ import annotations

import collections
import os
import threading
import time
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MimesysError
from .frameinfo import FrameInfo
from .url import OutputSpec


class OutputError(MimesysError):
    """An output could not be opened or an encoder failed; names the URL, the frame and the cause."""


def frame_rate(fps: float | int | Fraction) -> Fraction:
    """fps as an exact fraction; 29.97, 59.94 and 23.976 become the NTSC rates n·1000/1001."""
    if isinstance(fps, Fraction):
        rate = fps
    else:
        value = float(fps)
        if not np.isfinite(value):
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        ntsc = round(value * 1.001)
        if value != int(value) and abs(value * 1.001 - ntsc) < 1e-3:
            rate = Fraction(ntsc * 1000, 1001)
        else:
            rate = Fraction(value).limit_denominator(1001)
    if not 0 < rate <= 1000:
        raise ValueError(f"fps must be in (0, 1000], got {fps!r}")
    return rate


def partial_path(path: Path) -> Path:
    return path.with_name(path.name + ".partial")


def finish_partial(path: Path) -> Path:
    """Rename ``NAME.partial`` to ``NAME`` atomically (replacing an older NAME)."""
    os.replace(partial_path(path), path)
    return path


class Output:
    """Base of every output. Subclasses implement ``_encode(frame, index)`` (a new picture for slot
    `index`), ``_finish() -> list[Path]`` and ``_discard()``; they may override ``_repeat(frame, info,
    source)`` (the picture of slot ``source.slot`` again for slot ``info.slot``; default: encode it
    again), ``_write(frame, info)`` (every slot, for outputs that need the whole `FrameInfo`, e.g. its
    timecode) and ``_salvage()`` (what a failed output keeps). These run on the worker thread (or
    inline when ``threaded`` is False)."""

    threaded = True
    workers = 1  # encoder threads; more than one only where frame order does not matter (PNG files)

    def __init__(self, spec: OutputSpec, *, width: int, height: int, fps: Any, alpha: bool = False,
                 block: bool | None = None, live: bool = False):
        for name, value in (("width", width), ("height", height)):
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or not 0 < value <= 16384:
                raise ValueError(f"{name} must be an integer 1..16384, got {value!r}")
        self.spec = spec
        self.width, self.height = int(width), int(height)
        self.fps = frame_rate(fps)
        self.alpha = bool(alpha)
        self.live = bool(live)
        opts = spec.options
        # An option spelled out in the URL wins over the caller's default.
        if "block" in spec.given or (block is None and not live):
            self.block = bool(opts.get("block", True))
        else:
            self.block = bool(block) if block is not None else False
        self.vfr = bool(opts.get("vfr", False))
        self.frames = 0    # new pictures accepted by write()
        self.repeated = 0  # slots that hold the previous picture again (CFR only)
        self.dropped = 0   # pictures not taken because the queue was full (block=False); CFR repeats their slot
        self.first_slot: int | None = None  # the first slot written
        self._next = 0     # the slot after the last one handed in
        self._tail_repeat: FrameInfo | None = None  # VFR: the latest slot not written (the file's end)
        self.encode_seconds = 0.0  # time spent in the encoder (worker thread), for stats
        self.failed_slot: int | None = None
        self._started = False  # _start() was called (worker side)
        self._closed = False
        self._files: list[Path] = []
        self._error: BaseException | None = None
        self._lock = threading.Lock()
        self._runs: collections.deque = collections.deque()  # runs: [picture, first info, count, source, repeat]
        self._room = threading.Condition(threading.Lock())
        self._stopping = False
        self._limit = int(opts.get("queue", 8))
        self._last: tuple | None = None  # (picture, its info): what a repeat repeats (writer's side)
        self._threads: list[threading.Thread] = []
        self._stats_lock = threading.Lock()

    # -- public -----------------------------------------------------------
    @property
    def url(self) -> str:
        return self.spec.url

    @property
    def files(self) -> list[Path]:
        """The files `close()` finished (or, after a failure, kept)."""
        return list(self._files)

    @property
    def slots(self) -> int:
        """Slots written: pictures plus repeats (a CFR file's frame count)."""
        return self.frames + self.repeated

    @property
    def failure(self) -> str | None:
        """One line when the worker failed (this output has stopped), else None."""
        if self._error is None:
            return None
        return f"{self.url}: writing frame {self.failed_slot} failed: {self._error}"

    @property
    def encode_ms(self) -> float:
        """Mean encoder time per accepted frame, in milliseconds (0 before the first frame)."""
        return 1000.0 * self.encode_seconds / self.frames if self.frames else 0.0

    @property
    def expected_shape(self) -> tuple[int, int, int]:
        return (self.height, self.width, 4)

    def write(self, frame: np.ndarray | None, info: FrameInfo | None = None) -> bool:
        """Hand one slot: an (H, W, 4) uint8 RGBA picture, or a repeat (``info.repeated``: `frame` is
        ignored). `info` None: the slot after the last. True if the picture was taken, False if a full
        queue (block=False) turned it into a repeat (CFR) or dropped it (VFR)."""
        with self._lock:
            if self._closed:
                raise OutputError(f"{self.url}: write() after close()")
            self._raise_worker_error()
            if info is None:
                info = FrameInfo.at(self._next, self.fps)
            elif info.slot < self._next:
                raise ValueError(f"{self.url}: slot {info.slot} after slot {self._next - 1}: slots only go forward")
            if self._last is not None and info.slot > self._next:  # slots nobody handed in: repeats
                self._repeat_slots(info.step(self._next - info.slot), info.slot - self._next)
            self._next = info.slot + 1
            if info.repeated:
                if self._last is not None:
                    self._repeat_slots(info, 1)
                return True
            frame = self._check(frame)
            if self.first_slot is None:
                self.first_slot = info.slot
            self._tail_repeat = None
            if not self.threaded:
                self._inline(frame, info, None)
                self._last = (frame, info)
                self.frames += 1
                return True
            self._start_worker()
            if not (frame.flags.owndata and not frame.flags.writeable):
                frame = np.array(frame, copy=True)  # the renderer may reuse its buffer (the pump's are frozen)
            with self._room:
                if self.block:
                    while len(self._runs) >= self._limit and self._error is None:
                        self._room.wait(0.5)
                elif len(self._runs) >= self._limit:
                    self.dropped += 1
                    if self.vfr:
                        self._tail_repeat = info.step(0)  # the file's end, should nothing follow
                    else:
                        self._runs[-1][2] += 1  # the last queued picture covers this slot too
                        self.repeated += 1
                    return False
                self._runs.append([frame, info, 1, info, False])
                self._room.notify_all()
            self._last = (frame, info)
            self.frames += 1
            return True

    def close(self) -> list[Path]:
        """Finish every queued frame, close and rename the files; returns them. Safe to call twice.
        After a worker failure: keeps what it can (`files`), then raises OutputError."""
        with self._lock:
            if self._closed:
                return list(self._files)
            if self._tail_repeat is not None and self._error is None:  # VFR: the last picture lasts to the end
                self.repeated += 1
                self._enqueue_repeat(self._tail_repeat, 1, force=True)
            self._closed = True
            self._stop_worker()
            if self._error is not None:
                try:
                    self._files = self._salvage()
                except Exception as exc:  # nothing kept; the failure that matters is the worker's
                    self._files = []
                    self._salvage_error = exc
                self._raise_worker_error()
            try:
                self._files = self._finish()
            except Exception as exc:
                self._discard()
                raise OutputError(f"{self.url}: finishing the output failed: {exc}") from exc
            return list(self._files)

    def abort(self) -> None:
        """Stop without finishing: queued frames are thrown away, files stay ``.partial``."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            with self._room:
                self._runs.clear()
            self._stop_worker()
            self._discard()

    def __enter__(self) -> "Output":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None or issubclass(exc_type, KeyboardInterrupt):
            self.close()
        else:
            self.abort()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.url} {self.width}x{self.height}@{self.fps} frames={self.frames}>"

    # -- for subclasses ---------------------------------------------------
    def _encode(self, frame: np.ndarray, index: int) -> None:
        raise NotImplementedError

    def _repeat(self, frame: np.ndarray, info: FrameInfo, source: FrameInfo) -> None:
        """Slot `info.slot` shows the picture of slot `source.slot` again (`frame`)."""
        self._encode(frame, info.slot)

    def _write(self, frame: np.ndarray, info: FrameInfo, source: FrameInfo) -> None:
        """Every slot this output writes, in slot order (`source`: the slot whose picture `frame` is)."""
        if info.repeated:
            self._repeat(frame, info, source)
        else:
            self._encode(frame, info.slot)

    def _start(self, info: FrameInfo) -> None:
        """Before the first slot is written (`info`: that slot; a file's start timecode)."""

    def _finish(self) -> list[Path]:
        return []

    def _discard(self) -> None:
        pass

    def _salvage(self) -> list[Path]:
        """After a failure: finish what is whole and return it (default: nothing is kept)."""
        self._discard()
        return []

    # -- internals --------------------------------------------------------
    def _check(self, frame: Any) -> np.ndarray:
        expected = f"({self.height}, {self.width}, 4) uint8 RGBA"
        if not isinstance(frame, np.ndarray):
            raise ValueError(f"{self.url}: frame must be a numpy array of shape {expected}, got {type(frame).__name__}")
        if frame.shape != self.expected_shape or frame.dtype != np.uint8:
            raise ValueError(f"{self.url}: frame has shape {frame.shape} {frame.dtype}: expected {expected}")
        return frame

    def _repeat_slots(self, info: FrameInfo, count: int) -> None:
        """`count` slots from `info.slot` on hold the last picture (VFR: they are only remembered)."""
        if self.vfr:
            self._tail_repeat = info.step(count - 1) if count > 1 else info
            return
        self.repeated += count
        if not self.threaded:
            frame, source = self._last
            for i in range(count):
                self._inline(frame, info.step(i) if i else info, source)
            return
        self._enqueue_repeat(info, count)

    def _enqueue_repeat(self, info: FrameInfo, count: int, force: bool = False) -> None:
        self._start_worker()
        frame, source = self._last
        with self._room:
            tail = self._runs[-1] if self._runs else None
            if tail is not None and tail[1].slot + tail[2] == info.slot and not force:
                tail[2] += count  # still queued: the run grows, nothing is copied
            else:
                self._runs.append([frame, info, count, source, True])
                self._room.notify_all()

    def _start_worker(self) -> None:
        if not self._threads:
            for k in range(self.workers):
                thread = threading.Thread(target=self._run, name=f"output {self.url} #{k}", daemon=True)
                thread.start()
                self._threads.append(thread)

    def _stop_worker(self) -> None:
        with self._room:
            self._stopping = True
            self._room.notify_all()
        for thread in self._threads:
            thread.join()
        self._threads = []

    def _run(self) -> None:
        while True:
            with self._room:
                while not self._runs and not self._stopping:
                    self._room.wait()
                if not self._runs:
                    return
                frame, info, count, source, repeat = self._runs.popleft()
                self._room.notify_all()
            if self._error is not None:
                continue  # keep draining so a blocked write() never hangs
            try:
                if not repeat:
                    self._timed(frame, info, info)
                for i in range(0 if repeat else 1, count):  # a picture's run: its repeats follow it
                    self._timed(frame, info.step(i) if i else info, source)
            except BaseException as exc:  # reported by `failure`, on the next write() or close()
                self.failed_slot = getattr(exc, "slot", info.slot)
                self._error = exc

    def _inline(self, frame: np.ndarray, info: FrameInfo, source: FrameInfo | None) -> None:
        """Write one slot on the caller's thread (``threaded = False``): a failure is the worker's kind."""
        try:
            self._timed(frame, info, source)
        except Exception as exc:
            self.failed_slot, self._error = info.slot, exc
            self._raise_worker_error()

    def _timed(self, frame: np.ndarray, info: FrameInfo, source: FrameInfo | None) -> None:
        start = time.perf_counter()
        try:
            if not self._started:
                self._started = True
                self._start(info)
            self._write(frame, info, source or info)
        except BaseException as exc:
            try:
                exc.slot = info.slot
            except AttributeError:
                pass
            raise
        with self._stats_lock:
            self.encode_seconds += time.perf_counter() - start

    def _raise_worker_error(self) -> None:
        if self._error is not None:
            raise OutputError(self.failure) from self._error
