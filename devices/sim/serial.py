"""Serial devices simulated on a pty pair, byte-exact, answering their handshakes.

`PtyDevice(protocol, link)` opens a pty and points the symlink `link` at its
slave (like /dev/serial/by-id/...), so ``serial://LINK?protocol=...`` survives
`unplug()` (pty closed, link removed) and `plug()` (a new pty, the link moved).
The simulator streams only once the host sent the protocol's start command,
as the real device does; `sent` counts the frames written, `commands` logs the
bytes the host sent.
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty

from ..decoders import cyberglove, fivedt, opengloves, trackers
from .performer import Performer

STREAM_UNASKED = ("5dt16", "opengloves")


def frame(protocol: str, values: dict, k: int) -> bytes:
    """The bytes of frame `k` for `protocol` from performer values (glove or tracker)."""
    if protocol == "5dt":
        f = [min(255, int(values[c] * 255)) for c in fivedt.CLASSIC_CHANNELS[:5]]
        return fivedt.encode_classic(f, int(values["pitch"] * 255 / 180), int(values["roll"] * 255 / 180))
    if protocol == "5dt16":
        base = [values[c] for c in fivedt.CLASSIC_CHANNELS[:5]]
        return fivedt.encode_16([int(base[i % 5] * 4095) for i in range(16)])
    if protocol == "cyberglove":
        base = [values[c] for c in fivedt.CLASSIC_CHANNELS[:5]]
        return cyberglove.encode([1 + int(base[i % 5] * 253) for i in range(18)], status=4 | 2 * (k // 100 % 2))
    if protocol == "opengloves":
        keys = dict(zip("ABCDE", (int(values[c] * 1023) for c in fivedt.CLASSIC_CHANNELS[:5])))
        return opengloves.encode(keys, flags=("L",) if values["thumb"] > 0.7 else ())
    if protocol == "fastrak":
        pos = tuple(values[f"s1.{c}"] / trackers.INCH for c in "xyz")
        quat = tuple(values[f"s1.q{c}"] for c in "wxyz")
        return trackers.encode_fastrak(1, pos, quat)
    if protocol == "flock":
        pos = [int(values[f"s1.{c}"] / trackers._POS) for c in "xyz"]
        return trackers.encode_flock_words(pos + [0, 0, 0])
    raise ValueError(f"no pty simulator for protocol {protocol!r}")


class PtyDevice:
    """A wire-level serial device on a pty. rate: frames per second."""

    def __init__(self, protocol: str, link: str, rate: float = 100.0, seed: int = 0) -> None:
        self.protocol = protocol
        self.link = link
        self.rate = rate
        kind = "tracker" if protocol in ("fastrak", "flock") else "glove"
        self.performer = Performer(kind, seed)
        frame(protocol, self.performer.values(0.0), 0)  # an unknown protocol fails here
        self.sent = 0
        self.commands = bytearray()
        self.master = self.slave = -1
        self.streaming = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> "PtyDevice":
        self.plug()
        self._thread = threading.Thread(target=self._run, name=f"pty-{self.protocol}", daemon=True)
        self._thread.start()
        return self

    def plug(self) -> None:
        """Attach: a fresh pty, the link pointing at its slave, streaming off until asked."""
        with self._lock:
            master, slave = os.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            tmp = self.link + ".tmp"
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(os.ttyname(slave), tmp)
            os.replace(tmp, self.link)
            self.master, self.slave = master, slave
            self.streaming = self.protocol in STREAM_UNASKED

    def unplug(self) -> None:
        """Detach: close both ends (the host's reads fail) and remove the link."""
        with self._lock:
            for fd in (self.master, self.slave):
                if fd >= 0:
                    os.close(fd)
            self.master = self.slave = -1
            self.streaming = False
            if os.path.lexists(self.link):
                os.unlink(self.link)

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(2)
        self.unplug()

    def __enter__(self) -> "PtyDevice":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _answer(self, data: bytes) -> None:
        self.commands += data
        p = self.protocol
        for b in data:
            c = bytes([b])
            if p == "5dt":
                if c == b"A":
                    self._write(b"U")
                elif c == b"D":
                    self.streaming = True
                elif c == b"C":
                    self._write(frame(p, self.performer.values(self.sent / self.rate), self.sent))
            elif p == "cyberglove":
                self.streaming = c == b"S" or (self.streaming and b != 0x03)
            elif p == "fastrak":
                self.streaming = c == b"C" or (self.streaming and c != b"c")
            elif p == "flock":
                self.streaming = c == b"@" or (self.streaming and c != b"?")

    def _write(self, data: bytes) -> bool:
        try:
            os.write(self.master, data)
            return True
        except (BlockingIOError, OSError):
            return False  # nobody reads: the bytes are lost on the line, as on a real port

    def _run(self) -> None:
        period = 1.0 / self.rate
        next_t = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                master = self.master
            if master < 0:
                self._stop.wait(0.01)
                continue
            timeout = max(0.0, next_t - time.monotonic())
            try:
                ready, _, _ = select.select([master], [], [], timeout)
                with self._lock:
                    if self.master != master:
                        continue
                    if ready:
                        self._answer(os.read(master, 1024))
                    now = time.monotonic()
                    if now >= next_t:
                        next_t = max(next_t + period, now - period)
                        if self.streaming:
                            k = self.sent
                            if self._write(frame(self.protocol, self.performer.values(k * period), k)):
                                self.sent += 1
            except OSError:
                self._stop.wait(0.01)  # unplugged between select and read
