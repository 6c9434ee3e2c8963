"""OpenGloves / LucidGloves alpha-encoded ASCII lines.

``A<thumb>B<index>C<middle>D<ring>E<pinky>F<joyX>G<joyY>P<trigger>`` then
present-only flags ``H``..``O``; splay ``(AB)<n>``..``(EB)<n>``; joints
``(AAA)<n>``..``(EAD)<n>``; keys in any order, line ends with ``\\n``. Values are
scaled by 1/`maximum` (1023 on Arduino, 4095 on ESP32) into 0..1.
"""

from __future__ import annotations

import re

from ..base import Sample
from .base import Decoder

FINGERS = {"A": "thumb", "B": "index", "C": "middle", "D": "ring", "E": "pinky"}
AXES = {**FINGERS, "F": "joy_x", "G": "joy_y", "P": "trigger"}
FLAGS = {"H": "joy_click", "I": "trig_btn", "J": "a", "K": "b", "L": "grab", "M": "pinch",
         "N": "menu", "O": "calibrate"}
_TOKEN = re.compile(rb"\(([A-E])(B|A[A-D])\)(\d{1,6})|([A-GP])(\d{1,6})|([H-O])")
_LINE = re.compile(rb"(?:\([A-E](?:B|A[A-D])\)\d{1,6}|[A-GP]\d{1,6}|[H-O])+")
MAX_LINE = 512


class OpenGloves(Decoder):
    name = "opengloves"

    def __init__(self, maximum: int = 1023) -> None:
        super().__init__()
        if maximum <= 0:
            raise ValueError(f"max={maximum}: expected a positive maximum (1023 or 4095)")
        self.maximum = float(maximum)

    def channels(self) -> list[str]:
        out = list(AXES.values()) + list(FLAGS.values())
        out += [f"{f}_splay" for f in FINGERS.values()]
        return out + [f"{f}_joint{j}" for f in FINGERS.values() for j in range(4)]

    def _line(self, line: bytes, t_ns: int) -> list[Sample] | None:
        if not _LINE.fullmatch(line):
            return None
        m = self.maximum
        out, flags = [], set()
        for g in _TOKEN.finditer(line):
            finger, sub, num, key, val, flag = g.groups()
            if flag:
                flags.add(flag.decode())
                continue
            if key:
                name, raw = AXES[key.decode()], int(val)
            else:
                base = FINGERS[finger.decode()]
                sub = sub.decode()
                name = f"{base}_splay" if sub == "B" else f"{base}_joint{ord(sub[1]) - 65}"
                raw = int(num)
            out.append(Sample(name, min(raw / m, 1.0), t_ns))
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
