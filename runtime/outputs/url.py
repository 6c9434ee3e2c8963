"""Output URLs: ``scheme://PATH?option=value&...`` parsed into an :class:`OutputSpec`.

Pure parsing, no I/O. Each scheme's options are data (:data:`SCHEMES`), so the
error for an unknown scheme, an unknown option or a bad value names it and the
expected form. Paths are percent-decoded and resolved against the current
directory at parse time; nothing is created until the output is opened.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Mapping
from urllib.parse import unquote


@dataclass(frozen=True)
class Option:
    """One URL option: ``parse(text) -> value`` raises ValueError; ``form`` says what it takes."""

    name: str
    parse: Callable[[str], Any]
    default: Any
    form: str


@dataclass(frozen=True)
class Scheme:
    """A scheme's expected form (``video://OUT.mp4``), its path rule and its options."""

    name: str
    form: str
    path: str  # "file", "dir", "name" (ndi://NAME: a source name, not a path) or "none"
    extensions: tuple[str, ...]
    options: tuple[Option, ...]

    def option(self, name: str) -> Option | None:
        return next((o for o in self.options if o.name == name), None)


@dataclass(frozen=True)
class OutputSpec:
    """A parsed output URL.

    kind : the scheme ("png", "video", "keyfill", "ndi", "window", "preview", "null")
    path : absolute path (a directory for png, a file for video/keyfill), None otherwise
    options : every option of the scheme, given or default, parsed to Python values
    given : names of the options the URL spelled out (callers' defaults yield to them)
    name : the source name of a named output (``ndi://NAME``), None otherwise
    """

    kind: str
    url: str
    path: Path | None
    options: Mapping[str, Any] = field(default_factory=dict)
    given: frozenset[str] = frozenset()
    name: str | None = None


def _integer(lo: int, hi: int | None = None) -> tuple[Callable[[str], int], str]:
    form = f"an integer {lo}..{hi}" if hi is not None else f"an integer >= {lo}"

    def parse(text: str) -> int:
        value = int(text.strip())  # ValueError on junk
        if value < lo or (hi is not None and value > hi):
            raise ValueError(text)
        return value

    return parse, form


def _choice(*values: str) -> tuple[Callable[[str], str], str]:
    def parse(text: str) -> str:
        if text not in values:
            raise ValueError(text)
        return text

    return parse, "one of " + "|".join(values)


_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}


def _boolean() -> tuple[Callable[[str], bool], str]:
    def parse(text: str) -> bool:
        low = text.strip().lower()
        if low in _TRUE:
            return True
        if low in _FALSE:
            return False
        raise ValueError(text)

    return parse, "1|0 (or true|false, yes|no, on|off)"


def _text() -> tuple[Callable[[str], str], str]:
    return (lambda text: text), "any text"


def _ndi_groups() -> tuple[Callable[[str], str], str]:
    def parse(text: str) -> str:
        groups = [g.strip() for g in text.split(",")]
        if not all(groups) or any(c in g for g in groups for c in "<>&\"'"):
            raise ValueError(text)
        return ",".join(groups)

    return parse, "comma-separated NDI group names, e.g. studio-a,graphics"


_HOST = re.compile(r"[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?(:[0-9]{1,5})?")


def _ndi_addresses() -> tuple[Callable[[str], str], str]:
    def parse(text: str) -> str:
        hosts = [h.strip() for h in text.split(",")]
        if not all(_HOST.fullmatch(h) for h in hosts):
            raise ValueError(text)
        if any(":" in h and not 0 < int(h.rsplit(":", 1)[1]) < 65536 for h in hosts):
            raise ValueError(text)
        return ",".join(hosts)

    return parse, "an NDI discovery server's address, HOST or HOST:PORT (several: comma-separated)"


def _opt(name: str, kind: tuple[Callable[[str], Any], str], default: Any) -> Option:
    return Option(name, kind[0], default, kind[1])


X264_PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow", "slower", "veryslow")

# Encoding runs on a worker thread behind a bounded queue. block=1 (files'
# default): a full queue makes write() wait, so an offline render never loses a
# frame. block=0 (live): a full queue drops the frame and counts it.
_QUEUED = (
    _opt("block", _boolean(), True),
    _opt("queue", _integer(1, 256), 8),
)
# vfr=0 (default): one frame per slot of the show, a dropped slot repeats the previous picture;
# vfr=1: only the pictures made, each at its slot's presentation time.
_VFR = _opt("vfr", _boolean(), False)
# frag (mp4/mov): fragmented, readable up to the last whole fragment after a crash or a full disk.
# None: on for live shows, off for offline renders (a plain file with its index at the front).
_FRAG = Option("frag", _boolean()[0], None, _boolean()[1])
# audio=0: no sound in the file even when the show has an audio input (runtime/outputs/audiotrack.py)
_AUDIO = _opt("audio", _boolean(), True)

SCHEMES: dict[str, Scheme] = {
    s.name: s
    for s in (
        Scheme("png", "png://DIR/", "dir", (), (
            _opt("every", _integer(1), 1),
            _opt("compress", _integer(0, 9), 1),
            _VFR,
            *_QUEUED,
        )),
        Scheme("video", "video://OUT.mp4", "file", (".mp4", ".mov", ".mkv"), (
            _opt("crf", _integer(0, 51), 18),
            _opt("preset", _choice(*X264_PRESETS), "veryfast"),
            _opt("codec", _choice("h264", "hevc"), "h264"),
            _opt("odd", _choice("pad", "error"), "pad"),
            _VFR, _FRAG, _AUDIO,
            *_QUEUED,
        )),
        Scheme("keyfill", "keyfill://OUT.mov", "file", (".mov",), (
            _opt("mode", _choice("alpha", "pair"), "alpha"),
            _opt("codec", _choice("prores", "qtrle", "png"), "prores"),
            _opt("fill", _choice("straight", "premultiplied"), "straight"),
            _opt("odd", _choice("pad", "error"), "pad"),
            _VFR, _FRAG, _AUDIO,
            *_QUEUED,
        )),
        # a live NDI source: fill and key in one stream (runtime/outputs/ndi.py); live, so it drops
        # rather than waits (block=0) and keeps its queue short (2 frames: latency over smoothness)
        Scheme("ndi", "ndi://NAME", "name", (), (
            _opt("alpha", _boolean(), True),
            _opt("groups", _ndi_groups(), ""),
            _opt("ip", _ndi_addresses(), ""),
            _opt("block", _boolean(), False),
            _opt("queue", _integer(1, 256), 2),
        )),
        Scheme("window", "window://", "none", (), (
            _opt("title", _text(), "Mimesys"),
            _opt("vsync", _boolean(), True),
            _opt("fullscreen", _boolean(), False),
        )),
        Scheme("preview", "preview://", "none", (), (
            _opt("title", _text(), "Mimesys preview"),
            _opt("monitor", _boolean(), True),
        )),
        Scheme("null", "null://", "none", (), ()),
    )
}


def expected_forms() -> str:
    return ", ".join(s.form for s in SCHEMES.values())


def parse_output_url(url: str) -> OutputSpec:
    """Parse an output URL; ValueError names the bad part and the expected form."""
    if not isinstance(url, str):
        raise ValueError(f"output URL must be a string, not {type(url).__name__}: expected one of {expected_forms()}")
    name, sep, rest = url.partition("://")
    if not sep:
        raise ValueError(f"output {url!r} is not a URL: expected one of {expected_forms()}")
    scheme = SCHEMES.get(name.lower())
    if scheme is None:
        raise ValueError(f"unknown output scheme {name!r} in {url!r}: expected one of {expected_forms()}")
    raw_path, _, query = rest.partition("?")
    name = _name(scheme, unquote(raw_path), url) if scheme.path == "name" else None
    path = None if scheme.path == "name" else _path(scheme, unquote(raw_path), url)
    options, given = _options(scheme, query, url)
    return OutputSpec(scheme.name, url, path, MappingProxyType(options), frozenset(given), name)


def wants_alpha(spec: OutputSpec) -> bool:
    """True when the output carries a key: the renderer then clears to alpha 0 instead of drawing the
    studio background (``keyfill://``, and ``ndi://`` unless ``?alpha=0``)."""
    return spec.kind == "keyfill" or (spec.kind == "ndi" and bool(spec.options.get("alpha")))


_NOT_IN_NAMES = '/\\<>&"'  # a path separator, or what would break the XML NDI sends names in


def _name(scheme: Scheme, text: str, url: str) -> str:
    """The source name of ``ndi://NAME``: what receivers list as ``HOST (NAME)``."""
    text = text.rstrip("/")
    if not text or len(text) > 200 or any(c in text for c in _NOT_IN_NAMES) or not text.isprintable():
        raise ValueError(f"{scheme.name}:// needs a source name of up to 200 printable characters without "
                         f"{' '.join(_NOT_IN_NAMES)} in {url!r}: expected {scheme.form}, e.g. {scheme.name}://frog")
    return text


def _path(scheme: Scheme, text: str, url: str) -> Path | None:
    if scheme.path == "none":
        if text:
            raise ValueError(f"{scheme.name}:// takes no path, got {text!r} in {url!r}: expected {scheme.form}")
        return None
    if not text:
        raise ValueError(f"{scheme.name}:// needs a {'directory' if scheme.path == 'dir' else 'file'} in {url!r}: "
                         f"expected {scheme.form}")
    path = Path(os.path.abspath(os.path.expanduser(text)))
    if scheme.path == "file":
        if text.endswith(("/", os.sep)):
            raise ValueError(f"{scheme.name}:// needs a file, not the directory {text!r} in {url!r}: expected {scheme.form}")
        if path.suffix.lower() not in scheme.extensions:
            exts = ", ".join(scheme.extensions)
            raise ValueError(f"{scheme.name}:// file {text!r} in {url!r} has the wrong extension: "
                             f"expected {scheme.form} ({exts})")
    return path


def _options(scheme: Scheme, query: str, url: str) -> tuple[dict[str, Any], set[str]]:
    values = {o.name: o.default for o in scheme.options}
    given: set[str] = set()
    takes = ", ".join(o.name for o in scheme.options) or "no options"
    for pair in filter(None, query.split("&")):
        key, eq, text = pair.partition("=")
        key, text = unquote(key), unquote(text)
        option = scheme.option(key)
        if option is None:
            raise ValueError(f"unknown option {key!r} in {url!r}: {scheme.name}:// takes {takes}")
        if key in given:
            raise ValueError(f"option {key!r} given twice in {url!r}")
        if not eq:
            raise ValueError(f"option {key!r} in {url!r} has no value: expected {key}=<{option.form}>")
        try:
            values[key] = option.parse(text)
        except ValueError:
            raise ValueError(f"bad value {text!r} for option {key!r} in {url!r}: expected {option.form}") from None
        given.add(key)
    return values, given
