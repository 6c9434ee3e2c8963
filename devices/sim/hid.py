"""A stand-in for the hidapi module (`hid`): `enumerate()` and `device()` replaying report bytes.

    fake = FakeHid()
    fake.add(0x046D, 0xC626, reports=[b"\\x01...", ...])
    devices.schemes.hid.backend = fake

Reports are handed out one per `read`, paced by `rate` (reports per second);
`unplug()` makes reads fail with IOError, as hidapi does when the device goes.
"""

from __future__ import annotations

import threading
import time
from collections import deque


class FakeDevice:
    def __init__(self, owner: "FakeHid", key: tuple) -> None:
        self.owner, self.key = owner, key
        self.nonblocking = False
        self.opened = False
        self.last = 0.0

    def open(self, vid: int, pid: int) -> None:
        self._open((vid, pid))

    def open_path(self, path: bytes) -> None:
        key = next((k for k, e in self.owner.entries.items() if e["path"] == path), None)
        self._open(key)

    def _open(self, key) -> None:
        entry = self.owner.entries.get(key)
        if entry is None or not entry["plugged"] or entry["denied"]:
            raise IOError("open failed")  # hidapi says no more, whether absent or not permitted
        self.key, self.opened = key, True

    def set_nonblocking(self, flag: int) -> int:
        self.nonblocking = bool(flag)
        return 0

    def read(self, max_length: int, timeout_ms: int = 0) -> list:
        entry = self.owner.entries.get(self.key)
        if not self.opened or entry is None or not entry["plugged"]:
            raise IOError("read error")
        deadline = time.monotonic() + timeout_ms / 1000.0
        while True:
            with self.owner.lock:
                q = entry["queue"]
                if q and time.monotonic() - self.last >= 1.0 / entry["rate"]:
                    self.last = time.monotonic()
                    return list(q.popleft()[:max_length])
            if time.monotonic() >= deadline:
                return []
            time.sleep(0.001)

    def close(self) -> None:
        self.opened = False


class FakeHid:
    """Module-like object with hidapi's `enumerate` and `device`."""

    def __init__(self) -> None:
        self.entries: dict = {}
        self.lock = threading.Lock()

    def add(self, vid: int, pid: int, reports: list[bytes], rate: float = 1000.0,
            product: str = "Simulated", denied: bool = False) -> None:
        """denied: listed by enumerate() but open fails, as without permission on /dev/hidraw*."""
        self.entries[(vid, pid)] = {"queue": deque(reports), "plugged": True, "rate": rate,
                                    "path": f"/dev/hidraw-sim-{vid:04x}-{pid:04x}".encode(),
                                    "product": product, "denied": denied}

    def feed(self, vid: int, pid: int, reports: list[bytes]) -> None:
        with self.lock:
            self.entries[(vid, pid)]["queue"].extend(reports)

    def unplug(self, vid: int, pid: int) -> None:
        self.entries[(vid, pid)]["plugged"] = False

    def plug(self, vid: int, pid: int) -> None:
        self.entries[(vid, pid)]["plugged"] = True

    def enumerate(self, vendor_id: int = 0, product_id: int = 0) -> list[dict]:
        return [{"vendor_id": v, "product_id": p, "path": e["path"], "product_string": e["product"],
                 "manufacturer_string": "mimesys sim", "serial_number": "", "usage_page": 1, "usage": 8}
                for (v, p), e in self.entries.items() if e["plugged"]
                and vendor_id in (0, v) and product_id in (0, p)]

    def device(self) -> FakeDevice:
        return FakeDevice(self, None)
