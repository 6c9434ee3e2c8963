"""Mimesys devices: adapters for gloves, trackers, HID, MIDI and OSC/VMC, wire-level
simulators, and recording/replay of takes.

    import devices
    store = devices.ChannelStore()
    glove = devices.open("serial:///dev/ttyUSB0?protocol=5dt", alias="glove", store=store)
    frame = store.snapshot()          # cheap, for the render loop
    frame.value("glove.index")

Imports nothing else of Mimesys; hardware libraries are imported when used.
"""

from __future__ import annotations

from .base import ChannelStore, Counters, Device, DeviceState, Entry, Sample, Snapshot
from .errors import DeviceError, DeviceFailed, DeviceLost, EndOfStream, MissingDependency, ProtocolError
from .registry import SCHEMES, URL, Option, channels, make, open, register_scheme  # noqa: A004

__all__ = ["ChannelStore", "Counters", "Device", "DeviceState", "Entry", "Sample", "Snapshot",
           "DeviceError", "DeviceFailed", "DeviceLost", "EndOfStream", "MissingDependency", "ProtocolError",
           "SCHEMES", "URL", "Option", "channels", "make", "open", "register_scheme"]
