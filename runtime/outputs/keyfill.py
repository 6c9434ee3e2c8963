"""``keyfill://OUT.mov``: fill and key for a broadcast keyer.

``mode=alpha`` (default) writes one QuickTime file whose codec carries the
alpha channel: ``codec=prores`` (default) is ProRes 4444 (``ap4h``, 10-bit
4:4:4 colour; the 8-bit alpha comes back exactly from the stored 12/16-bit
alpha plane); ``qtrle`` (Animation, lossless 8-bit
ARGB, large files) and ``png`` (PNG-in-MOV, lossless, small, slower to decode)
are the older lossless alternatives. One file cannot drift out of sync with
itself, and it is what playout software reads as fill+key: CasparCG's FFmpeg
producer uses the embedded alpha and drives a DeckLink's fill and key outputs,
vMix and NLEs (Premiere, Resolve, Final Cut) import ProRes 4444 and Animation
with alpha.

``mode=pair`` writes two files for players that cannot decode alpha, e.g. two
HyperDecks feeding a vision mixer's linear keyer: the fill ``OUT.mov`` and the
key ``OUT_A.mov`` (alpha as grey luma, full white = opaque) — the ``_A`` name
is the convention by which CasparCG pairs a separate key file with its fill.
Codecs: ProRes 422 HQ (default; 4:2:2 needs an even width: ``odd=pad``
repeats the last column), ``qtrle`` or ``png`` (both lossless, any size).

``fill=straight`` (default) keeps the frames' straight colour: correct for a
linear keyer in its normal (non-premultiplied) mode and for CasparCG, which
expects straight alpha in files. ``fill=premultiplied`` multiplies colour by
alpha, for keyers set to "pre-multiplied key" (ATEM's option, vMix's
"Premultiplied"); the key is the same in both.

Time as in ``video://``: one frame per slot (a repeated slot is the previous
picture's packet again: ProRes and PNG frames stand alone, so a repeat costs
no encoding), ``?vfr=1`` for presentation times, ``?frag=`` (fragmented,
default on in live shows), and the first frame's timecode as a ``tmcd`` track.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .audiotrack import Sound
from .base import Output, OutputError
from .pixels import even_size, pad_to, premultiplied_rgba
from .stream import StreamWriter, _av

# (encoder, pix_fmt, options) per codec. prores_aw is ~4x faster than prores_ks
# here (11 vs 46 ms per 720p 4444 frame); profile 4 = 4444, 3 = 422 HQ.
ALPHA_CODECS = {
    "prores": ("prores_aw", "yuva444p10le", {"profile": "4", "vendor": "apl0"}),
    "qtrle": ("qtrle", "argb", {}),
    "png": ("png", "rgba", {}),
}
PAIR_CODECS = {
    "prores": ("prores_aw", "yuv422p10le", {"profile": "3", "vendor": "apl0"}),
    "qtrle": ("qtrle", "rgb24", {}),
    "png": ("png", "rgb24", {}),
}
KEY_PIX = {"prores": "yuv422p10le", "qtrle": "rgb24", "png": "gray"}


def key_path(path: Path) -> Path:
    """OUT.mov -> OUT_A.mov, the key file of a pair."""
    return path.with_name(f"{path.stem}_A{path.suffix}")


def prores_key_frame(alpha: np.ndarray):
    """(H, W) uint8 alpha -> yuv422p10le frame with luma = alpha in BT.709 limited range, no chroma.

    Written directly (Y' = 64 + round(876·a/255), Cb = Cr = 512): exact by
    construction and one integer operation on one plane, where swscale would
    convert three RGB channels.
    """
    from .stream import BT709, RANGE_MPEG

    h, w = alpha.shape
    frame = _av().VideoFrame(w, h, "yuv422p10le")
    frame.colorspace, frame.color_range = BT709, RANGE_MPEG
    planes = frame.planes
    y = np.frombuffer(planes[0], dtype=np.uint16).reshape(h, -1)
    y[:, :w] = 64 + (alpha.astype(np.uint32) * 876 + 127) // 255
    for plane in planes[1:]:
        np.frombuffer(plane, dtype=np.uint16)[:] = 512
    return frame


class KeyFillOutput(Sound, Output):
    def __init__(self, spec, **kw):
        super().__init__(spec, **kw)
        opts = spec.options
        self.mode, self.codec = opts["mode"], opts["codec"]
        self.premultiply = opts["fill"] == "premultiplied"
        subsampled = self.mode == "pair" and self.codec == "prores"  # 4:2:2 halves the width
        self.size = even_size(self.width, self.height, even_width=subsampled, even_height=False)
        if self.size != (self.width, self.height) and opts["odd"] == "error":
            raise ValueError(f"{spec.url}: ProRes 422 needs an even width, got {self.width}: "
                             f"render an even size, use ?odd=pad or ?codec=qtrle")
        table = ALPHA_CODECS if self.mode == "alpha" else PAIR_CODECS
        self.fragmented = opts["frag"] if opts["frag"] is not None else self.live
        self._pts0 = 0
        self._writers: list[StreamWriter] = []
        try:
            spec.path.parent.mkdir(parents=True, exist_ok=True)
            self._writers.append(self._open(spec.path, *table[self.codec]))
            if self.mode == "pair":
                encoder, _, options = PAIR_CODECS[self.codec]
                self._writers.append(self._open(key_path(spec.path), encoder, KEY_PIX[self.codec], options))
        except (OSError, RuntimeError) as exc:
            for w in self._writers:
                w.discard()
            raise OutputError(f"{spec.url}: cannot open {spec.path}: {exc}") from exc

    def _open(self, path: Path, encoder: str, pix_fmt: str, options: dict) -> StreamWriter:
        if encoder == "prores_aw" and (self.size[0] % 2 or encoder not in _av().codecs_available):
            encoder = "prores_ks"  # same bitstream and options, ~4x slower, but takes odd widths
        return StreamWriter(path, container="mov", codec=encoder, pix_fmt=pix_fmt, width=self.size[0],
                            height=self.size[1], rate=self.fps, options=options, fragmented=self.fragmented)

    def _writer_with_sound(self):
        return self._writers[0]  # the fill (or the one file of fill + alpha)

    def _start(self, info) -> None:
        self._pts0 = info.slot
        self._place_origin()
        for w in self._writers:
            w.begin(info.timecode)

    def _repeat(self, frame, info, source) -> None:
        for w in self._writers:
            w.repeat(info.slot - self._pts0)

    def _salvage(self):
        return [p for p in (w.salvage() for w in self._writers) if p is not None]

    def _encode(self, frame: np.ndarray, index: int) -> None:
        index -= self._pts0
        size = self.size
        if self.mode == "alpha":
            pixels = premultiplied_rgba(frame) if self.premultiply else frame
            self._writers[0].write(pad_to(pixels, *size), "rgba", index)
            return
        fill = premultiplied_rgba(frame) if self.premultiply else frame  # the fill's encoder drops alpha
        self._writers[0].write(pad_to(fill, *size), "rgba", index)
        key = pad_to(np.ascontiguousarray(frame[..., 3]), *size)
        if self.codec == "prores":
            self._writers[1].write_frame(prores_key_frame(key), index)
        elif self.codec == "qtrle":  # qtrle has no 8-bit grey: R = G = B = alpha
            self._writers[1].write(np.repeat(key[..., None], 3, axis=2), "rgb24", index)
        else:
            self._writers[1].write(key, "gray", index)

    def _finish(self):
        return [w.finish() for w in self._writers]

    def _discard(self) -> None:
        for w in self._writers:
            w.discard()
