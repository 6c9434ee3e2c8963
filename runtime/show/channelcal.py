"""Channel calibration: a performer's span of a device channel, laid over the channel before any entry reads it.

A mapping's ``[calibration.ALIAS]`` table (and a profile's
``[profiles.NAME.calibration.ALIAS]``, laid over it by `apply_profile`)::

    [calibration.glove]
    thumb = [0.21, 0.68]      # this performer's thumb spans 0.21 .. 0.68
    [calibration.face]
    jawOpen = [0.05, 0.77]

maps the channel's span ``[lo, hi]`` linearly onto 0..1, the span a finger
or a blend shape has by design: every expression of the mapping that reads
the channel (explicit entries, ``[auto]`` ARKit entries, a ``max()`` of
several devices) reads ``(x - lo) / (hi - lo)`` instead of ``x``. Not clipped:
an entry's own ``range`` clips, and a value past the span stays monotonic.

Why per channel: an entry such as ``max(glove.thumb, face.jawOpen)`` has one
``range`` for two performers' inputs. Calibrating the glove by changing it
would re-map the face too; the glove's span belongs to the glove's channel,
and the entry's range stays what its author chose (where in the performer's
span the motion starts and ends). Channels are named as the mapping names
them, ARKit spellings folded to camelCase (``mouthSmile_L`` is
``mouthSmileLeft``).
"""

from __future__ import annotations

import math

from .expr import Bin, Call, Chan, Neg, Num

__all__ = ["canonical", "parse_table", "merged", "apply"]


def canonical(channel: str) -> str:
    """A channel name within its device as calibration keys it (ARKit spellings in camelCase)."""
    from devices.decoders.osc import ARKIT_NAMES

    head, _, last = channel.rpartition(".")
    last = ARKIT_NAMES.get(last, last)
    return f"{head}.{last}" if head else last


def _pair(v) -> tuple[float, float] | None:
    if (isinstance(v, list) and len(v) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
            and v[0] != v[1]):
        return float(v[0]), float(v[1])
    return None


def parse_table(table, problem, where: str = "calibration") -> dict[str, dict[str, tuple[float, float]]]:
    """``{alias: {channel: (lo, hi)}}`` of a ``[calibration]`` table; ``problem(alias, channel, message)``
    reports each bad part (channel None: the alias' table itself)."""
    out: dict[str, dict[str, tuple[float, float]]] = {}
    if not isinstance(table, dict):
        problem(None, None, f"{where} must be a table of devices: [{where}.ALIAS] channel = [lo, hi]")
        return out
    for alias, chans in table.items():
        if not isinstance(chans, dict):
            problem(alias, None, f"[{where}.{alias}] must be a table: channel = [lo, hi]")
            continue
        for ch, v in chans.items():
            pair = _pair(v)
            if pair is None:
                problem(alias, ch, f"[{where}.{alias}] {ch} = {v!r}: expected [lo, hi], two different finite "
                                   "numbers (the performer's span of the channel)")
                continue
            out.setdefault(alias, {})[canonical(ch)] = pair
    return out


def merged(base: dict, over: dict) -> dict:
    """`over`'s channel spans laid over `base`'s (per channel)."""
    out = {a: dict(c) for a, c in base.items()}
    for alias, chans in over.items():
        out.setdefault(alias, {}).update(chans)
    return out


def span_of(calibration: dict, name: str) -> tuple[float, float] | None:
    """The span of channel reference `name` ("glove.thumb") in `calibration`, or None."""
    alias, _, channel = name.partition(".")
    table = calibration.get(alias)
    return None if not table or not channel else table.get(canonical(channel))


def apply(node, calibration: dict):
    """`node` (an expression tree) with every calibrated channel read as ``(x - lo) / (hi - lo)``."""
    if not calibration:
        return node
    if isinstance(node, Chan):
        span = span_of(calibration, node.name)
        if span is None:
            return node
        lo, hi = span
        return Bin("/", Bin("-", node, Num(lo, node.pos), node.pos), Num(hi - lo, node.pos), node.pos)
    if isinstance(node, Neg):
        return Neg(apply(node.x, calibration), node.pos)
    if isinstance(node, Bin):
        return Bin(node.op, apply(node.a, calibration), apply(node.b, calibration), node.pos)
    if isinstance(node, Call):
        return Call(node.fn, tuple(apply(a, calibration) for a in node.args), node.pos)
    return node
