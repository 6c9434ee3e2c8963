"""``osc://HOST:PORT?rcvbuf=BYTES&vectors=0``: generic OSC over UDP (see decoders.osc)."""

from __future__ import annotations

from ..decoders.osc import Osc
from ..registry import URL, Option, flag
from ._udp import UdpDevice

FORM = "osc://HOST:PORT[?rcvbuf=BYTES&vectors=0|1]"
OPTIONS = {
    "rcvbuf": Option(int, 16 << 20, "UDP receive buffer in bytes (16 MiB holds a 20,000-message burst)"),
    "vectors": Option(flag, False, "several numeric arguments as one vector value"),
}


def host_port(url: URL, default_port: int, form: str) -> tuple[str, int]:
    if url.target and url.port is None:
        raise ValueError(f"bad address {url.target!r} in {url.text!r}: expected {form}")
    return url.host or "127.0.0.1", default_port if url.port is None else url.port


def make(url: URL, opts: dict, alias, store) -> UdpDevice:
    host, port = host_port(url, 9000, FORM)
    return UdpDevice(url.text, host, port, Osc(vectors=opts["vectors"]), opts["rcvbuf"], alias, store)


def channels(url: URL, opts: dict) -> list[str]:
    return ["ADDRESS (/a/b -> a.b; extra arguments a.b.1, a.b.2 ...)"]
