"""A take file that stays readable up to its last good chunk, whatever the disk does.

The mcap `Writer` writes into a `Sink` (memory), never into the file. The
recorder commits the sink at chunk boundaries: `TakeFile.commit` first
reserves the disk space for the new bytes plus `RESERVE` bytes more
(``posix_fallocate``), then writes them at the end of the last good data.
So a write error (a full disk, an I/O error) never leaves a torn chunk that
later writes would follow: the file's last good offset is known, the space
just past it was allocated by the previous commit, and `end_at_last_good`
writes the take's end there (a metadata record naming the failure, Data End,
Footer, magic: a complete MCAP without a summary section, which mcap's
readers scan linearly) and cuts the file after it.

While a take is being written the file ends in up to `RESERVE` zero bytes
(the reserve); a recorder killed mid-take leaves them, and the reader
(`devices.take`) recovers everything before them as an unfinished take.
"""

from __future__ import annotations

import errno
import os

RESERVE = 512
"""Bytes kept allocated past the data: room for the take's end after a failed write."""

MAGIC = b"\x89MCAP0\r\n"


def take_end(note: dict | None = None) -> bytes:
    """The records that end a take without a summary: [Metadata(note)], DataEnd, Footer, magic."""
    from mcap.data_stream import RecordBuilder
    from mcap.records import DataEnd, Footer, Metadata

    b = RecordBuilder()
    if note:
        Metadata(name="mimesys.take.end", metadata={k: str(v)[:160] for k, v in note.items()}).write(b)
    DataEnd(data_section_crc=0).write(b)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(b)
    return b.end() + MAGIC


class Sink:
    """The mcap Writer's output stream: bytes held in memory until `take` (its offsets are the file's)."""

    def __init__(self) -> None:
        self.pos = 0
        self.buf = bytearray()

    def write(self, data) -> int:
        self.buf += data
        return len(data)

    def tell(self) -> int:
        return self.pos + len(self.buf)

    def flush(self) -> None:
        pass

    def __len__(self) -> int:
        return len(self.buf)

    def take(self) -> bytes:
        data = bytes(self.buf)
        self.buf.clear()
        self.pos += len(data)
        return data


class TakeFile:
    """One take file: `sink` for the mcap Writer, `commit` to disk, `good` the last good offset."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_CLOEXEC", 0), 0o666)
        self.sink = Sink()
        self.good = 0
        self._reserve = hasattr(os, "posix_fallocate")

    def commit(self, final: bool = False) -> int:
        """Write what the sink holds after the last good data; returns the bytes written.

        Raises OSError (nothing after `good` is then part of the take). `final`: the file's last
        bytes (summary, footer): no reserve after them, the file ends there.
        """
        data = self.sink.take()
        if not data:
            return 0
        end = self.good + len(data)
        if self._reserve:
            try:
                os.posix_fallocate(self.fd, self.good, len(data) + (0 if final else RESERVE))
            except OSError as exc:
                if exc.errno not in (errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
                    raise
                self._reserve = False  # a file system without it: the write itself tells us
        view = memoryview(data)
        at = self.good
        while view:
            n = os.pwrite(self.fd, view, at)
            if n <= 0:
                raise OSError(errno.EIO, "short write")
            view, at = view[n:], at + n
        self.good = end
        if final:
            os.ftruncate(self.fd, end)
        return len(data)

    def sync(self) -> None:
        os.fsync(self.fd)

    def end_at_last_good(self, note: dict | None = None) -> bool:
        """After a failed commit: end the take right after its last good record (into the space the
        reserve kept), cut what a failed write left after it, sync. True when the take is a complete
        MCAP file again; False when even that failed (it is then cut at the last good record, which
        the reader recovers as an unfinished take)."""
        if self.good == 0:  # not even the header: nothing worth keeping
            self._cut(0)
            return False
        for tail in (take_end(note), take_end()):
            try:
                view, at = memoryview(tail), self.good
                while view:
                    n = os.pwrite(self.fd, view, at)
                    if n <= 0:
                        raise OSError(errno.EIO, "short write")
                    view, at = view[n:], at + n
                os.ftruncate(self.fd, self.good + len(tail))
                self.sync()
                return True
            except OSError:
                continue
        self._cut(self.good)
        return False

    def _cut(self, size: int) -> None:
        try:
            os.ftruncate(self.fd, size)
        except OSError:
            pass

    def close(self) -> None:
        if self.fd >= 0:
            fd, self.fd = self.fd, -1
            try:
                os.close(fd)
            except OSError:
                pass
