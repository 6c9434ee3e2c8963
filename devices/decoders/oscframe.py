"""OSC 1.0 structure check: walk a datagram's bundles and messages before python-osc parses them.

python-osc trusts the sizes in a datagram: a bundle element of size -4 sends
its bundle parser into an endless loop (and a warning on the root logger per
turn). `split` checks everything a size or a string end could get wrong and
hands back only the messages, each as its own bytes, so python-osc never sees a
bundle at all:

- the datagram and every element are multiples of 4 bytes;
- an element size is positive, a multiple of 4 and inside its bundle;
- bundles nest at most `MAX_DEPTH` deep and start with ``#bundle\\0`` + a timetag;
- a message is an address (``/...``), then optionally a type tag string
  (``,...``), each NUL-terminated and padded with NULs to 4 bytes; every
  argument the tags announce lies inside the message, which ends exactly there;
- brackets (arrays) balance; a tag outside OSC 1.0 + its common extensions
  (``i f s b h t d S c r m T F N I [ ]``) makes the message unreadable (its
  data size is unknown), so the datagram is rejected.

Tags python-osc does not know (in every version we support) but whose size is
defined are rewritten in the message's copy: ``I`` (impulse) and ``N`` (nil,
unknown to python-osc 1.8.0) carry no data and are left out of the tag string;
``S`` (symbol) becomes ``s``, ``c`` (char) ``m`` (4 opaque bytes). So it neither
logs nor misreads them; none of them carries a number, and none becomes one.
A datagram fails as a whole (a bundle is one batch: half of it is not applied).
"""

from __future__ import annotations

MAX_DEPTH = 8
"""Bundles nested deeper than this are rejected (no sender needs more; recursion stays bounded)."""

BUNDLE = b"#bundle\x00"
_FIXED = {ord(c): n for c, n in (("i", 4), ("f", 4), ("c", 4), ("r", 4), ("m", 4),
                                  ("h", 8), ("t", 8), ("d", 8))}
_EMPTY = frozenset(b"TFNI")
_STRING = frozenset(b"sS")
_REWRITE = bytes.maketrans(b"Sc", b"sm")
_OMIT = b"IN"


class OscFormatError(ValueError):
    """A datagram that is not well-formed OSC 1.0; the message says where and why."""


def _string_end(d: bytes, i: int, end: int, what: str) -> int:
    """Index after the NUL-padded string starting at `i` (checks terminator and padding)."""
    nul = d.find(b"\x00", i, end)
    if nul < 0:
        raise OscFormatError(f"{what} at byte {i} has no NUL terminator inside its element")
    after = nul + 4 - (nul - i) % 4  # the string, its NUL, padding to a multiple of 4
    if after > end:
        raise OscFormatError(f"{what} at byte {i} runs past its element (ends {after}, element {end})")
    if d.count(0, nul, after) != after - nul:
        raise OscFormatError(f"{what} at byte {i}: padding bytes are not NUL")
    return after


def _message(d: bytes, start: int, end: int, out: list) -> None:
    if d[start:start + 1] != b"/":
        raise OscFormatError(f"element at byte {start} is neither a message ('/...') nor a bundle")
    i = _string_end(d, start, end, "address")
    if i == end:
        out.append(d[start:end])  # OSC 1.0 allows a message without a type tag string
        return
    if d[i] != 0x2C:  # ','
        raise OscFormatError(f"type tag string at byte {i} does not start with ','")
    tags_at = i
    i = tags_end = _string_end(d, tags_at, end, "type tag string")
    tags = d[tags_at + 1:d.find(b"\x00", tags_at)]
    depth = 0
    for t in tags:
        n = _FIXED.get(t)
        if n is not None:
            i += n
        elif t in _STRING:
            if i >= end:
                raise OscFormatError(f"string argument at byte {i} is missing")
            i = _string_end(d, i, end, "string argument")
        elif t == 0x62:  # 'b': int32 size, then the bytes, padded
            if i + 4 > end:
                raise OscFormatError(f"blob size at byte {i} is missing")
            size = int.from_bytes(d[i:i + 4], "big", signed=True)
            if size < 0:
                raise OscFormatError(f"blob at byte {i} has negative size {size}")
            i += 4 + size + (-size % 4)
        elif t == 0x5B:  # '['
            depth += 1
        elif t == 0x5D:  # ']'
            depth -= 1
            if depth < 0:
                raise OscFormatError(f"type tags {tags!r}: ']' without '['")
        elif t not in _EMPTY:
            raise OscFormatError(f"type tag {chr(t)!r} in {tags!r} is not OSC 1.0: its size is unknown")
        if i > end:
            raise OscFormatError(f"arguments {tags!r} need more bytes than the message has ({end - start})")
    if depth:
        raise OscFormatError(f"type tags {tags!r}: '[' without ']'")
    if i != end:
        raise OscFormatError(f"{end - i} bytes after the last argument of {tags!r}")
    if any(t in b"INSc" for t in tags):
        new = b"," + tags.translate(_REWRITE, _OMIT) + b"\x00"
        new += b"\x00" * (-len(new) % 4)
        out.append(d[start:tags_at] + new + d[tags_end:end])
    else:
        out.append(d[start:end])


def _bundle(d: bytes, start: int, end: int, depth: int, out: list) -> None:
    if depth > MAX_DEPTH:
        raise OscFormatError(f"bundles nested deeper than {MAX_DEPTH}")
    if end - start < 16:
        raise OscFormatError(f"bundle at byte {start} is shorter than its header (16 bytes)")
    i = start + 16
    while i < end:
        if end - i < 4:
            raise OscFormatError(f"bundle element size at byte {i} is cut off")
        size = int.from_bytes(d[i:i + 4], "big", signed=True)
        i += 4
        if size <= 0 or size % 4 or i + size > end:
            raise OscFormatError(f"bundle element size {size} at byte {i - 4}: expected a positive "
                                 f"multiple of 4 of at most {end - i}")
        if d.startswith(BUNDLE, i):
            _bundle(d, i, i + size, depth + 1, out)
        else:
            _message(d, i, i + size, out)
        i += size


def split(dgram: bytes) -> list[bytes]:
    """The messages of one datagram (bundles flattened, in order), each as its own bytes.

    Raises OscFormatError for a datagram that is not well-formed OSC.
    """
    d = bytes(dgram)
    if not d or len(d) % 4:
        raise OscFormatError(f"datagram of {len(d)} bytes: expected a non-zero multiple of 4")
    out: list[bytes] = []
    if d.startswith(BUNDLE):
        _bundle(d, 0, len(d), 1, out)
    else:
        _message(d, 0, len(d), out)
    return out
