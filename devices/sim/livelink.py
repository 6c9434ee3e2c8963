"""A simulated Live Link Face phone: real UDP datagrams, byte for byte the app's frame layout.

- `encode_packet(values, frame, ...)`: one frame (layout: `devices.decoders.livelink`);
  ``values=None`` gives the header-only frame the app sends when it sees no face.
- `LiveLinkPhone("127.0.0.1:11111")`: streams a face `Performer` (52 ARKit shapes,
  plus head and eye angles in radians) at `rate` frames per second; or, with
  ``frames=[...]``, exactly those frames (a list of value lists, dicts or None for
  "no face"), then stops (`wait_done`).

The frame number counts at the phone's frame rate `fps` from `start_frame`
(default: 19:47:01:00 as a 60 fps timecode), one per frame sent.
"""

from __future__ import annotations

import math
import socket
import struct
import threading
from typing import Mapping, Sequence

from ..decoders.livelink import CHANNELS, VERSION
from .network import _Paced
from .performer import Performer

DEVICE_ID = "5C8B3F2A-6D1E-4B7C-9A0F-2E4D6C8A1B3F"
START_FRAME = ((19 * 60 + 47) * 60 + 1) * 60


def _string(text: str) -> bytes:
    raw = text.encode("utf-8")
    return struct.pack(">i", len(raw)) + raw


def encode_packet(values: Sequence[float] | Mapping[str, float] | None, frame: int, sub_frame: float = 0.0,
                  rate: tuple[int, int] = (60, 1), subject: str = "mimesys-sim", device_id: str = DEVICE_ID,
                  version: int = VERSION) -> bytes:
    """One Live Link Face frame. values: 61 floats in wire order, a dict by channel name (missing: 0),
    or None (no face: the header alone)."""
    head = struct.pack(">B", version) + _string(device_id) + _string(subject)
    head += struct.pack(">ifii", frame, sub_frame, rate[0], rate[1])
    if values is None:
        return head
    if isinstance(values, Mapping):
        values = [float(values.get(name, 0.0)) for name in CHANNELS]
    return head + struct.pack(f">B{len(values)}f", len(values), *values)


def performer_frame(performer: Performer, t: float) -> list[float]:
    """61 values at time t: the performer's 52 shapes, then head and eye angles (radians)."""
    shapes = performer.values(t)
    w = 2 * math.pi * t
    head = [0.35 * math.sin(0.31 * w), 0.2 * math.sin(0.23 * w + 1.0), 0.1 * math.sin(0.17 * w + 2.0)]
    eyes = [0.3 * math.sin(0.7 * w), 0.2 * math.sin(0.5 * w + 0.5), 0.0]
    return [shapes[name] for name in CHANNELS[:52]] + head + eyes + eyes


class LiveLinkPhone(_Paced):
    """Sends Live Link Face frames to ``HOST:PORT`` over UDP, one per 1/rate seconds.

    frames : exact frames to send, then stop (None entries: no face); default: a seeded face performer.
    fps : the frame rate written into each frame (numerator; denominator 1).
    step : frame numbers advance by this much per frame sent (2: rows every 2nd frame).
    """

    def __init__(self, target: str = "127.0.0.1:11111", rate: float = 60.0, seed: int = 0,
                 frames: list | None = None, fps: int = 60, step: int = 1, start_frame: int = START_FRAME,
                 subject: str = "mimesys-sim") -> None:
        super().__init__(rate)
        host, _, port = target.rpartition(":")
        self.address = (host or "127.0.0.1", int(port))
        self.performer = Performer("face", seed)
        self.frames = frames
        self.fps, self.step, self.start_frame, self.subject = fps, step, start_frame, subject
        self.sock = socket.socket(socket.AF_INET6 if ":" in self.address[0] else socket.AF_INET, socket.SOCK_DGRAM)
        self.done = threading.Event()
        self.send_errors = 0
        self.packets = 0
        """Datagrams sent (`sent` counts frame slots, the one that found the list done too)."""

    def _frame(self, k: int, t: float) -> None:
        if self.frames is not None:
            if k >= len(self.frames):
                self.done.set()
                self._stop.set()
                return
            values = self.frames[k]
        else:
            values = performer_frame(self.performer, t)
        data = encode_packet(values, self.start_frame + k * self.step, 0.0, (self.fps, 1), self.subject)
        try:
            self.sock.sendto(data, self.address)
            self.packets += 1
        except OSError:  # nobody listening yet (ICMP unreachable): a phone keeps sending
            self.send_errors += 1

    def wait_done(self, timeout: float | None = None) -> bool:
        """For a list of frames: wait until all were sent."""
        return self.done.wait(timeout)

    def _close(self) -> None:
        self.sock.close()
