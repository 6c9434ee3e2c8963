"""One video stream in one container file through PyAV, written as ``NAME.partial``.

Colour: RGB is converted to Y'CbCr with the BT.709 matrix, limited ("MPEG")
range, and the stream is tagged so (primaries, transfer, matrix = BT.709),
which is what HD players, NLEs and broadcast gear assume for HD material.

Time: the stream's time base is 1/rate and a frame's pts is its slot. The
container's header (and with it the start timecode: a QuickTime ``tmcd`` track
in mov/mp4, read by ffprobe, Resolve and Premiere) is written with the first
frame, whose slot's timecode it carries.

Fragmented movies (``fragmented=True``, what live shows write): an empty
``moov`` up front, then one ``moof`` + ``mdat`` fragment per second, so a file
cut off anywhere reads up to its last whole fragment. The file is written
through `FragmentFile`, which follows the top-level boxes as they go out; when
a write fails (a full disk) it cuts the file back to the end of the last whole
fragment and takes nothing more, so what stays is a clean, readable movie.
"""

from __future__ import annotations

import io
import os
import struct
from fractions import Fraction
from pathlib import Path

import numpy as np

from ..errors import require
from .base import finish_partial, partial_path

# Encoders that gain from FFmpeg frame threads (ProRes 4444 at 720p: ~26 -> ~9 ms
# per frame on 2 cores); libx264 runs its own threads, qtrle has none.
FRAME_THREADED = {"prores_aw", "prores_ks", "png"}
# Intra-only encoders: every packet stands alone, so a repeated picture is its packet again (no encoding).
INTRA = {"prores_aw", "prores_ks", "png"}

BT709 = 1          # AVCOL_PRI_BT709 == AVCOL_TRC_BT709 == AVCOL_SPC_BT709
RANGE_MPEG = 1     # AVCOL_RANGE_MPEG: limited range

FRAGMENT_US = 1_000_000  # one fragment per second of video
FRAGMENTED = {"movflags": "empty_moov+default_base_moof", "frag_duration": str(FRAGMENT_US)}
IO_BUFFER = 1 << 20      # bytes PyAV hands to FragmentFile at a time


def _av():
    return require("av", "video", "video, key+fill and PNG-in-MOV outputs")


class FragmentFile(io.RawIOBase):
    """A write-only file that knows where its last whole fragment ends.

    It parses the ISO-BMFF top-level box headers as the bytes pass (size, type; 64-bit sizes
    too) and remembers the end of the last ``moov``, ``mdat`` or ``mfra`` box: a file cut
    there is a complete fragmented movie. A failing write cuts the file back there, records
    the error (`error`) and makes every later write a no-op; the caller decides what to say.
    """

    SAFE = {b"moov", b"mdat", b"mfra"}

    def __init__(self, path: Path):
        super().__init__()
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        self.pos = 0          # where the next byte goes (== size: the muxer writes in order)
        self.good = 0         # end of the last whole fragment
        self.boxes = 0        # whole fragments (mdat boxes) in the file
        self.error: OSError | None = None
        self._box_end = 0     # end of the top-level box being written (0: at a box boundary)
        self._box_type = b""
        self._head = b""      # a box header split across writes

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return False  # fragmented movies are written straight through

    def tell(self) -> int:
        return self.pos

    def write(self, data) -> int:
        n = len(data)
        if self.error is not None:
            return n  # the file ended at its last whole fragment; the muxer's trailer goes nowhere
        view = memoryview(data)
        try:
            done = 0
            while done < n:
                done += os.write(self.fd, view[done:])
        except OSError as exc:
            self._cut(exc)
            return n
        self._follow(view)
        return n

    def _follow(self, data) -> None:
        """Advance over `data` (bytes just written at self.pos), noting each top-level box end."""
        i, n = 0, len(data)
        while i < n:
            if self._box_end > self.pos + i:  # inside a box: skip to its end
                step = min(n - i, self._box_end - (self.pos + i))
                i += step
                if self.pos + i == self._box_end:
                    self._ended()
                continue
            need = 16 if len(self._head) >= 4 and self._head[:4] == b"\0\0\0\1" else 8
            take = min(n - i, need - len(self._head))
            self._head += bytes(data[i:i + take])
            i += take
            if len(self._head) >= 4 and self._head[:4] == b"\0\0\0\1" and len(self._head) < 16:
                continue
            if len(self._head) < 8:
                continue
            size = struct.unpack(">I", self._head[:4])[0]
            start = self.pos + i - len(self._head)
            if size == 1:
                size = struct.unpack(">Q", self._head[8:16])[0]
            if size < len(self._head):  # 0 (to the end of the file) or nonsense: stop following
                self._box_end, self._head = 1 << 62, b""
                continue
            self._box_type, self._box_end, self._head = self._head[4:8], start + size, b""
            if self.pos + i == self._box_end:
                self._ended()
        self.pos += n

    def _ended(self) -> None:
        if self._box_type in self.SAFE:
            self.good = self._box_end
            self.boxes += self._box_type == b"mdat"

    def _cut(self, exc: OSError) -> None:
        self.error = exc
        try:
            os.ftruncate(self.fd, self.good)
        except OSError:
            pass

    def close(self) -> None:
        if not self.closed:
            try:
                os.close(self.fd)
            finally:
                super().close()


class StreamWriter:
    """Encode frames given as numpy arrays into ``path`` (via ``path.partial``).

    path : final file; the container format comes from ``container``, since
           the partial name has no usable extension
    codec, pix_fmt : encoder name and its pixel format
    width, height : encoded size (already even where the format needs it)
    rate : frames per second; the time base is 1/rate and pts is the frame's slot
    fragmented : write a fragmented movie through `FragmentFile` (mov/mp4)
    """

    def __init__(self, path: Path, *, container: str, codec: str, pix_fmt: str, width: int, height: int,
                 rate: Fraction, options: dict[str, str] | None = None,
                 container_options: dict[str, str] | None = None, fragmented: bool = False):
        av = _av()
        if codec not in av.codecs_available:
            raise RuntimeError(f"this PyAV/FFmpeg build has no encoder {codec!r}")
        self.path = path
        self.pix_fmt = pix_fmt
        self.width, self.height = width, height
        self.rate = Fraction(rate)
        self._yuv = pix_fmt.startswith("yuv")
        self._intra = codec in INTRA
        self._file = FragmentFile(partial_path(path)) if fragmented else None
        copts = dict(container_options or {})
        options = dict(options or {})
        if fragmented:
            copts.pop("movflags", None)  # faststart rewrites the file at the end: not for fragments
            copts.update(FRAGMENTED)
            if codec in ("libx264", "libx265"):
                # no B-frames: an empty moov has no edit list, so reordered frames would start the
                # file two frames late against its timecode
                options["bf"] = "0"
        if not fragmented:  # the partial file exists from the start (the header waits for the first frame)
            partial_path(path).touch()
        target = self._file if fragmented else str(partial_path(path))
        kw = {"buffer_size": IO_BUFFER} if fragmented else {}
        self._container = av.open(target, mode="w", format=container, options=copts, **kw)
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
            stream.options = options
            cc.open()  # a bad size or option fails here, at open, not on the first frame
            self._stream = stream
        except Exception as exc:
            self._close_container()
            partial_path(path).unlink(missing_ok=True)
            raise RuntimeError(f"{codec} ({pix_fmt}, {width}x{height}): {exc}") from exc
        self._started = False
        self._closed = False
        self.timecode: str | None = None
        self._last_frame = None           # the last picture, for encoders that must encode a repeat
        self._last_pts: int | None = None
        self._last_packet: tuple | None = None  # (bytes, pts) of the last picture's packet (intra codecs)
        self._dups: dict[int, list[int]] = {}   # picture pts -> repeat pts waiting for its packet
        self.audio = None                 # an AudioTrack (add_audio), muxed beside the pictures
        self.written = 0                  # frames muxed (pictures and repeats)
        self.encoded = 0                  # frames sent to the encoder (a repeated packet is not)

    def add_audio(self):
        """A mono audio stream beside the pictures (`runtime.outputs.audiotrack`); before the first frame."""
        from .audiotrack import AudioTrack

        if self._started:
            raise RuntimeError("add_audio after the first frame")
        if self.audio is None:
            self.audio = AudioTrack(self._container, self._container.format.name.split(",")[0],
                                    fragmented=self._file is not None)
        return self.audio

    # -- writing ----------------------------------------------------------------
    def begin(self, timecode: str | None = None) -> None:
        """Write the header, with the start timecode (the first frame's) as a tmcd track where it can."""
        if self._started:
            return
        if timecode and self._container.format.name.split(",")[0] in ("mov", "mp4"):
            self._container.metadata["timecode"] = timecode
            self.timecode = timecode
        self._container.start_encoding()
        self._started = True
        self._check_file()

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
        self.begin()
        if self.audio is not None:
            self.audio.pump()
        frame.pts = pts
        self._last_frame, self._last_pts = frame, pts
        self.encoded += 1
        self._mux(self._stream.encode(frame))

    def repeat(self, pts: int) -> None:
        """The last picture again at `pts`: its packet again (intra codecs), else encoded again."""
        if self._last_frame is None:
            raise RuntimeError("repeat before the first picture")
        if self.audio is not None:
            self.audio.pump()
        if not self._intra:
            self._last_frame.pts = pts
            self.encoded += 1
            self._mux(self._stream.encode(self._last_frame))
            return
        if self._last_packet is not None and self._last_packet[1] == self._last_pts:
            self._mux_copy(self._last_packet[0], pts)
        else:  # the frame-threaded encoder still holds the picture: the copy follows its packet
            self._dups.setdefault(self._last_pts, []).append(pts)

    def _mux(self, packets) -> None:
        for packet in packets:
            pts = packet.pts  # in the codec's time base (mux rescales it to the stream's)
            if self._intra:
                self._last_packet = (bytes(packet), pts)
            self._container.mux(packet)
            self.written += 1
            for pts in self._dups.pop(pts, ()):
                self._mux_copy(self._last_packet[0], pts)
        self._check_file()

    def _mux_copy(self, data: bytes, pts: int) -> None:
        av = _av()
        packet = av.Packet(data)
        packet.pts = packet.dts = pts
        packet.duration = 1
        packet.time_base = self._stream.codec_context.time_base
        packet.stream = self._stream
        packet.is_keyframe = True
        self._container.mux(packet)
        self.written += 1

    def _check_file(self) -> None:
        if self._file is not None and self._file.error is not None:
            raise self._file.error

    # -- ending -------------------------------------------------------------------
    def finish(self) -> Path:
        """Flush the encoder, close the file and give it its final name."""
        self.begin()
        if self.audio is not None:
            self.audio.finish()
        self._mux(self._stream.encode(None))
        self._closed = True
        try:
            self._container.close()
        finally:
            if self._file is not None:
                self._file.close()
        self._check_file()
        return finish_partial(self.path)

    def salvage(self) -> Path | None:
        """After a failed write: a fragmented file keeps its whole fragments under its final name
        (returned); anything else stays ``.partial`` (None)."""
        if self._closed:
            return None
        self._closed = True
        self._close_container()
        if self._file is None or self._file.error is None or not self._file.boxes:
            return None
        return finish_partial(self.path)

    def discard(self) -> None:
        """Close without renaming: whatever was written stays as ``NAME.partial``."""
        if not self._closed:
            self._closed = True
            self._close_container()

    def _close_container(self) -> None:
        try:
            self._container.close()
        except Exception:  # the encoder or the disk already failed; what is on disk is what is left
            pass
        if self._file is not None:
            try:
                self._file.close()
            except OSError:
                pass
