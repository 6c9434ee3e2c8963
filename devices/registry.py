"""URL registry: ``devices.open("scheme://...")``.

Like pyserial's URL handlers, every scheme is a module, found by naming
convention (`devices/schemes/<scheme>.py`), or registered by the user with
`register_scheme`. A scheme module provides:

- ``FORM``: the expected URL form, quoted in error messages;
- ``OPTIONS``: ``{name: Option}``, the query options it accepts;
- ``make(url: URL, opts: dict, alias, store) -> Device``;
- optionally ``channels(url: URL, opts: dict) -> list[str]``.

An unknown scheme or option is a ValueError naming it and the expected form.
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass
from typing import Any, Callable
from urllib.parse import parse_qsl, unquote, urlsplit

from .base import MAX_CHANNELS, ChannelStore, Device

SCHEMES = ("osc", "vmc", "livelink", "midi", "midifile", "hid", "serial", "sim", "replay", "loop", "audio", "audiofile")
_user_schemes: dict[str, Any] = {}


@dataclass(frozen=True)
class Option:
    """One URL query option: a converter (str -> value), its default and a help line."""

    convert: Callable[[str], Any]
    default: Any
    help: str = ""


def flag(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"expected 0 or 1, got {text!r}")


COMMON = {
    "stale": Option(float, 1.0, "seconds without a sample before the device reads stale"),
    "retry_max": Option(float, 2.0, "longest wait between reconnect attempts (s)"),
    "max_channels": Option(int, MAX_CHANNELS, "distinct channel names held at most; samples on further new names "
                                      "are refused and counted"),
}


@dataclass(frozen=True)
class URL:
    """A parsed device URL. `target` is host/port name or path (percent-decoded)."""

    text: str
    scheme: str
    target: str
    host: str | None
    port: int | None
    query: tuple

    @classmethod
    def parse(cls, text: str) -> "URL":
        if "://" not in text:
            raise ValueError(f"device URL {text!r} has no scheme: expected scheme://..., "
                             f"one of {', '.join(SCHEMES)}")
        parts = urlsplit(text)
        scheme = parts.scheme.lower()
        target = unquote(parts.netloc + parts.path)
        host, port = None, None
        m = re.fullmatch(r"\[?([^\[\]]*?)\]?:(\d+)", parts.netloc)
        if m and not parts.path.strip("/"):
            host, port = m.group(1) or None, int(m.group(2))
        query = tuple(parse_qsl(parts.query, keep_blank_values=True))
        return cls(text, scheme, target, host, port, query)

    def options(self, spec: dict, form: str) -> dict:
        """Convert the query against `spec` (plus the common options).

        Raises ValueError naming an unknown option or a bad value, with the expected form.
        """
        allowed = {**COMMON, **spec}
        out = {k: o.default for k, o in allowed.items()}
        for key, raw in self.query:
            if key not in allowed:
                raise ValueError(f"unknown option {key!r} in {self.text!r}: expected {form} "
                                 f"with options {', '.join(sorted(allowed))}")
            try:
                out[key] = allowed[key].convert(raw)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"bad value {key}={raw!r} in {self.text!r}: {exc} "
                                 f"({allowed[key].help})") from None
        return out


def register_scheme(name: str, module: Any) -> None:
    """Add (or replace) a scheme: `module` is any object with FORM, OPTIONS and make()."""
    for attr in ("FORM", "OPTIONS", "make"):
        if not hasattr(module, attr):
            raise TypeError(f"scheme {name!r} handler lacks {attr}")
    _user_schemes[name.lower()] = module


def scheme_module(name: str) -> Any:
    """The handler of scheme `name`: user-registered first, then devices.schemes.<name>."""
    name = name.lower()
    if name in _user_schemes:
        return _user_schemes[name]
    if name in SCHEMES:
        return importlib.import_module(f"devices.schemes.{name}")
    known = sorted(set(SCHEMES) | set(_user_schemes))
    raise ValueError(f"unknown device scheme {name + '://'!r}: expected one of "
                     f"{', '.join(s + '://' for s in known)}")


def make(url: str, alias: str | None = None, store: ChannelStore | None = None) -> Device:
    """Build a device for `url` without starting it."""
    parsed = URL.parse(url)
    mod = scheme_module(parsed.scheme)
    opts = parsed.options(mod.OPTIONS, mod.FORM)
    dev = mod.make(parsed, opts, alias, store)
    given = {k for k, _ in parsed.query}
    if "stale" in given or dev.stale_after is not None:
        dev.stale_after = opts["stale"]  # sources that may be silent (MIDI desks, takes) default to never
    dev.retry_max = opts["retry_max"]
    if opts["max_channels"] < 1:
        raise ValueError(f"bad value max_channels={opts['max_channels']} in {url!r}: at least 1")
    dev.max_channels = opts["max_channels"]
    return dev


def open(url: str, alias: str | None = None, store: ChannelStore | None = None) -> Device:  # noqa: A001
    """Build and start the device for `url`; its thread connects (and reconnects) on its own."""
    return make(url, alias, store).open()


def channels(url: str) -> list[str]:
    """Channel names a device at `url` produces (without alias), as far as known without opening it."""
    parsed = URL.parse(url)
    mod = scheme_module(parsed.scheme)
    opts = parsed.options(mod.OPTIONS, mod.FORM)
    fn = getattr(mod, "channels", None)
    return list(fn(parsed, opts)) if fn else []

