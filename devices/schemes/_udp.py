"""The UDP adapter shared by ``osc://`` and ``vmc://``.

Binds HOST:PORT (127.0.0.1 unless the URL names another address; port 0 picks
a free one, see `address`; an address that cannot be bound when the device
starts - in use, not this host's - fails it for good, a rebind after a loss is
retried), asks for a receive buffer of `rcvbuf` bytes
(SO_RCVBUFFORCE where permitted, else SO_RCVBUF: the kernel caps that at
net.core.rmem_max), and reads datagrams on the device thread. Each datagram is
decoded as a unit (a bundle is applied atomically); datagrams that are already
waiting are drained and applied in one store update.

Each datagram's samples carry its receive stamp: the kernel's time of arrival
at the socket (SO_TIMESTAMPNS, on Linux) moved onto this host's monotonic
clock, else the time `recv` returned. The kernel's stamp does not wait for
this thread to be scheduled or to get the interpreter's lock, so the show's
latency figures start when the datagram arrived, however busy the process is.

The default buffer is 16 MiB: on Linux loopback one small datagram costs about
400 bytes of buffer, so 4 MiB (the least that keeps a burst loss-free while the
receiver keeps up) holds ~10,000 messages and 16 MiB ~40,000, which keeps a
20,000-message burst whole even while the receiver thread is not scheduled.
"""

from __future__ import annotations

import socket
import struct
import sys
import time

from ..base import ChannelStore, Device, log
from ..decoders.base import Decoder
from ..errors import DeviceError, DeviceFailed

DRAIN = 256  # datagrams read per store update at most
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35 if sys.platform.startswith("linux") else None)
"""Linux's receive-timestamp option (also the ancillary message's type); Python does not name it."""
_ANCILLARY = 64
_TIMESPEC = struct.Struct("qq")  # struct timespec of a 64-bit Linux (the ancillary data of SO_TIMESTAMPNS)
_STAMP_WINDOW_NS = 10_000_000_000  # a kernel stamp further back than this (or ahead) is not believed


def _stamp(real: int | None, now: int, offset: int) -> int:
    """A datagram's receive stamp on the monotonic clock: the kernel's (`real`, CLOCK_REALTIME ns) moved by
    `offset`, or `now` (read just after it was received) where there is none or it is not believable."""
    if real is None:
        return now
    t = real - offset
    return t if now - _STAMP_WINDOW_NS < t <= now else now


class UdpDevice(Device):
    def __init__(self, url: str, host: str, port: int, decoder: Decoder, rcvbuf: int,
                 alias: str | None = None, store: ChannelStore | None = None) -> None:
        super().__init__(url, alias, store)
        self.host, self.port = host, port
        self.decoder = decoder
        self.rcvbuf = rcvbuf
        self.rcvbuf_effective = 0
        self.sock: socket.socket | None = None
        self._bound = None
        self._warned = False
        self.kernel_stamps = False
        """True while datagrams are stamped by the kernel as they arrive (see the module docstring)."""

    @property
    def address(self) -> tuple[str, int] | None:
        """The bound (host, port) once live; once opened, waits (up to 5 s) for the first connect's outcome:
        None when it could not bind (see `failure`) or before `open`."""
        if self._bound is None and self._thread is not None:
            self._outcome.wait(5.0)  # set just after the bind, or at the failure
        return self._bound

    def _connect(self) -> None:
        sock = socket.socket(socket.AF_INET6 if ":" in self.host else socket.AF_INET, socket.SOCK_DGRAM)
        try:
            try:
                sock.setsockopt(socket.SOL_SOCKET, getattr(socket, "SO_RCVBUFFORCE", 33), self.rcvbuf)
            except OSError:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self.rcvbuf)
            # Linux reports twice the granted size (bookkeeping overhead included)
            self.rcvbuf_effective = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) // 2
            if self.rcvbuf_effective < self.rcvbuf and not self._warned:
                self._warned = True
                log.warning("udp %s:%s: receive buffer is %d bytes, not %d: bursts may be lost "
                            "(sysctl -w net.core.rmem_max=%d)", self.host, self.port,
                            self.rcvbuf_effective, self.rcvbuf, self.rcvbuf)
            if self._bound is not None and self.port == 0:
                sock.bind(self._bound)  # rebind the port we had, so senders keep reaching us
            else:
                sock.bind((self.host, self.port))
            sock.settimeout(0.1)
            self.kernel_stamps = False
            if SO_TIMESTAMPNS is not None:
                try:
                    sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
                    self.kernel_stamps = True
                except OSError:
                    pass
        except OSError as exc:
            sock.close()
            why = f"cannot listen on udp {self.host}:{self.port}: {exc.strerror or exc}"
            if not self._connected_once:
                raise DeviceFailed(why) from exc  # another program holds it, or a typo: say so
            raise DeviceError(why) from exc
        self._bound = sock.getsockname()[:2]
        self.sock = sock

    def _recv(self, sock) -> tuple[bytes, int | None]:
        """One datagram and the kernel's receive stamp (CLOCK_REALTIME ns), None where there is none."""
        if not self.kernel_stamps:
            return sock.recv(65536), None
        data, ancillary, _, _ = sock.recvmsg(65536, _ANCILLARY)
        for level, kind, raw in ancillary:
            if kind == SO_TIMESTAMPNS and level == socket.SOL_SOCKET and len(raw) >= _TIMESPEC.size:
                sec, nsec = _TIMESPEC.unpack_from(raw)
                return data, sec * 1_000_000_000 + nsec
        return data, None

    def _read(self) -> list:
        sock, dec, c = self.sock, self.decoder, self.counters
        try:
            data, real = self._recv(sock)
        except (socket.timeout, BlockingIOError):
            return []
        now = time.monotonic_ns()
        offset = time.time_ns() - now  # CLOCK_REALTIME - CLOCK_MONOTONIC, once per read
        out = dec.feed(data, _stamp(real, now, offset))
        nbytes = len(data)
        sock.setblocking(False)
        try:
            for _ in range(DRAIN):
                try:
                    data, real = self._recv(sock)
                except BlockingIOError:
                    break
                nbytes += len(data)
                out += dec.feed(data, _stamp(real, time.monotonic_ns(), offset))
        finally:
            sock.settimeout(0.1)
        c.bytes += nbytes
        c.parse_errors = dec.errors
        return out

    def _disconnect(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    def _interrupt(self) -> None:
        pass  # the 0.1 s receive timeout ends a blocked read

    def channels(self) -> list[str]:
        return self.decoder.channels()
