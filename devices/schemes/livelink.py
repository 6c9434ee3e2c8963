"""``livelink://HOST:PORT?subject=NAME``: the Live Link Face app (iPhone) as a face tracker.

In the app: Settings > Live Link > Add Target, this machine's address and
the port (the app's default is 11111). Binds 127.0.0.1 unless the URL names
another address: to hear a phone on the network, name this machine's Wi-Fi
address or ``0.0.0.0`` (``livelink://0.0.0.0:11111``). Channels and units:
`devices.decoders.livelink`.

While the app sees no face it sends frames without values: the device marks
its channels lost at once (the show eases the face to rest) and live again at
the next frame with values. A phone that just stops sending reads stale after
``stale`` seconds (default 0.5: the app streams at 60 Hz, so half a second of
silence is no Wi-Fi hiccup). ``subject=NAME`` keeps one phone's frames where
several stream to the same port.

``fps`` and ``file`` are written by ``mimesys take import`` into the URL of a
take's face device, saying where the take came from; receiving ignores them.
"""

from __future__ import annotations

from ..base import ChannelStore
from ..decoders.livelink import CHANNELS, LiveLink
from ..registry import URL, Option
from ._udp import UdpDevice
from .osc import host_port

FORM = "livelink://HOST:PORT[?subject=NAME&stale=S&rcvbuf=BYTES]"
PORT = 11111
OPTIONS = {
    "subject": Option(str, "", "keep only this phone's frames (its subject name in the app)"),
    "stale": Option(float, 0.5, "seconds without a frame before the face reads stale"),
    "rcvbuf": Option(int, 1 << 17, "UDP receive buffer in bytes (128 KiB: seconds of 60 Hz frames, and under "
                                   "the kernel's default cap, so no warning)"),
    "fps": Option(float, 0.0, "the take's frame rate (written by take import; ignored when receiving)"),
    "file": Option(str, "", "the CSV a take was imported from (written by take import; ignored when receiving)"),
}


class LiveLinkDevice(UdpDevice):
    """A UDP receiver whose channels go lost while the app reports no face."""

    scheme = "livelink"

    def __init__(self, url: str, host: str, port: int, decoder: LiveLink, rcvbuf: int,
                 alias: str | None = None, store: ChannelStore | None = None) -> None:
        super().__init__(url, host, port, decoder, rcvbuf, alias, store)
        self._noface = False

    def _read(self) -> list:
        out = super()._read()
        face = self.decoder.face
        if face is False and not self._noface:
            self._noface = True
            self.store.set_lost(self.alias, True)
        elif face and self._noface:  # before the batch is emitted: the new values arrive live
            self._noface = False
            self.store.set_lost(self.alias, False)
        return out

    def _disconnect(self) -> None:
        self._noface = False
        super()._disconnect()


def make(url: URL, opts: dict, alias, store) -> LiveLinkDevice:
    host, port = host_port(url, PORT, FORM)
    return LiveLinkDevice(url.text, host, port, LiveLink(subject=opts["subject"]), opts["rcvbuf"], alias, store)


def channels(url: URL, opts: dict) -> list[str]:
    return list(CHANNELS)
