"""``vmc://HOST:PORT?rcvbuf=BYTES``: VMC protocol receiver (default port 39539)."""

from __future__ import annotations

from ..decoders.osc import ARKIT52, POSE, Vmc
from ..registry import URL, Option
from ._udp import UdpDevice
from .osc import host_port

FORM = "vmc://HOST:PORT[?rcvbuf=BYTES]"
OPTIONS = {"rcvbuf": Option(int, 16 << 20, "UDP receive buffer in bytes (16 MiB holds a 20,000-message burst)")}


def make(url: URL, opts: dict, alias, store) -> UdpDevice:
    host, port = host_port(url, 39539, FORM)
    return UdpDevice(url.text, host, port, Vmc(), opts["rcvbuf"], alias, store)


def channels(url: URL, opts: dict) -> list[str]:
    return list(ARKIT52) + [f"BONE.{c}" for c in POSE] + [f"root.{c}" for c in POSE]
