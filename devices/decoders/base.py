"""The decoder contract: pure ``feed(bytes, t_ns) -> list[Sample]``, no I/O.

A stream decoder keeps unconsumed bytes between calls, resynchronises after
garbage and counts what it drops: `dropped` (bytes skipped while looking for a
frame), `errors` (frames rejected as malformed), `frames` (frames decoded),
`nonfinite` (NaN or infinite values left out of a decoded frame).
`feed` never raises on any input.
"""

from __future__ import annotations

from ..base import Sample

MAX_BUFFER = 1 << 16
"""Bytes kept while waiting for the rest of a frame; more is garbage."""


class Decoder:
    """Base of all decoders. Subclasses implement `_decode(t_ns) -> list[Sample]` over `self.buf`."""

    name = "?"

    def __init__(self) -> None:
        self.buf = bytearray()
        self.dropped = 0
        self.errors = 0
        self.frames = 0
        self.nonfinite = 0

    def feed(self, data: bytes, t_ns: int = 0) -> list[Sample]:
        """Decode `data` (any chunking); samples are stamped with host time `t_ns`."""
        self.buf += data
        out = self._decode(t_ns)
        if len(self.buf) > MAX_BUFFER:
            self.dropped += len(self.buf)
            self.buf.clear()
        return out

    def _decode(self, t_ns: int) -> list[Sample]:
        raise NotImplementedError

    def _skip(self, n: int) -> None:
        """Drop `n` bytes of garbage from the buffer front."""
        if n > 0:
            self.dropped += n
            del self.buf[:n]

    def _seek(self, at: int) -> bool:
        """Drop the garbage before a sync found at index `at` (−1: none, drop all); True if found."""
        if at < 0:
            self._skip(len(self.buf))
            return False
        self._skip(at)
        return True

    def channels(self) -> list[str]:
        return []

    @property
    def stats(self) -> dict:
        return {"frames": self.frames, "errors": self.errors, "dropped": self.dropped,
                "nonfinite": self.nonfinite}


def sum8(data: bytes) -> int:
    """The low byte of the sum of `data`."""
    return sum(data) & 0xFF
