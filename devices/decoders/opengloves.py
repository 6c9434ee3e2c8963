"""OpenGloves / LucidGloves alpha-encoded ASCII lines.

``A<thumb>B<index>C<middle>D<ring>E<pinky>F<joyX>G<joyY>P<trigger>`` then
present-only flags ``H``..``O``; splay ``(AB)<n>``..``(EB)<n>``; joints
``(AAA)<n>``..``(EAD)<n>``; keys in any order, line ends with ``\\n``. Values are
scaled by 1/`maximum` (1023 on Arduino, 4095 on ESP32) into 0..1.

A key this decoder does not know (newer firmware adds some: ``Z``, ``(ZA)12``),
or an axis key without its number, is skipped and counted in `skipped_keys`,
as Monado's driver does; the rest of the line still counts. A line with a byte
that is no part of any key (or with no known key at all) is an error.
"""

from __future__ import annotations

import re

from ..base import Sample
from .base import Decoder

FINGERS = {"A": "thumb", "B": "index", "C": "middle", "D": "ring", "E": "pinky"}
AXES = {**FINGERS, "F": "joy_x", "G": "joy_y", "P": "trigger"}
FLAGS = {"H": "joy_click", "I": "trig_btn", "J": "a", "K": "b", "L": "grab", "M": "pinch",
         "N": "menu", "O": "calibrate"}
_KEY = re.compile(rb"\(([A-Za-z]{1,4})\)(\d{0,6})|([A-Za-z])(\d{0,6})")
_JOINT = re.compile(r"([A-E])(B|A[A-D])")
MAX_LINE = 512


class OpenGloves(Decoder):
    name = "opengloves"

    def __init__(self, maximum: int = 1023) -> None:
        super().__init__()
        if maximum <= 0:
            raise ValueError(f"max={maximum}: expected a positive maximum (1023 or 4095)")
        self.maximum = float(maximum)
        self.skipped_keys = 0

    def channels(self) -> list[str]:
        out = list(AXES.values()) + list(FLAGS.values())
        out += [f"{f}_splay" for f in FINGERS.values()]
        return out + [f"{f}_joint{j}" for f in FINGERS.values() for j in range(4)]

    def _line(self, line: bytes, t_ns: int) -> list[Sample] | None:
        m = self.maximum
        out, flags, skipped, at = [], set(), 0, 0
        while at < len(line):
            g = _KEY.match(line, at)
            if g is None:
                return None  # a byte that belongs to no key: the line is garbled
            at = g.end()
            group, gnum, key, num = (x.decode() if x is not None else None for x in g.groups())
            if key is not None and key in FLAGS:
                flags.add(key)  # present means pressed (a number after it carries nothing)
                continue
            if key is not None and key in AXES and num:
                out.append(Sample(AXES[key], min(int(num) / m, 1.0), t_ns))
                continue
            j = _JOINT.fullmatch(group) if group is not None else None
            if j is not None and gnum:
                base, sub = FINGERS[j.group(1)], j.group(2)
                name = f"{base}_splay" if sub == "B" else f"{base}_joint{ord(sub[1]) - 65}"
                out.append(Sample(name, min(int(gnum) / m, 1.0), t_ns))
                continue
            skipped += 1  # unknown key, or a known one without its number
        if not out and not flags:
            return None
        self.skipped_keys += skipped
        out += [Sample(name, 1.0 if k in flags else 0.0, t_ns) for k, name in FLAGS.items()]
        return out

    def _decode(self, t_ns: int) -> list[Sample]:
        buf, out = self.buf, []
        while True:
            end = buf.find(b"\n")
            if end < 0:
                if len(buf) > MAX_LINE:
                    self._skip(len(buf))
                break
            line = bytes(buf[:end]).strip(b"\r")
            del buf[:end + 1]
            if not line:
                continue
            got = self._line(line, t_ns)
            if got is None:
                self.errors += 1
                self.dropped += len(line) + 1
                continue
            self.frames += 1
            out += got
        return out


def encode(values: dict[str, int], flags: tuple[str, ...] = (), splay: dict[str, int] | None = None) -> bytes:
    """One line from raw values keyed by letter (``{"A": 512, ...}``) and flag letters."""
    parts = [f"{k}{v}" for k, v in values.items()] + list(flags)
    parts += [f"({k}B){v}" for k, v in (splay or {}).items()]
    return ("".join(parts) + "\n").encode()
