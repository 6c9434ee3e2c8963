"""Network outputs of a show: the character's weights, per frame, over UDP.

* ``vmc://HOST:PORT`` (a VMC Marionette, e.g. an engine or VSeeFace-style
  receiver on 39539/39540): one OSC bundle per frame holding ``/VMC/Ext/OK 1``,
  ``/VMC/Ext/T seconds``, a ``/VMC/Ext/Blend/Val name w`` for **every** motion,
  then ``/VMC/Ext/Blend/Apply``. Receivers apply the set atomically on Apply,
  and a receiver that joins mid-show has the whole face after one frame. A
  frame too large for one datagram (hundreds of motions) is split into several
  bundles with Apply in the last, so every Val still precedes its Apply.
* ``osc://HOST:PORT``: ``/mimesys/weight/NAME f`` for each motion whose weight
  changed since the last frame (all of them on the first frame and once a
  second, so a late receiver catches up), then ``/mimesys/frame i``, in one
  bundle per frame.

UDP is loss-tolerant by design: a send that fails (no route, buffer full) is
counted and the show goes on. Nothing here blocks the render loop.
"""

from __future__ import annotations

import socket
import struct

import numpy as np

from devices import oscwire
from devices.registry import URL

MAX_DATAGRAM = 8192  # below common path MTU reassembly limits, above one VMC frame of ~100 motions
SCHEMES = ("vmc", "osc")


class WeightSender:
    """Base of the weight outputs: a UDP socket, counters, bundling."""

    kind = "?"

    def __init__(self, url: str, host: str, port: int, names: list[str]):
        self.url = url
        self.addr = (host, port)
        self.names = list(names)
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.datagrams = 0
        self.errors = 0
        self.frames = 0

    def send_frame(self, index: int, t: float, weights: np.ndarray) -> None:
        raise NotImplementedError

    def _send(self, elements: list[bytes], last: list[bytes] = ()) -> None:
        """Send `elements` then `last` in bundles of at most MAX_DATAGRAM bytes; `last` stays in the final one."""
        bundles: list[list[bytes]] = []
        cur: list[bytes] = []
        size = 16
        tail = sum(len(e) + 4 for e in last)
        for e in elements:
            if cur and size + len(e) + 4 + tail > MAX_DATAGRAM:
                bundles.append(cur)
                cur, size = [], 16
            cur.append(e)
            size += len(e) + 4
        cur.extend(last)
        bundles.append(cur)
        for b in bundles:
            try:
                self.sock.sendto(oscwire.bundle(b), self.addr)
                self.datagrams += 1
            except OSError:
                self.errors += 1

    def close(self) -> None:
        self.sock.close()

    def stats(self) -> dict:
        return {"url": self.url, "frames": self.frames, "datagrams": self.datagrams, "send_errors": self.errors}


def _val_prefix(name: str) -> bytes:
    """The constant part of ``/VMC/Ext/Blend/Val ,sf name``: address, tags and the padded name."""
    return oscwire.message("/VMC/Ext/Blend/Val", name, 0.0)[:-4]


class VmcWeights(WeightSender):
    kind = "vmc"

    def __init__(self, url, host, port, names):
        super().__init__(url, host, port, names)
        self._prefixes = [_val_prefix(n) for n in self.names]  # built once: a frame only packs floats
        self._ok = oscwire.message("/VMC/Ext/OK", 1)
        self._apply = oscwire.message("/VMC/Ext/Blend/Apply")

    def send_frame(self, index: int, t: float, weights: np.ndarray) -> None:
        vals = [p + struct.pack(">f", float(w)) for p, w in zip(self._prefixes, weights)]
        self._send([self._ok, oscwire.message("/VMC/Ext/T", float(t)), *vals], [self._apply])
        self.frames += 1


class OscWeights(WeightSender):
    kind = "osc"
    refresh_s = 1.0  # resend every weight this often, for receivers that joined late

    def __init__(self, url, host, port, names):
        super().__init__(url, host, port, names)
        self._addresses = [oscwire.message(f"/mimesys/weight/{n}", 0.0)[:-4] for n in self.names]
        self._last: np.ndarray | None = None
        self._last_full = -1e9

    def send_frame(self, index: int, t: float, weights: np.ndarray) -> None:
        w32 = np.asarray(weights, np.float32)
        if self._last is None or t - self._last_full >= self.refresh_s or t < self._last_full:
            changed = range(len(w32))
            self._last_full = t
        else:
            changed = np.flatnonzero(w32 != self._last)
        msgs = [self._addresses[k] + struct.pack(">f", float(w32[k])) for k in changed]
        self._send(msgs, [oscwire.message("/mimesys/frame", int(index))])
        self._last = w32.copy()
        self.frames += 1


def is_weight_output(url: str) -> bool:
    return url.split("://", 1)[0].lower() in SCHEMES


def open_weight_output(url: str, names: list[str]) -> WeightSender:
    """A weight sender for ``vmc://HOST:PORT`` or ``osc://HOST:PORT``; ValueError names a bad URL."""
    parsed = URL.parse(url)
    if parsed.scheme not in SCHEMES:
        raise ValueError(f"unsupported weight output {url!r}: expected vmc://HOST:PORT or osc://HOST:PORT")
    if parsed.query:
        raise ValueError(f"unknown option {parsed.query[0][0]!r} in {url!r}: expected {parsed.scheme}://HOST:PORT")
    if parsed.port is None or not 0 < parsed.port < 65536:
        raise ValueError(f"output {url!r} names no port: expected {parsed.scheme}://HOST:PORT (e.g. "
                         f"{'vmc://127.0.0.1:39540' if parsed.scheme == 'vmc' else 'osc://127.0.0.1:9001'})")
    cls = VmcWeights if parsed.scheme == "vmc" else OscWeights
    return cls(url, parsed.host or "127.0.0.1", parsed.port, names)
