"""Live Link Face (iPhone) UDP frames -> samples: the frame Unreal's Apple ARKit Live Link source reads.

One datagram is one frame, big-endian (Unreal's ``BLEND_SHAPE_PACKET_VER`` 6)::

    u8    version (6)
    i32   n, then n bytes UTF-8: the device id (a UUID)
    i32   m, then m bytes UTF-8: the subject name (the phone's name in the app)
    i32   frame number, f32 sub-frame, i32 rate numerator, i32 rate denominator
    u8    value count (61)
    f32 x count: `WIRE_NAMES` in order

`WIRE_NAMES` is Unreal's ``EARFaceBlendShape`` order: the 52 ARKit shapes in
Apple's enum order (EyeBlinkLeft ... TongueOut; JawLeft before JawRight,
MouthLeft before MouthRight), then HeadYaw HeadPitch HeadRoll, LeftEyeYaw
LeftEyePitch LeftEyeRoll, RightEyeYaw RightEyePitch RightEyeRoll.

Channels (`CHANNELS`): the blend shapes under their ARKit camelCase names, as
the VMC decoder stores them (``jawOpen``, ``mouthSmileLeft``), so one mapping
serves both; then ``headYaw headPitch headRoll leftEyeYaw leftEyePitch
leftEyeRoll rightEyeYaw rightEyePitch rightEyeRoll``. Blend shapes are 0..1.
The nine angles are passed on exactly as sent. The app sends them in
radians: in captured streams a full ``eyeLookOut`` reads about 0.58 (33
degrees, the iris' travel) and the head spans about +-0.5. Unreal's own
in-engine ARKit source instead writes degrees / 180; a sender that does that
gives values 3.14 times smaller. A mapping's ``range`` calibrates either.
Mappings read them as named components, the way trackers' angles are read:
``face.head.yaw`` is ``headYaw``, ``face.leftEye.pitch`` is ``leftEyePitch``
(`runtime.show.program`; the Frog's ``mapping-arkit.toml``).

Device time (s): ``(frame + sub_frame) * denominator / numerator`` (see
`frame_seconds`). With the app's default timecode (the phone's clock) that is
seconds since midnight. A CSV take of the same frames gets the same device
times (`devices.livelinkcsv`).

What is counted, never raised: a malformed datagram (wrong version, a length
that runs past the end, trailing bytes, more than 61 values, a rate that is
not positive, a non-finite sub-frame, strings that are not UTF-8, a frame with
values longer than Unreal's 774 bytes) is dropped whole and counted in
`errors` (reason in `last_error`). A NaN or infinite value is left out and
counted in `nonfinite`; the frame's other values stay. A frame with no values
(a header-only datagram, or a count of 0) is the app saying it sees no face: it
counts in `noface` and gives no samples, and `face` reads False until the
next frame with values (the ``livelink://`` device then marks itself lost).
Unreal drops these datagrams as too short; here they carry that news.
Frames of another subject than `subject` (when set) are counted in `ignored`.
"""

from __future__ import annotations

import math
import struct

from ..base import Sample
from .base import Decoder
from .osc import ARKIT_NAMES, arkit_name

VERSION = 6
MAX_VALUES = 61
MAX_PACKET = 774
"""Unreal's bound for a frame with values (1 + 16 + 1 + 61 x 4 + two 256-byte strings)."""
MAX_STRING = 256

WIRE_NAMES = (
    "EyeBlinkLeft", "EyeLookDownLeft", "EyeLookInLeft", "EyeLookOutLeft", "EyeLookUpLeft", "EyeSquintLeft",
    "EyeWideLeft", "EyeBlinkRight", "EyeLookDownRight", "EyeLookInRight", "EyeLookOutRight", "EyeLookUpRight",
    "EyeSquintRight", "EyeWideRight", "JawForward", "JawLeft", "JawRight", "JawOpen", "MouthClose", "MouthFunnel",
    "MouthPucker", "MouthLeft", "MouthRight", "MouthSmileLeft", "MouthSmileRight", "MouthFrownLeft",
    "MouthFrownRight", "MouthDimpleLeft", "MouthDimpleRight", "MouthStretchLeft", "MouthStretchRight",
    "MouthRollLower", "MouthRollUpper", "MouthShrugLower", "MouthShrugUpper", "MouthPressLeft", "MouthPressRight",
    "MouthLowerDownLeft", "MouthLowerDownRight", "MouthUpperUpLeft", "MouthUpperUpRight", "BrowDownLeft",
    "BrowDownRight", "BrowInnerUp", "BrowOuterUpLeft", "BrowOuterUpRight", "CheekPuff", "CheekSquintLeft",
    "CheekSquintRight", "NoseSneerLeft", "NoseSneerRight", "TongueOut",
    "HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll",
    "RightEyeYaw", "RightEyePitch", "RightEyeRoll",
)
"""The 61 values of a frame, in wire order, spelt as Unreal's enum and the CSV header spell them."""


def channel_name(wire: str) -> str:
    """``EyeBlinkLeft`` -> ``eyeBlinkLeft`` (ARKit camelCase), ``HeadYaw`` -> ``headYaw``."""
    return arkit_name(wire) if wire in ARKIT_NAMES else wire[0].lower() + wire[1:]


CHANNELS = tuple(channel_name(n) for n in WIRE_NAMES)
ANGLES = CHANNELS[52:]

_HEAD = struct.Struct(">B")
_LEN = struct.Struct(">i")
_TIME = struct.Struct(">ifii")


class LiveLinkFormatError(ValueError):
    """A datagram that is not a Live Link Face frame; the message says why."""


def frame_seconds(frame: int, sub_frame: float, numerator: int, denominator: int) -> float:
    """Seconds of a frame time at ``numerator / denominator`` frames per second.

    The CSV import computes its times with this same expression, so a frame
    sent over UDP and the same frame's CSV row give bit-identical device times.
    """
    return (frame + sub_frame) * denominator / numerator


class Packet:
    """One decoded frame. values: () for a frame without a face."""

    __slots__ = ("version", "device_id", "subject", "frame", "sub_frame", "numerator", "denominator", "values")

    def __init__(self, version, device_id, subject, frame, sub_frame, numerator, denominator, values):
        self.version, self.device_id, self.subject = version, device_id, subject
        self.frame, self.sub_frame = frame, sub_frame
        self.numerator, self.denominator = numerator, denominator
        self.values = values

    @property
    def seconds(self) -> float:
        return frame_seconds(self.frame, self.sub_frame, self.numerator, self.denominator)


def _string(data: bytes, at: int, what: str) -> tuple[str, int]:
    if at + 4 > len(data):
        raise LiveLinkFormatError(f"{len(data)} bytes end before the {what} length at byte {at}")
    (n,) = _LEN.unpack_from(data, at)
    at += 4
    if not 0 <= n <= MAX_STRING:
        raise LiveLinkFormatError(f"{what} length {n} (expected 0..{MAX_STRING})")
    if at + n > len(data):
        raise LiveLinkFormatError(f"{what} of {n} bytes runs past the end ({len(data)} bytes)")
    try:
        return data[at:at + n].decode("utf-8"), at + n
    except UnicodeDecodeError as exc:
        raise LiveLinkFormatError(f"{what} is not UTF-8 ({exc.reason} at byte {at + exc.start})") from None


def parse_packet(data: bytes) -> Packet:
    """Decode one datagram. Raises `LiveLinkFormatError` (with the reason) for anything malformed."""
    if not data:
        raise LiveLinkFormatError("empty datagram")
    (version,) = _HEAD.unpack_from(data, 0)
    if version != VERSION:
        raise LiveLinkFormatError(f"version {version} (expected {VERSION})")
    device_id, at = _string(data, 1, "device id")
    subject, at = _string(data, at, "subject name")
    if at + _TIME.size > len(data):
        raise LiveLinkFormatError(f"{len(data)} bytes end inside the frame time at byte {at}")
    frame, sub, num, den = _TIME.unpack_from(data, at)
    at += _TIME.size
    if num <= 0 or den <= 0:
        raise LiveLinkFormatError(f"frame rate {num}/{den} (expected positive numerator and denominator)")
    if not math.isfinite(sub):
        raise LiveLinkFormatError(f"sub-frame {sub} (expected a finite number)")
    values: tuple = ()
    if at < len(data):  # a header-only datagram ends here: no face
        count = data[at]
        at += 1
        if count > MAX_VALUES:
            raise LiveLinkFormatError(f"value count {count} (expected at most {MAX_VALUES})")
        if len(data) - at != 4 * count:
            raise LiveLinkFormatError(f"{len(data) - at} bytes after a value count of {count} "
                                      f"(expected {4 * count})")
        if count and len(data) > MAX_PACKET:
            raise LiveLinkFormatError(f"{len(data)} bytes (Unreal accepts at most {MAX_PACKET})")
        values = struct.unpack_from(f">{count}f", data, at)
    return Packet(version, device_id, subject, frame, sub, num, den, values)


class LiveLink(Decoder):
    """Live Link Face datagrams -> samples (one datagram per `feed`).

    subject : keep only frames of this subject name ("" = every phone).
    """

    name = "livelink"

    def __init__(self, subject: str = "") -> None:
        super().__init__()
        self.subject = subject
        self.noface = 0
        self.ignored = 0
        self.face: bool | None = None
        """After the last frame: True (values), False (no face), None (no frame yet)."""
        self.last_error: str | None = None
        self.last: Packet | None = None

    def feed(self, data: bytes, t_ns: int = 0) -> list[Sample]:
        try:
            p = parse_packet(bytes(data))
        except LiveLinkFormatError as exc:
            self.errors += 1
            self.dropped += len(data)
            self.last_error = str(exc)
            return []
        if self.subject and p.subject != self.subject:
            self.ignored += 1
            return []
        self.frames += 1
        self.last = p
        if not p.values:
            self.noface += 1
            self.face = False
            return []
        self.face = True
        dt = p.seconds
        out = []
        for name, v in zip(CHANNELS, p.values):
            if math.isfinite(v):
                out.append(Sample(name, v, t_ns, dt))
            else:
                self.nonfinite += 1
        return out

    def channels(self) -> list[str]:
        return list(CHANNELS)

    @property
    def stats(self) -> dict:
        return {**super().stats, "noface": self.noface, "ignored": self.ignored}
