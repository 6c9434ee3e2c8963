"""OSC and VMC decoders: one UDP datagram per `feed`, checked by `oscframe`, parsed by python-osc.

Generic OSC: the address without its leading slash, ``/`` -> ``.``
(``/glove/index`` -> ``glove.index``); the first numeric argument is the value,
further ones go to ``.1``, ``.2``... (or one vector with ``vectors=True``).
Bundles (nested too) are decoded as one batch; the outer bundle's timetag is
the samples' device time (s since the Unix epoch), none for "immediately".

VMC (OSC over UDP): ``/VMC/Ext/Blend/Val s f`` values are held until
``/VMC/Ext/Blend/Apply`` and then released as one batch (at most `MAX_PENDING`
names; more are counted in `overflow`); ``/VMC/Ext/T f`` (the sender's seconds
since its start) is the channel ``time``, not a device clock; ``/VMC/Ext/Bone/Pos``
and ``/VMC/Ext/Root/Pos`` give ``Bone.px py pz qx qy qz qw`` (``root.*`` for the
root); unknown addresses and extra arguments are ignored. ARKit blend shape
names are accepted in both spellings (``eyeBlink_L``) and stored camelCase.
Parse errors are counted, never raised; nothing ever sleeps on a timetag.
NaN and infinite arguments are left out and counted in `nonfinite` (a value
of several arguments - a vector, a pose - is left out whole).
The structure (sizes, padding, nesting, type tags) is checked before python-osc
sees a byte (see `oscframe`): a malformed datagram is dropped whole and counted
in `errors`, with the reason in `last_error`.
"""

from __future__ import annotations

import math

from ..base import Sample
from ..errors import require
from .base import Decoder
from .oscframe import OscFormatError, split

ARKIT52 = (
    "eyeBlinkLeft eyeLookDownLeft eyeLookInLeft eyeLookOutLeft eyeLookUpLeft eyeSquintLeft "
    "eyeWideLeft eyeBlinkRight eyeLookDownRight eyeLookInRight eyeLookOutRight eyeLookUpRight "
    "eyeSquintRight eyeWideRight jawForward jawLeft jawRight jawOpen mouthClose mouthFunnel "
    "mouthPucker mouthLeft mouthRight mouthSmileLeft mouthSmileRight mouthFrownLeft "
    "mouthFrownRight mouthDimpleLeft mouthDimpleRight mouthStretchLeft mouthStretchRight "
    "mouthRollLower mouthRollUpper mouthShrugLower mouthShrugUpper mouthPressLeft "
    "mouthPressRight mouthLowerDownLeft mouthLowerDownRight mouthUpperUpLeft mouthUpperUpRight "
    "browDownLeft browDownRight browInnerUp browOuterUpLeft browOuterUpRight cheekPuff "
    "cheekSquintLeft cheekSquintRight noseSneerLeft noseSneerRight tongueOut").split()


def _spellings() -> dict:
    table = {}
    for name in ARKIT52:
        forms = [name]
        if name.endswith("Left"):
            forms.append(name[:-4] + "_L")
        elif name.endswith("Right"):
            forms.append(name[:-5] + "_R")
        for f in forms:
            table[f] = name
            table[f[0].upper() + f[1:]] = name  # "perfect sync" senders capitalise
    return table


ARKIT_NAMES = _spellings()
POSE = ("px", "py", "pz", "qx", "qy", "qz", "qw")
ROOT_EXTRA = ("sx", "sy", "sz", "ox", "oy", "oz")
_NTP_EPOCH = 2208988800
MAX_PENDING = 4096
"""Distinct Blend/Val names held until Apply; more are dropped and counted in `Vmc.overflow`."""
_IMMEDIATE = b"\x00\x00\x00\x00\x00\x00\x00\x01"


def arkit_name(name: str) -> str:
    """The ARKit camelCase name for either spelling; other names unchanged."""
    return ARKIT_NAMES.get(name, name)


def bundle_time(dgram: bytes) -> float | None:
    """The outer bundle's timetag as Unix seconds, None for a message or "immediately"."""
    if not dgram.startswith(b"#bundle\x00") or len(dgram) < 16:
        return None
    tag = dgram[8:16]
    if tag == _IMMEDIATE:
        return None
    return int.from_bytes(tag[:4], "big") - _NTP_EPOCH + int.from_bytes(tag[4:], "big") / 2**32


def _numeric(v) -> bool:
    return isinstance(v, (int, float))  # bool (OSC T/F) is an int: 1.0 / 0.0


class Osc(Decoder):
    """Generic OSC datagrams -> samples. vectors: several numeric args as one tuple value."""

    name = "osc"

    def __init__(self, vectors: bool = False) -> None:
        super().__init__()
        self._message_cls = require("pythonosc.osc_message", "python-osc", "osc", "OSC input").OscMessage
        self.vectors = vectors
        self.ignored = 0
        self.last_error: str | None = None

    def messages(self, dgram: bytes):
        """python-osc messages of one datagram, or None (counted) when it is not well-formed OSC."""
        try:
            return [self._message_cls(m) for m in split(dgram)]
        except OscFormatError as exc:
            reason = str(exc)
        except Exception as exc:  # python-osc's ParseError on what the structure check let through
            reason = f"{type(exc).__name__}: {exc}"
        self.errors += 1
        self.dropped += len(dgram)
        self.last_error = reason
        return None

    def feed(self, data: bytes, t_ns: int = 0) -> list[Sample]:
        msgs = self.messages(bytes(data))
        if msgs is None:
            return []
        self.frames += 1
        dt = bundle_time(data)
        out = []
        for m in msgs:
            self._message(m.address, m.params, t_ns, dt, out)
        return out

    def _message(self, address: str, params: list, t: int, dt, out: list) -> None:
        nums = [float(p) for p in params if _numeric(p)]
        if not nums:
            self.ignored += 1
            return
        ch = address.lstrip("/").replace("/", ".")
        bad = sum(not math.isfinite(v) for v in nums)
        self.nonfinite += bad
        if self.vectors and len(nums) > 1:
            if not bad:
                out.append(Sample(ch, tuple(nums), t, dt))
            return
        for k, v in enumerate(nums):  # a NaN argument leaves a gap: the others keep their names
            if not bad or math.isfinite(v):
                out.append(Sample(f"{ch}.{k}" if k else ch, v, t, dt))

    def _finite(self, vals: list) -> bool:
        """True when all of `vals` are finite; else counts the bad ones (the caller drops the group)."""
        bad = sum(not math.isfinite(v) for v in vals)
        self.nonfinite += bad
        return not bad


class Vmc(Osc):
    """VMC datagrams -> samples; Blend/Val values are released atomically on Blend/Apply."""

    name = "vmc"

    def __init__(self) -> None:
        super().__init__()
        self.pending: dict[str, float] = {}
        self.overflow = 0

    def _message(self, address: str, p: list, t: int, dt, out: list) -> None:
        try:
            if address == "/VMC/Ext/Blend/Val":
                v = float(p[1])
                if not self._finite([v]):
                    return
                name = arkit_name(str(p[0]))
                if len(self.pending) < MAX_PENDING or name in self.pending:
                    self.pending[name] = v
                else:
                    self.overflow += 1  # a sender inventing names without end: counted, not held
            elif address == "/VMC/Ext/Blend/Apply":
                out += [Sample(k, v, t, dt) for k, v in self.pending.items()]
                self.pending.clear()
            elif address in ("/VMC/Ext/Bone/Pos", "/VMC/Ext/Root/Pos"):
                root = address == "/VMC/Ext/Root/Pos"
                prefix = "root" if root else str(p[0])
                vals = [float(v) for v in p[1:8]]
                if len(vals) < 7:
                    raise ValueError("pose needs 7 floats")
                if self._finite(vals):
                    out += [Sample(f"{prefix}.{c}", v, t, dt) for c, v in zip(POSE, vals)]
                if root and len(p) >= 14:
                    extra = [float(v) for v in p[8:14]]
                    if self._finite(extra):
                        out += [Sample(f"root.{c}", v, t, dt) for c, v in zip(ROOT_EXTRA, extra)]
            elif address == "/VMC/Ext/OK":
                names = ("loaded", "calibration_state", "calibration_mode")
                vals = [float(v) for v in p[:3]]
                if self._finite(vals):
                    out += [Sample(n, v, t, dt) for n, v in zip(names, vals)]
            elif address == "/VMC/Ext/T":
                v = float(p[0])  # the sender's seconds since it started: a value, not a clock
                if self._finite([v]):
                    out.append(Sample("time", v, t, dt))
            else:
                self.ignored += 1
        except (IndexError, TypeError, ValueError):
            self.errors += 1  # wrong argument types or counts for a known address
