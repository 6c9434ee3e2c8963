"""Bounds every reader applies to what a file can make it do.

A small file must not cost a large amount of memory, time or stack: the parsers here
refuse nesting deeper than `MAX_NESTING` (json and tomllib recurse once per level and
raise RecursionError near Python's stack limit; a structure that parses just below that
limit still breaks every recursive walk after it: copies, comparisons, json.dumps), and
time spans longer than `MAX_SPAN_S` where a reader would make one item per frame of it.
Each error is the caller's exception class; `what` names the thing read, with its file:
``"take.mcap: the /mimesys/show message"`` gives "take.mcap: the /mimesys/show message is
nested more than 100 levels deep".
"""

from __future__ import annotations

import json
import sys

from .errors import MimesysError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["MAX_NESTING", "MAX_SPAN_S", "check_nesting", "load_json", "load_toml", "check_span"]

MAX_NESTING = 100
"""Deepest nesting of arrays and objects in any JSON or TOML we read (ours go 8 deep)."""
MAX_SPAN_S = 24 * 3600.0
"""Longest take or timeline a render samples frame by frame (seconds)."""


def check_nesting(value: object, what: str, error: type[Exception] = MimesysError,
                  limit: int = MAX_NESTING) -> None:
    """Raise ``error("WHAT is nested ...")`` when `value` (parsed JSON/TOML) nests deeper than `limit`.

    Walks with an explicit stack: the check itself cannot run out of stack."""
    stack = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        if depth > limit:
            raise error(f"{what} is nested more than {limit} levels deep")
        stack.extend((c, depth + 1) for c in children if isinstance(c, (dict, list)))


def _too_deep(what: str, error: type[Exception], limit: int, kind: str) -> Exception:
    return error(f"{what} is nested too deeply to parse as {kind} (more than {limit} levels)")


def load_json(data: str | bytes, what: str, error: type[Exception] = MimesysError,
              limit: int = MAX_NESTING) -> object:
    """``json.loads`` whose every failure is `error` naming `what`: bad syntax, bad UTF-8, and
    nesting deeper than `limit` (including the depth at which json itself recurses too far)."""
    try:
        value = json.loads(data)
    except RecursionError:
        raise _too_deep(what, error, limit, "JSON") from None
    except UnicodeDecodeError as exc:
        raise error(f"{what} is not valid JSON (not UTF-8: {exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise error(f"{what} is not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})") from None
    check_nesting(value, what, error, limit)
    return value


def load_toml(text: str, what: str, error: type[Exception] = MimesysError, limit: int = MAX_NESTING) -> dict:
    """``tomllib.loads`` whose every failure is `error` naming `what` (as load_json)."""
    try:
        value = tomllib.loads(text)
    except RecursionError:
        raise _too_deep(what, error, limit, "TOML") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} is not valid TOML: {exc}") from None
    check_nesting(value, what, error, limit)
    return value


def check_span(seconds: float, what: str, error: type[Exception] = MimesysError) -> None:
    """Raise when a render would sample `seconds` (not finite, or beyond MAX_SPAN_S) frame by frame:
    ``error("WHAT spans 146 years, more than 24 h ...")``."""
    if not seconds <= MAX_SPAN_S:  # NaN fails too
        raise error(f"{what} spans {_duration(seconds)}, more than {MAX_SPAN_S / 3600:g} h "
                    "(a render makes a frame for every 1/fps of it)")


def _duration(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return f"{seconds} s"
    if seconds >= 365.25 * 86400:
        return f"{seconds / (365.25 * 86400):.3g} years"
    if seconds >= 86400:
        return f"{seconds / 86400:.3g} days"
    return f"{seconds / 3600:.3g} h"
