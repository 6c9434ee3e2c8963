"""One video stream in one container file through PyAV, written as ``NAME.partial``.

Colour: RGB is converted to Y'CbCr with the BT.709 matrix, limited ("MPEG")
range, and the stream is tagged so (primaries, transfer, matrix = BT.709),
which is what HD players, NLEs and broadcast gear assume for HD material.
"""

from __future__ import annotations

import os
from fractions import Fraction
from pathlib import Path

import numpy as np

from ..errors import require
from .base import finish_partial, partial_path

# Encoders that gain from FFmpeg frame threads (ProRes 4444 at 720p: ~26 -> ~9 ms
# per frame on 2 cores); libx264 runs its own threads, qtrle has none.
FRAME_THREADED = {"prores_aw", "prores_ks", "png"}

BT709 = 1          # AVCOL_PRI_BT709 == AVCOL_TRC_BT709 == AVCOL_SPC_BT709
RANGE_MPEG = 1     # AVCOL_RANGE_MPEG: limited range


def _av():
    return require("av", "video", "video, key+fill and PNG-in-MOV outputs")


class StreamWriter:
    """Encode frames given as numpy arrays into ``path`` (via ``path.partial``).

    path : final file; the container format comes from ``container``, since
           the partial name has no usable extension
    codec, pix_fmt : encoder name and its pixel format
    width, height : encoded size (already even where the format needs it)
    rate : frames per second; the time base is 1/rate and pts is the frame index
    """

    def __init__(self, path: Path, *, container: str, codec: str, pix_fmt: str, width: int, height: int,
                 rate: Fraction, options: dict[str, str] | None = None,
                 container_options: dict[str, str] | None = None):
        av = _av()
        if codec not in av.codecs_available:
            raise RuntimeError(f"this PyAV/FFmpeg build has no encoder {codec!r}")
        self.path = path
        self.pix_fmt = pix_fmt
        self.width, self.height = width, height
        self._yuv = pix_fmt.startswith("yuv")
        self._container = av.open(str(partial_path(path)), mode="w", format=container,
                                  options=container_options or {})
        try:
            stream = self._container.add_stream(codec, rate=rate)
            stream.width, stream.height, stream.pix_fmt = width, height, pix_fmt
            stream.time_base = Fraction(1) / rate
            cc = stream.codec_context
            cc.time_base = Fraction(1) / rate
            if codec in FRAME_THREADED:
                cc.thread_type, cc.thread_count = "FRAME", min(os.cpu_count() or 2, 8)
            if self._yuv:
                cc.color_primaries = cc.color_trc = cc.colorspace = BT709
                cc.color_range = RANGE_MPEG
            stream.options = dict(options or {})
            cc.open()  # a bad size or option fails here, at open, not on the first frame
            self._container.start_encoding()  # the partial file exists from now on, even at 0 frames
            self._stream = stream
        except Exception as exc:
            self._container.close()
            partial_path(path).unlink(missing_ok=True)
            raise RuntimeError(f"{codec} ({pix_fmt}, {width}x{height}): {exc}") from exc
        self._closed = False

    def write(self, pixels: np.ndarray, fmt: str, pts: int) -> None:
        """pixels : (height, width, C) uint8 in PyAV format ``fmt`` ("rgba", "rgb24", "gray")."""
        av = _av()
        frame = av.VideoFrame.from_ndarray(pixels, format=fmt)
        if self._yuv:
            frame = frame.reformat(format=self.pix_fmt, dst_colorspace="itu709", dst_color_range="MPEG",
                                   dst_color_trc=BT709, dst_color_primaries=BT709)
            frame.colorspace, frame.color_range = BT709, RANGE_MPEG
        elif fmt != self.pix_fmt:
            frame = frame.reformat(format=self.pix_fmt)
        self.write_frame(frame, pts)

    def write_frame(self, frame, pts: int) -> None:
        """Encode a ready ``av.VideoFrame`` already in this stream's pixel format."""
        frame.pts = pts
        for packet in self._stream.encode(frame):
            self._container.mux(packet)

    def finish(self) -> Path:
        """Flush the encoder, close the file and give it its final name."""
        for packet in self._stream.encode(None):
            self._container.mux(packet)
        self._container.close()
        self._closed = True
        return finish_partial(self.path)

    def discard(self) -> None:
        """Close without renaming: whatever was written stays as ``NAME.partial``."""
        if not self._closed:
            self._closed = True
            try:
                self._container.close()
            except Exception:  # the encoder already failed; the partial file is what is left
                pass
