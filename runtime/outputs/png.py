"""``png://DIR/``: numbered PNG frames ``DIR/frame_000000.png``, lossless.

The number is the frame's index in the take (with ``every=N`` only every Nth
frame is written, still under its own index, so a file name always says its
time: index / fps). ``compress`` is zlib's level (default 1: 720p frames stay
within a frame period; 9 is ~30 % smaller and several times slower). Frames are
RGBA with ``alpha=True``, RGB otherwise. Two worker threads encode frames in
parallel (each frame is its own file). Each file is written as
``frame_NNNNNN.png.partial`` and renamed, so every ``.png`` present is whole.
Opening removes ``frame_NNNNNN.png`` files left by an earlier render into the
same directory, so the directory never mixes two takes.

The number is the frame's slot: every slot of the show has its file, a slot
the show dropped a hard link to the previous picture's file (a copy where
the file system has no links), so an image sequence plays at the show's rate;
with ``vfr=1`` only the pictures made are written, and the numbers skip.
"""

from __future__ import annotations

import os
import re
import shutil
import threading
from pathlib import Path

import numpy as np

from .base import Output, OutputError, partial_path

FRAME_NAME = re.compile(r"frame_\d{6,}\.png(\.partial)?")


def frame_path(directory: Path, index: int) -> Path:
    return directory / f"frame_{index:06d}.png"


class PngOutput(Output):
    workers = 2  # frames are independent files and zlib runs without the GIL: two cores, two encoders
    def __init__(self, spec, **kw):
        super().__init__(spec, **kw)
        from ..errors import require

        self._image = require("PIL.Image", "test", "the png:// output")
        self.directory = spec.path
        self.every = spec.options["every"]
        self.compress = spec.options["compress"]
        self._written: list[Path] = []
        self._done = threading.Condition()  # a picture's file is whole (its repeats link to it)
        self._whole: set[int] = set()       # slots whose picture was written (not links)
        if self.directory.exists() and not self.directory.is_dir():
            raise OutputError(f"{spec.url}: {self.directory} exists and is not a directory")
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            for entry in os.scandir(self.directory):
                if FRAME_NAME.fullmatch(entry.name) and entry.is_file():
                    os.unlink(entry.path)
        except OSError as exc:
            raise OutputError(f"{spec.url}: cannot prepare {self.directory}: {exc}") from exc

    def _encode(self, frame: np.ndarray, index: int) -> None:
        if index % self.every:
            return
        path = frame_path(self.directory, index)
        image = self._image.fromarray(frame if self.alpha else np.ascontiguousarray(frame[..., :3]))
        tmp = partial_path(path)
        image.save(tmp, format="PNG", compress_level=self.compress)
        os.replace(tmp, path)
        with self._done:
            self._written.append(path)
            self._whole.add(index)
            self._done.notify_all()

    def _repeat(self, frame, info, source) -> None:
        if info.slot % self.every:
            return
        src, path = frame_path(self.directory, source.slot), frame_path(self.directory, info.slot)
        if source.slot % self.every:  # not written (every=N): this slot is a picture of its own
            self._encode(frame, info.slot)
            return
        with self._done:  # the other encoder may still be writing the picture (it took it off the queue first)
            self._done.wait_for(lambda: source.slot in self._whole or self._error is not None, timeout=10)
        if not src.exists():
            self._encode(frame, info.slot)
            return
        tmp = partial_path(path)
        tmp.unlink(missing_ok=True)
        try:
            os.link(src, tmp)
        except OSError:
            shutil.copyfile(src, tmp)
        os.replace(tmp, path)
        with self._done:
            self._written.append(path)

    def _finish(self):
        return sorted(self._written)

    def _salvage(self):
        for entry in os.scandir(self.directory):  # a frame the failure cut off stays no half file
            if entry.name.endswith(".png.partial") and FRAME_NAME.fullmatch(entry.name):
                os.unlink(entry.path)
        return sorted(self._written)
