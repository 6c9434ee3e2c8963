"""``video://OUT.mp4``: H.264 (or HEVC) in MP4/MOV/MKV through PyAV, yuv420p, BT.709.

Options: ``crf`` (0..51, default 18: visually lossless for rendered characters),
``preset`` (x264 preset, default veryfast: keeps up with 1280×720 at 30 fps on
two cores), ``codec`` (h264|hevc), ``odd`` (pad|error: yuv420p needs even width
and height; ``pad`` repeats the last column/row, so the file is one pixel
larger), ``block``, ``queue``.

Video has no alpha. With ``alpha=True`` (frames with a transparent background)
colour is composited over black, which is what the picture looks like without
a keyer; with ``alpha=False`` the alpha channel is ignored.
"""

from __future__ import annotations

import numpy as np

from .base import Output, OutputError
from .pixels import even_size, pad_to, premultiplied_rgba
from .stream import StreamWriter

ENCODERS = {"h264": "libx264", "hevc": "libx265"}
CONTAINERS = {".mp4": "mp4", ".mov": "mov", ".mkv": "matroska"}


class VideoOutput(Output):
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
        container_options = {"movflags": "+faststart"} if suffix in (".mp4", ".mov") else {}
        try:
            spec.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = StreamWriter(spec.path, container=CONTAINERS[suffix], codec=codec, pix_fmt="yuv420p",
                                        width=self.size[0], height=self.size[1], rate=self.fps,
                                        options=options, container_options=container_options)
        except (OSError, RuntimeError) as exc:
            raise OutputError(f"{spec.url}: cannot open {spec.path}: {exc}") from exc

    def _encode(self, frame: np.ndarray, index: int) -> None:
        pixels = premultiplied_rgba(frame) if self.alpha else frame  # the encoder drops alpha
        self._writer.write(pad_to(pixels, *self.size), "rgba", index)

    def _finish(self):
        return [self._writer.finish()]

    def _discard(self) -> None:
        self._writer.discard()
