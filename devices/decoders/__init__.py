"""Pure protocol decoders: ``feed(bytes, t_ns) -> list[Sample]``, no I/O.

`SERIAL` maps a ``serial://...?protocol=NAME`` to its decoder class.
"""

from __future__ import annotations

from .base import Decoder
from .cyberglove import CyberGlove
from .fivedt import FiveDT16, FiveDTClassic, FiveDTUSB
from .midi import Midi
from .opengloves import OpenGloves
from .spacemouse import SpaceMouse
from .trackers import Fastrak, Flock

SERIAL = {
    "5dt": FiveDTClassic,
    "5dt16": FiveDT16,
    "cyberglove": CyberGlove,
    "opengloves": OpenGloves,
    "fastrak": Fastrak,
    "flock": Flock,
}

__all__ = ["Decoder", "CyberGlove", "FiveDT16", "FiveDTClassic", "FiveDTUSB", "Midi", "OpenGloves",
           "SpaceMouse", "Fastrak", "Flock", "SERIAL"]
