"""CyberGlove I/II/III record decoder.

Record: ``G`` (polled) or ``S`` (streaming), N sensor bytes each 1..254 (0 never
occurs), an optional status byte (bit1 wrist button, bit2 light), terminator
0x00. N = 18, or 22 with DIP sensors. Values are (b - 1) / 253 in 0..1.
The named aliases follow the usual Immersion sensor map (unconfirmed).
"""

from __future__ import annotations

from ..base import Sample
from .base import Decoder

MAP18 = ("thumb_roll", "thumb_mcp", "thumb_ip", "thumb_abduction", "index_mcp", "index_pip",
         "middle_mcp", "middle_pip", "middle_index_abduction", "ring_mcp", "ring_pip",
         "ring_middle_abduction", "little_mcp", "little_pip", "little_ring_abduction",
         "palm_arch", "wrist_pitch", "wrist_yaw")
MAP22 = ("thumb_roll", "thumb_mcp", "thumb_ip", "thumb_abduction", "index_mcp", "index_pip",
         "index_dip", "middle_mcp", "middle_pip", "middle_dip", "middle_index_abduction",
         "ring_mcp", "ring_pip", "ring_dip", "ring_middle_abduction", "little_mcp", "little_pip",
         "little_dip", "little_ring_abduction", "palm_arch", "wrist_pitch", "wrist_yaw")


class CyberGlove(Decoder):
    """CyberGlove records. sensors: 18, 22, or 0 (accept both). names: also emit named aliases."""

    name = "cyberglove"

    def __init__(self, sensors: int = 0, names: bool = True) -> None:
        super().__init__()
        if sensors not in (0, 18, 22):
            raise ValueError(f"sensors={sensors}: expected 18 or 22")
        self.counts = (18, 22) if sensors == 0 else (sensors,)
        self.names = names
        self.wrist_button = False
        self.light = False

    def channels(self) -> list[str]:
        n = max(self.counts)
        out = [f"s{k}" for k in range(n)]
        if self.names:
            out += list(MAP22 if n == 22 else MAP18)
        return out + ["wrist_button", "light"]

    def _parse(self, rec: bytes, t_ns: int) -> list[Sample] | None:
        if not rec or rec[0] not in (0x47, 0x53):  # 'G', 'S'
            return None
        payload = rec[1:]
        for n in self.counts:
            if len(payload) in (n, n + 1):
                break
        else:
            return None
        vals = [(b - 1) / 253.0 for b in payload[:n]]
        out = [Sample(f"s{k}", v, t_ns) for k, v in enumerate(vals)]
        if self.names:
            names = MAP22 if n == 22 else MAP18
            out += [Sample(names[k], v, t_ns) for k, v in enumerate(vals)]
        if len(payload) == n + 1:
            status = payload[n]
            out.append(Sample("wrist_button", float(bool(status & 2)), t_ns))
            out.append(Sample("light", float(bool(status & 4)), t_ns))
        return out

    def _decode(self, t_ns: int) -> list[Sample]:
        buf, out = self.buf, []
        longest = max(self.counts) + 2
        while True:
            end = buf.find(0)
            if end < 0:
                if len(buf) > longest:  # no terminator where one must be: keep only a possible record
                    self._skip(len(buf) - longest)
                break
            seg = bytes(buf[:end])
            del buf[:end + 1]
            if not seg:
                self.dropped += 1  # a bare terminator (a zero status byte) carries nothing
                continue
            got = self._parse(seg, t_ns)
            if got is None:
                # garbage before a record: try the record-sized tails of the segment
                for n in sorted(self.counts, reverse=True):
                    for size in (n + 2, n + 1):
                        if len(seg) > size and (got := self._parse(seg[-size:], t_ns)) is not None:
                            self.dropped += len(seg) - size
                            break
                    if got is not None:
                        break
            if got is None:
                self.errors += 1
                self.dropped += len(seg) + 1
                continue
            self.frames += 1
            out += got
        return out


def encode(values: list[int], status: int | None = None, streaming: bool = True) -> bytes:
    """One record from raw sensor bytes (each 1..254)."""
    body = bytes([0x53 if streaming else 0x47, *values])
    return body + (bytes([status]) if status is not None else b"") + b"\x00"
