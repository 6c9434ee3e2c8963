"""HID adapter against a stand-in for hidapi's module replaying report bytes."""

from __future__ import annotations

import struct

import pytest

import devices
from devices import DeviceState
from devices.schemes import hid as hid_scheme
from devices.sim.hid import FakeHid


@pytest.fixture
def fake():
    f = FakeHid()
    hid_scheme.backend = f
    yield f
    hid_scheme.backend = None


def test_spacemouse_classic_reports(fake, store, wait):
    fake.add(0x046D, 0xC626, [b"\x01" + struct.pack("<3h", 350, 0, -350), b"\x02" + struct.pack("<3h", 175, 0, 0),
                              b"\x03\x01\x00"], product="SpaceNavigator")
    with devices.open("hid://046d:c626", alias="mouse", store=store) as dev:
        assert wait(lambda: store.get("mouse.b0") is not None)
        assert store.get("mouse.tx").value == 1.0 and store.get("mouse.tz").value == -1.0
        assert store.get("mouse.rx").value == 0.5 and store.get("mouse.b0").value == 1.0
        assert dev.decoder.name == "spacemouse"  # chosen from the known id table


def test_wireless_single_report_and_unplug(fake, store, wait):
    fake.add(0x256F, 0xC652, [b"\x01" + struct.pack("<6h", *[35] * 6)])
    dev = devices.open("hid://256f:c652?retry_max=0.1", alias="m", store=store)
    try:
        assert wait(lambda: store.get("m.rz") is not None)
        fake.unplug(0x256F, 0xC652)
        assert wait(lambda: dev.state.value == "lost")
        fake.plug(0x256F, 0xC652)
        fake.feed(0x256F, 0xC652, [b"\x01" + struct.pack("<6h", *[70] * 6)])
        assert wait(lambda: store.get("m.rz").value == pytest.approx(0.2))
        assert dev.counters.reconnects >= 1
    finally:
        dev.close()


def test_5dt_usb_glove_profile(fake, store, wait):
    report = struct.pack(">16h", *[2048] * 16) + bytes(32)
    fake.add(0x5D70, 0x0001, [report])
    with devices.open("hid://5d70:0001?sensors=5", alias="glove", store=store):
        assert wait(lambda: store.get("glove.little") is not None)
        assert store.get("glove.thumb").value == 0.5


def test_unknown_hid_device_needs_a_profile(fake):
    with pytest.raises(ValueError, match="profile=one of spacemouse, 5dt"):
        devices.open("hid://1234:5678")
    assert devices.channels("hid://046d:c62b")[:3] == ["tx", "ty", "tz"]


def test_absent_or_forbidden_at_start_fails_once_with_the_reason(fake):
    """Bug: a HID device that could never open was retried forever and a recording went on empty;
    the old message always blamed permissions, whether or not the device was there."""
    fake.add(0x046D, 0xC62B, [], denied=True)
    absent = devices.open("hid://046d:c627?retry_max=0.1", alias="x")
    denied = devices.open("hid://046d:c62b?retry_max=0.1", alias="y")
    try:
        assert absent.wait_connected(5) is DeviceState.FAILED and denied.wait_connected(5) is DeviceState.FAILED
        assert absent.wait_ended(5) and denied.wait_ended(5)  # the threads stop: no retry
        assert absent.counters.errors == 1 and denied.counters.errors == 1
        assert absent.failure.endswith("(not attached)") and "permissions" not in absent.failure
        assert denied.failure.endswith("(permissions of /dev/hidraw*?)")
    finally:
        absent.close()
        denied.close()
