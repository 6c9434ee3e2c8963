"""Network outputs for re-sending samples: ``osc://HOST:PORT`` and ``vmc://HOST:PORT``.

`OscSender` sends each batch as one OSC bundle (so a receiver applies it as a
unit): channel ``alias.a.b`` -> address ``/alias/a/b``, vector values as several
float arguments. `VmcSender` sends pose channels (``Bone.px .. Bone.qw``) as
``/VMC/Ext/Bone/Pos`` (``root.*`` as Root/Pos) and every other channel as
``/VMC/Ext/Blend/Val`` followed by ``/VMC/Ext/Blend/Apply``.
"""

from __future__ import annotations

import socket

from . import oscwire
from .decoders.osc import POSE
from .errors import DeviceError
from .registry import URL

MAX_DATAGRAM = 8192


class OscSender:
    def __init__(self, host: str, port: int) -> None:
        self.addr = (host, port)
        self.sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_DGRAM)
        self.sent = 0
        self.errors = 0

    def send_messages(self, elements: list[bytes]) -> None:
        """Send encoded messages as bundles of at most MAX_DATAGRAM bytes."""
        packets, cur, size = [], [], 16
        for e in elements:  # split bundles that would exceed a safe datagram size
            if cur and size + len(e) + 4 > MAX_DATAGRAM:
                packets.append(cur)
                cur, size = [], 16
            cur.append(e)
            size += len(e) + 4
        if cur:
            packets.append(cur)
        for p in packets:
            try:
                self.sock.sendto(oscwire.bundle(p), self.addr)
                self.sent += len(p)
            except OSError:
                self.errors += 1  # UDP is loss-tolerant by design: count and go on

    def messages(self, alias: str, samples: list) -> list[bytes]:
        out = []
        for s in samples:
            args = [float(v) for v in s.value] if isinstance(s.value, tuple) else [float(s.value)]
            out.append(oscwire.message("/" + f"{alias}.{s.channel}".replace(".", "/"), *args))
        return out

    def send(self, alias: str, samples: list) -> None:
        self.send_messages(self.messages(alias, samples))

    def close(self) -> None:
        self.sock.close()


class VmcSender(OscSender):
    def messages(self, alias: str, samples: list) -> list[bytes]:
        poses: dict[str, dict] = {}
        out, blends = [], 0
        for s in samples:
            bone, _, comp = s.channel.rpartition(".")
            if bone and comp in POSE:
                poses.setdefault(bone, {})[comp] = float(s.value)
            elif not isinstance(s.value, tuple):
                out.append(oscwire.message("/VMC/Ext/Blend/Val", s.channel, float(s.value)))
                blends += 1
        for bone, comps in poses.items():
            if len(comps) == 7:
                vals = [comps[c] for c in POSE]
                if bone == "root":
                    out.append(oscwire.message("/VMC/Ext/Root/Pos", "root", *vals))
                else:
                    out.append(oscwire.message("/VMC/Ext/Bone/Pos", bone, *vals))
        if blends:
            out.append(oscwire.message("/VMC/Ext/Blend/Apply"))
        return out


def open_output(url: str) -> OscSender:
    """An OSC or VMC sender for `url`."""
    parsed = URL.parse(url)
    if parsed.scheme not in ("osc", "vmc"):
        raise ValueError(f"unsupported output {url!r}: expected osc://HOST:PORT or vmc://HOST:PORT")
    if parsed.query:
        raise ValueError(f"unknown option {parsed.query[0][0]!r} in {url!r}: expected {parsed.scheme}://HOST:PORT")
    if parsed.port is None:
        raise ValueError(f"output {url!r} names no port: expected {parsed.scheme}://HOST:PORT")
    host = parsed.host or "127.0.0.1"
    try:
        return (VmcSender if parsed.scheme == "vmc" else OscSender)(host, parsed.port)
    except OSError as exc:
        raise DeviceError(f"cannot send to {url}: {exc}") from exc
