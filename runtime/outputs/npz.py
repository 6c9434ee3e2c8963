"""Per-frame arrays streamed to an ``.npz`` (what ``render --positions`` writes), in flat memory.

An npz is a zip of ``.npy`` members; ``np.load`` reads it lazily. Frames arrive one at
a time, and holding them all is 10 GB for ten minutes of the Frog at 60 fps, so each
frame goes to disk as it comes: the first member streams straight into the zip
(stored, ZIP64: zipfile writes a member incrementally and patches its header on
close), and the others, which zipfile cannot write at the same time, into ``.npy``
files beside it that are copied in at the end. Peak disk use is therefore the
archive plus every member but the first, and that is checked before the first
frame: a request the disk cannot hold fails at once with one line.

The archive is written as ``NAME.partial`` and renamed on ``close()`` (a file with
its final name is complete); ``abort()`` removes what was written. A write that fails
anyway (the disk filled meanwhile, a file-size limit) removes what was written and is an
OutputError naming the archive.
"""

from __future__ import annotations

import os
import shutil
import zipfile
from pathlib import Path

import numpy as np

from .base import OutputError

__all__ = ["FrameArrays"]

# room left for the zip's headers and for the rest of the system
_SLACK = 64 * 2**20


class FrameArrays:
    """``FrameArrays(path, n_frames, positions=(V, 3), normals=(V, 3))`` then ``write(positions=…,
    normals=…)`` once per frame, in order, then ``close()``. Every member is (n_frames, *shape)
    float32; names are the npz keys."""

    def __init__(self, path: str | os.PathLike, n_frames: int, dtype=np.float32, **shapes: tuple[int, ...]):
        if not shapes:
            raise ValueError("FrameArrays needs at least one array shape")
        self.path = Path(path)
        self.n_frames = int(n_frames)
        self.dtype = np.dtype(dtype).newbyteorder("<")
        self.shapes = {k: tuple(int(x) for x in v) for k, v in shapes.items()}
        self.names = list(self.shapes)
        self.frame_bytes = {k: int(np.prod(s)) * self.dtype.itemsize for k, s in self.shapes.items()}
        self.written = 0
        self._check_space()
        self._partial = self.path.with_name(self.path.name + ".partial")
        self._temps = {k: self.path.with_name(f"{self.path.name}.{k}.partial") for k in self.names[1:]}
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._zip = zipfile.ZipFile(self._partial, "w", compression=zipfile.ZIP_STORED, allowZip64=True)
            self._first = self._zip.open(f"{self.names[0]}.npy", "w", force_zip64=True)
            self._header(self._first, self.names[0])
            self._files = {}
            for k, p in self._temps.items():
                self._files[k] = open(p, "wb")
                self._header(self._files[k], k)
        except OSError as exc:
            raise self._failed(exc) from None
        except BaseException:
            self.abort()
            raise

    def _check_space(self) -> None:
        data = {k: self.n_frames * b for k, b in self.frame_bytes.items()}
        need = sum(data.values()) + sum(v for k, v in data.items() if k != self.names[0]) + _SLACK
        parent = self.path.parent if self.path.parent.exists() else Path.cwd()
        free = shutil.disk_usage(parent).free
        if need > free:
            raise OutputError(
                f"{self.path}: {self.n_frames} frames of {', '.join(self.names)} need {need / 2**30:.1f} GiB "
                f"while writing, {free / 2**30:.1f} GiB are free on {parent}; render fewer frames "
                f"(--duration, --fps) or write elsewhere"
            )

    def _header(self, fh, name: str) -> None:
        np.lib.format.write_array_header_2_0(
            fh, {"descr": self.dtype.str, "fortran_order": False, "shape": (self.n_frames, *self.shapes[name])}
        )

    def write(self, **frames: np.ndarray) -> None:
        """Append one frame of every array (each of its member's shape; cast to float32)."""
        if self.written >= self.n_frames:
            raise OutputError(f"{self.path}: more than the {self.n_frames} frames announced")
        if set(frames) != set(self.names):
            raise ValueError(f"expected arrays {self.names}, got {sorted(frames)}")
        for k, a in frames.items():
            a = np.ascontiguousarray(a, self.dtype)
            if a.shape != self.shapes[k]:
                raise ValueError(f"{k}: expected shape {self.shapes[k]}, got {a.shape}")
            try:
                (self._first if k == self.names[0] else self._files[k]).write(memoryview(a).cast("B"))
            except OSError as exc:
                raise self._failed(exc) from None
        self.written += 1

    def _failed(self, exc: OSError) -> OutputError:
        """Drop what was written; the error naming the archive and what the system said."""
        self.abort()
        return OutputError(f"{self.path}: cannot write: {exc.strerror or exc} (after {self.written} of "
                           f"{self.n_frames} frames; nothing is left behind)")

    def close(self) -> Path:
        """Finish the archive (the frame count must match) and give it its final name."""
        if self.written != self.n_frames:
            self.abort()
            raise OutputError(f"{self.path}: {self.written} frames written, {self.n_frames} announced")
        try:
            self._first.close()
            for k, fh in self._files.items():
                fh.close()
                with open(self._temps[k], "rb") as src, self._zip.open(f"{k}.npy", "w", force_zip64=True) as dst:
                    shutil.copyfileobj(src, dst, 8 * 2**20)
                os.unlink(self._temps[k])  # before the next copy: the disk holds one spare member at most
            self._zip.close()
            os.replace(self._partial, self.path)
        except OSError as exc:
            raise self._failed(exc) from None
        except BaseException:
            self.abort()
            raise
        return self.path

    def abort(self) -> None:
        """Drop everything written so far (safe to call twice)."""
        for fh in [getattr(self, "_first", None), *getattr(self, "_files", {}).values()]:
            try:
                if fh is not None:
                    fh.close()
            except (OSError, ValueError):
                pass
        try:
            self._zip.close()
        except (OSError, ValueError, AttributeError):
            pass
        for p in [getattr(self, "_partial", None), *getattr(self, "_temps", {}).values()]:
            if p is not None:
                try:
                    os.unlink(p)
                except OSError:
                    pass
