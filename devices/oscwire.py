"""A small OSC 1.0 encoder (pure): messages and bundles as bytes.

Used by the simulators, `mimesys replay --to` and the benchmark; the decoders
parse with python-osc, so the two halves are checked against each other.
Arguments: float -> ``f`` (float32 BE), bool -> ``T``/``F``, int -> ``i``, str -> ``s``.
"""

from __future__ import annotations

import struct
import time

_NTP_EPOCH = 2208988800
IMMEDIATE = b"\x00\x00\x00\x00\x00\x00\x00\x01"


def _pad(b: bytes) -> bytes:
    return b + b"\x00" * (4 - len(b) % 4)


def message(address: str, *args) -> bytes:
    """One OSC message datagram."""
    tags, data = [","], []
    for a in args:
        if isinstance(a, bool):
            tags.append("T" if a else "F")
        elif isinstance(a, int):
            tags.append("i")
            data.append(struct.pack(">i", a))
        elif isinstance(a, float):
            tags.append("f")
            data.append(struct.pack(">f", a))
        elif isinstance(a, str):
            tags.append("s")
            data.append(_pad(a.encode()))
        else:
            raise TypeError(f"OSC argument {a!r}: expected float, int, bool or str")
    return _pad(address.encode()) + _pad("".join(tags).encode()) + b"".join(data)


def timetag(unix_s: float | None) -> bytes:
    """NTP timetag for Unix time `unix_s` (None: immediately)."""
    if unix_s is None:
        return IMMEDIATE
    secs = int(unix_s)
    frac = int((unix_s - secs) * 2**32) & 0xFFFFFFFF
    return struct.pack(">II", secs + _NTP_EPOCH, frac)


def bundle(elements: list[bytes], unix_s: float | None = None) -> bytes:
    """A bundle of encoded messages or bundles."""
    body = b"".join(struct.pack(">i", len(e)) + e for e in elements)
    return b"#bundle\x00" + timetag(unix_s) + body


def now_tag() -> float:
    return time.time()
