"""``video://OUT.mp4``: H.264 (or HEVC) in MP4/MOV/MKV through PyAV, yuv420p, BT.709.

Options: ``crf`` (0..51, default 18: visually lossless for rendered characters),
``preset`` (x264 preset, default veryfast: keeps up with 1280×720 at 30 fps on
two cores), ``codec`` (h264|hevc), ``odd`` (pad|error: yuv420p needs even width
and height; ``pad`` repeats the last column/row, so the file is one pixel
larger), ``vfr`` (0: one frame per slot, a dropped slot encodes the previous
picture again; 1: only the pictures made, each at its slot's time), ``frag``
(mp4/mov fragmented, one fragment a second: default on in live shows, so a
full disk or a crash leaves a file readable up to its last second; off in
renders), ``block``, ``queue``. MP4 and MOV carry the first frame's SMPTE
timecode as a ``tmcd`` track.
With an audio input the file carries its sound (AAC in mp4/mkv, 16-bit PCM in mov) placed by
its stamps (`runtime.outputs.audiotrack`); ``audio=0`` leaves it out.

Video has no alpha. With ``alpha=True`` (frames with a transparent background)
colour is composited over black, which is what the picture looks like without
a keyer; with ``alpha=False`` the alpha channel is ignored.
"""

from __future__ import annotations

import numpy as np

from .audiotrack import Sound
from .base import Output, OutputError
from .pixels import even_size, pad_to, premultiplied_rgba
from .stream import StreamWriter

ENCODERS = {"h264": "libx264", "hevc": "libx265"}
CONTAINERS = {".mp4": "mp4", ".mov": "mov", ".mkv": "matroska"}


class VideoOutput(Sound, Output):
    def __init__(self, spec, **kw):
        super().__init__(spec, **kw)
        opts = spec.options
        self.size = even_size(self.width, self.height)
        if self.size != (self.width, self.height) and opts["odd"] == "error":
            raise ValueError(f"{spec.url}: yuv420p video needs an even width and height, got "
                             f"{self.width}x{self.height}: render an even size or use ?odd=pad")
        codec = ENCODERS[opts["codec"]]
        options = {"crf": str(opts["crf"]), "preset": opts["preset"]}
        if codec == "libx265":
            options["x265-params"] = "log-level=error"
            options["tag"] = "hvc1"  # plays in QuickTime/Safari
        suffix = spec.path.suffix.lower()
        movie = suffix in (".mp4", ".mov")
        container_options = {"movflags": "+faststart"} if movie else {}
        self.fragmented = movie and (opts["frag"] if opts["frag"] is not None else self.live)
        self._pts0 = 0
        try:
            spec.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = StreamWriter(spec.path, container=CONTAINERS[suffix], codec=codec, pix_fmt="yuv420p",
                                        width=self.size[0], height=self.size[1], rate=self.fps,
                                        options=options, container_options=container_options,
                                        fragmented=self.fragmented)
        except (OSError, RuntimeError) as exc:
            raise OutputError(f"{spec.url}: cannot open {spec.path}: {exc}") from exc

    def _writer_with_sound(self):
        return self._writer

    def _start(self, info) -> None:
        self._pts0 = info.slot  # the file starts at its first slot, stamped with that slot's timecode
        self._place_origin()
        self._writer.begin(info.timecode)

    def _encode(self, frame: np.ndarray, index: int) -> None:
        pixels = premultiplied_rgba(frame) if self.alpha else frame  # the encoder drops alpha
        self._writer.write(pad_to(pixels, *self.size), "rgba", index - self._pts0)

    def _repeat(self, frame, info, source) -> None:
        self._writer.repeat(info.slot - self._pts0)

    def _finish(self):
        return [self._writer.finish()]

    def _salvage(self):
        kept = self._writer.salvage()
        return [kept] if kept else []

    def _discard(self) -> None:
        self._writer.discard()
