"""Outputs by URL: ``png://DIR/``, ``video://OUT.mp4``, ``keyfill://OUT.mov``, ``ndi://NAME``, ``null://``,
and the parsing of ``window://`` (the renderer opens windows).

    spec = parse_output_url("video://take.mp4?crf=20")
    with open_output("keyfill://lower-third.mov", width=1280, height=720, fps=30, alpha=True) as out:
        out.write(frame)          # (720, 1280, 4) uint8 RGBA, top row first, straight alpha
    files = out.close()           # [Path('.../lower-third.mov')]; safe to call again

See :mod:`runtime.outputs.base` for the frame contract, threading, dropping and
``.partial`` files, and each scheme's module for its options.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

from .base import Output, OutputError, frame_rate
from .frameinfo import FrameInfo
from .url import SCHEMES, OutputSpec, parse_output_url, wants_alpha

__all__ = ["FrameInfo", "Output", "OutputError", "OutputSpec", "SCHEMES", "frame_rate", "open_output",
           "parse_output_url", "wants_alpha", "DISPLAYS"]

DISPLAYS = ("window", "preview")  # schemes the show draws itself (displays are not outputs)


def open_output(url: str | OutputSpec, *, width: int, height: int, fps: float | Fraction, alpha: bool = False,
                block: bool | None = None, live: bool = False) -> Output:
    """Open a file or null output.

    width, height : frame size in pixels; fps : frames per second (29.97 → 30000/1001)
    alpha : the frames' alpha is meaningful (transparent background); PNG then
            keeps it and video composites over black; key+fill always writes it
    block : the caller's default for a full encoder queue (True: wait, False:
            repeat the last picture and count); a ``?block=`` in the URL wins
    live  : a live show: block defaults to False and movies are fragmented (``?frag=1``), so a crash
            or a full disk leaves a file readable up to its last whole fragment
    """
    spec = url if isinstance(url, OutputSpec) else parse_output_url(url)
    kw: dict[str, Any] = dict(width=width, height=height, fps=fps, alpha=alpha, block=block, live=live)
    if spec.kind in DISPLAYS:
        raise ValueError(f"{spec.url}: {spec.kind}:// is not opened by open_output(): the renderer opens windows "
                         f"(pass parse_output_url(url) to it); open_output takes {_file_forms()}")
    if spec.kind == "png":
        from .png import PngOutput
        return PngOutput(spec, **kw)
    if spec.kind == "video":
        from .video import VideoOutput
        return VideoOutput(spec, **kw)
    if spec.kind == "keyfill":
        from .keyfill import KeyFillOutput
        return KeyFillOutput(spec, **kw)
    if spec.kind == "ndi":
        from .ndi import NdiOutput
        return NdiOutput(spec, **kw)
    from .null import NullOutput
    return NullOutput(spec, **kw)


def _file_forms() -> str:
    return ", ".join(s.form for s in SCHEMES.values() if s.name not in DISPLAYS)
