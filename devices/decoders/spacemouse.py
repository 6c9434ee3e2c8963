"""3Dconnexion SpaceMouse HID reports (one report per `feed`).

Classic (SpaceNavigator, SpaceExplorer, SpaceMouse Pro): report 1 = tx ty tz,
report 2 = rx ry rz (3 x int16 LE after the id, 7 bytes), report 3 = button
bitmask. Wireless / receiver models: one report 1 with all six int16 (13 bytes);
report 0x17 battery. Axes are scaled by 1/`scale` (full deflection ~350) and
clipped to -1..1.
"""

from __future__ import annotations

import struct

from ..base import Sample
from .base import Decoder

KNOWN = {
    (0x046D, 0xC626): "SpaceNavigator", (0x046D, 0xC627): "SpaceExplorer",
    (0x046D, 0xC62B): "SpaceMouse Pro", (0x256F, 0xC62E): "SpaceMouse Wireless (cabled)",
    (0x256F, 0xC62F): "SpaceMouse Wireless", (0x256F, 0xC631): "SpaceMouse Pro Wireless (cabled)",
    (0x256F, 0xC632): "SpaceMouse Pro Wireless", (0x256F, 0xC635): "SpaceMouse Compact",
    (0x256F, 0xC652): "3Dconnexion Universal Receiver",
}
AXES = ("tx", "ty", "tz", "rx", "ry", "rz")


class SpaceMouse(Decoder):
    name = "spacemouse"

    def __init__(self, scale: float = 350.0, buttons: int = 2) -> None:
        super().__init__()
        if scale <= 0:
            raise ValueError(f"scale={scale}: expected a positive full-deflection count")
        self.scale = float(scale)
        self.buttons = buttons
        self.ignored = 0

    def channels(self) -> list[str]:
        return list(AXES) + [f"b{k}" for k in range(self.buttons)] + ["battery"]

    def _axes(self, names: tuple, raw: tuple, t_ns: int) -> list[Sample]:
        s = self.scale
        return [Sample(n, max(-1.0, min(1.0, v / s)), t_ns) for n, v in zip(names, raw)]

    def feed(self, data: bytes, t_ns: int = 0) -> list[Sample]:
        r = bytes(data)
        if not r:
            return []
        rid = r[0]
        if rid == 1 and len(r) >= 13:
            self.frames += 1
            return self._axes(AXES, struct.unpack_from("<6h", r, 1), t_ns)
        if rid in (1, 2) and len(r) >= 7:
            self.frames += 1
            return self._axes(AXES[:3] if rid == 1 else AXES[3:], struct.unpack_from("<3h", r, 1), t_ns)
        if rid == 3 and len(r) >= 2:
            self.frames += 1
            mask = int.from_bytes(r[1:5], "little")
            n = max(self.buttons, 1)
            return [Sample(f"b{k}", float(mask >> k & 1), t_ns) for k in range(n)]
        if rid == 0x17 and len(r) >= 2:
            self.frames += 1
            return [Sample("battery", r[1] / 100.0, t_ns)]
        if rid in (1, 2, 3, 0x17):
            self.errors += 1  # a known report, too short
        else:
            self.ignored += 1
        return []


def encode_axes(report_id: int, values: list[int]) -> bytes:
    return bytes([report_id]) + struct.pack(f"<{len(values)}h", *values)


def encode_buttons(mask: int, nbytes: int = 2) -> bytes:
    return bytes([3]) + mask.to_bytes(nbytes, "little")
