"""The Output interface: validated frames in, finished files out.

Frames are ``(height, width, 4) uint8`` RGBA, rows top to bottom, **straight**
(not premultiplied) alpha: colour channels hold the pixel's own colour, alpha
its coverage. Writers that need premultiplied colour (a fill composited on
black) compute it themselves.

An output encodes on a worker thread behind a bounded queue, so the render loop
spends only the copy of a frame in ``write()``. With ``block=True`` (the default
for files) a full queue makes ``write()`` wait: an offline render never loses a
frame. With ``block=False`` (live shows) a full queue drops the frame, counts it
in ``dropped`` and ``write()`` returns False; frames keep their index as time
stamp, so a drop shows as a held frame, not as a shift in time.

Files are written as ``NAME.partial`` and renamed on ``close()``: a file with
its final name is always finished. Leaving a ``with`` block on an exception
(other than KeyboardInterrupt, which is how a performer ends a take) calls
``abort()``: the partial file stays, under its ``.partial`` name.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MimesysError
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


_STOP = object()


class Output:
    """Base of every output. Subclasses implement ``_encode(frame, index)``,
    ``_finish() -> list[Path]`` and ``_discard()``; ``_encode`` runs on the
    worker thread (or inline when ``threaded`` is False)."""

    threaded = True
    workers = 1  # encoder threads; more than one only where frame order does not matter (PNG files)

    def __init__(self, spec: OutputSpec, *, width: int, height: int, fps: Any, alpha: bool = False,
                 block: bool | None = None):
        for name, value in (("width", width), ("height", height)):
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or not 0 < value <= 16384:
                raise ValueError(f"{name} must be an integer 1..16384, got {value!r}")
        self.spec = spec
        self.width, self.height = int(width), int(height)
        self.fps = frame_rate(fps)
        self.alpha = bool(alpha)
        opts = spec.options
        # An option spelled out in the URL wins over the caller's default.
        if "block" in spec.given or block is None:
            self.block = bool(opts.get("block", True))
        else:
            self.block = bool(block)
        self.frames = 0   # frames accepted by write()
        self.dropped = 0  # frames dropped because the queue was full (block=False only)
        self._index = 0   # frames offered: accepted + dropped; the time stamp of the next frame
        self.encode_seconds = 0.0  # time spent in the encoder (worker thread), for stats
        self._closed = False
        self._files: list[Path] = []
        self._error: BaseException | None = None
        self._error_index = -1
        self._lock = threading.Lock()
        self._queue: queue.Queue | None = None
        self._threads: list[threading.Thread] = []
        self._stats_lock = threading.Lock()

    # -- public -----------------------------------------------------------
    @property
    def url(self) -> str:
        return self.spec.url

    @property
    def encode_ms(self) -> float:
        """Mean encoder time per accepted frame, in milliseconds (0 before the first frame)."""
        return 1000.0 * self.encode_seconds / self.frames if self.frames else 0.0

    @property
    def expected_shape(self) -> tuple[int, int, int]:
        return (self.height, self.width, 4)

    def write(self, frame: np.ndarray) -> bool:
        """Queue one (H, W, 4) uint8 RGBA frame; True if taken, False if dropped (block=False)."""
        with self._lock:
            if self._closed:
                raise OutputError(f"{self.url}: write() after close()")
            self._raise_worker_error()
            frame = self._check(frame)
            index = self._index
            self._index += 1
            if not self.threaded:
                self._timed_encode(frame, index)
                self.frames += 1
                return True
            self._start_worker()
            item = (np.array(frame, copy=True), index)  # the renderer may reuse its buffer
            if self.block:
                self._queue.put(item)
            else:
                try:
                    self._queue.put_nowait(item)
                except queue.Full:
                    self.dropped += 1
                    return False
            self.frames += 1
            return True

    def close(self) -> list[Path]:
        """Finish every queued frame, close and rename the files; returns them. Safe to call twice."""
        with self._lock:
            if self._closed:
                return list(self._files)
            self._closed = True
            self._stop_worker()
            if self._error is not None:
                self._discard()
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
            if self._queue is not None:
                while True:
                    try:
                        self._queue.get_nowait()
                    except queue.Empty:
                        break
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

    def _finish(self) -> list[Path]:
        return []

    def _discard(self) -> None:
        pass

    # -- internals --------------------------------------------------------
    def _check(self, frame: Any) -> np.ndarray:
        expected = f"({self.height}, {self.width}, 4) uint8 RGBA"
        if not isinstance(frame, np.ndarray):
            raise ValueError(f"{self.url}: frame must be a numpy array of shape {expected}, got {type(frame).__name__}")
        if frame.shape != self.expected_shape or frame.dtype != np.uint8:
            raise ValueError(f"{self.url}: frame has shape {frame.shape} {frame.dtype}: expected {expected}")
        return frame

    def _start_worker(self) -> None:
        if not self._threads:
            self._queue = queue.Queue(maxsize=self.spec.options.get("queue", 8))
            for k in range(self.workers):
                thread = threading.Thread(target=self._run, name=f"output {self.url} #{k}", daemon=True)
                thread.start()
                self._threads.append(thread)

    def _stop_worker(self) -> None:
        for _ in self._threads:
            self._queue.put(_STOP)
        for thread in self._threads:
            thread.join()
        self._threads = []

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            if self._error is not None:
                continue  # keep draining so a blocked write() never hangs
            frame, index = item
            try:
                self._timed_encode(frame, index)
            except BaseException as exc:  # reported on the next write() or close()
                self._error, self._error_index = exc, index

    def _timed_encode(self, frame: np.ndarray, index: int) -> None:
        start = time.perf_counter()
        self._encode(frame, index)
        with self._stats_lock:
            self.encode_seconds += time.perf_counter() - start

    def _raise_worker_error(self) -> None:
        if self._error is not None:
            raise OutputError(f"{self.url}: writing frame {self._error_index} failed: {self._error}") from self._error
