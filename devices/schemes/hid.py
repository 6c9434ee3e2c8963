"""``hid://VID:PID?profile=spacemouse|5dt`` or ``hid://PATH?profile=...``: HID through hidapi.

Reads are non-blocking with a 50 ms timeout on the device thread; an IOError
(unplugged) marks the device lost and it is reopened with backoff. A device that
is not attached, or cannot be opened (permissions), when it starts fails it.
The profile is chosen from the known vendor/product table when not given.
Tests replace the hidapi module at the `backend` seam (devices.sim.hid).
"""

from __future__ import annotations

import time

from ..base import ChannelStore, Device
from ..decoders.fivedt import FiveDTUSB
from ..decoders.spacemouse import KNOWN, SpaceMouse
from ..errors import DeviceError, DeviceFailed, require
from ..registry import URL, Option

FORM = "hid://VID:PID[?profile=spacemouse|5dt&scale=350&buttons=2&sensors=14] (ids in hex)"
OPTIONS = {
    "profile": Option(str, "", "spacemouse or 5dt (default: from the vendor/product id)"),
    "scale": Option(float, 350.0, "spacemouse: counts at full deflection"),
    "buttons": Option(int, 2, "spacemouse: number of buttons"),
    "sensors": Option(int, 14, "5dt: 5 or 14"),
}
FIVEDT_VENDOR = 0x5D70
PROFILES = ("spacemouse", "5dt")
backend = None
"""The hidapi module (``hid``) or a stand-in with the same `enumerate`/`device` API."""


def hid_module():
    return backend if backend is not None else require("hid", "hidapi", "hid", "HID input")


def profile_for(vid: int, pid: int) -> str:
    if (vid, pid) in KNOWN:
        return "spacemouse"
    if vid == FIVEDT_VENDOR:
        return "5dt"
    return ""


class HidDevice(Device):
    scheme = "hid"

    def __init__(self, url: str, ids: tuple[int, int] | None, path: bytes | None, decoder,
                 alias: str | None = None, store: ChannelStore | None = None) -> None:
        super().__init__(url, alias, store)
        self.ids, self.path, self.decoder = ids, path, decoder
        self.dev = None

    def channels(self) -> list[str]:
        return self.decoder.channels()

    def _connect(self) -> None:
        hid = hid_module()
        dev = hid.device()
        try:
            if self.ids:
                dev.open(*self.ids)
            else:
                dev.open_path(self.path)
            dev.set_nonblocking(1)
        except (IOError, OSError, ValueError) as exc:
            what = f"{self.ids[0]:04x}:{self.ids[1]:04x}" if self.ids else self.path
            if self._connected_once:
                raise DeviceError(f"cannot open HID device {what}: {exc}") from exc
            attached = self.ids is None or any(True for _ in hid.enumerate(*self.ids))
            raise DeviceFailed(f"cannot open HID device {what}: {exc} "
                               + ("(permissions of /dev/hidraw*?)" if attached else "(not attached)")) from exc
        self.dev = dev

    def _read(self) -> list:
        report = self.dev.read(64, 50)
        if not report:
            return []
        out = []
        t = time.monotonic_ns()
        while report:  # drain what is queued, one report per decoder call
            self.counters.bytes += len(report)
            out += self.decoder.feed(bytes(report), t)
            report = self.dev.read(64)
        self.counters.parse_errors = self.decoder.errors
        return out

    def _disconnect(self) -> None:
        dev, self.dev = self.dev, None
        if dev is not None:
            dev.close()


def _decoder(profile: str, opts: dict, url: URL):
    if profile == "spacemouse":
        return SpaceMouse(scale=opts["scale"], buttons=opts["buttons"])
    if profile == "5dt":
        return FiveDTUSB(sensors=opts["sensors"])
    raise ValueError(f"{url.text!r}: unknown HID device, give profile=one of {', '.join(PROFILES)}: "
                     f"expected {FORM}")


def _parse(url: URL) -> tuple[tuple[int, int] | None, bytes | None]:
    target = url.target
    parts = target.split(":")
    if len(parts) == 2 and all(parts):
        try:
            return (int(parts[0], 16), int(parts[1], 16)), None
        except ValueError:
            pass
    if not target:
        raise ValueError(f"{url.text!r} names no device: expected {FORM}")
    return None, target.encode()


def make(url: URL, opts: dict, alias, store) -> HidDevice:
    ids, path = _parse(url)
    profile = opts["profile"] or (profile_for(*ids) if ids else "")
    return HidDevice(url.text, ids, path, _decoder(profile, opts, url), alias, store)


def channels(url: URL, opts: dict) -> list[str]:
    ids, _ = _parse(url)
    profile = opts["profile"] or (profile_for(*ids) if ids else "")
    return _decoder(profile, opts, url).channels()
