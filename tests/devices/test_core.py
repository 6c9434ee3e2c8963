"""Core model, registry and supervision (no sockets)."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest

import devices
from devices import ChannelStore, DeviceState, Sample
from devices.schemes import loop


def test_store_keeps_latest_value_timestamp_and_sequence():
    s = ChannelStore()
    s.update("glove", [Sample("index", 0.1, 10), Sample("index", 0.2, 20), Sample("thumb", 0.5, 20)])
    snap = s.snapshot()
    assert snap.values["glove.index"] == (0.2, 20, 2)
    assert snap.values["glove.thumb"].seq == 3
    assert snap.value("glove.missing", -1.0) == -1.0
    assert s.channels() == ["glove.index", "glove.thumb"]


def test_store_batches_are_atomic_for_readers():
    """A reader never sees half of a batch: both channels always carry the same value. Read while the
    writer writes: until the reader has seen 200 different batches (not only before the writer ran, or
    after it was done), so a store that applies a batch sample by sample is caught."""
    s = ChannelStore()
    stop = threading.Event()

    def writer():
        k = 0
        while not stop.is_set():
            k += 1
            s.update("d", [Sample("a", float(k), k), Sample("b", float(k), k)])

    t = threading.Thread(target=writer)
    t.start()
    try:
        torn, batches = 0, set()
        deadline = time.monotonic() + 30
        while len(batches) < 200 and time.monotonic() < deadline:
            snap = s.snapshot()
            if "d.a" in snap.values:
                a, b = snap.values["d.a"], snap.values["d.b"]
                batches.add(a.value)
                torn += a.value != b.value or b.seq != a.seq + 1
        assert len(batches) >= 200, f"the reader saw {len(batches)} batches in 30 s"
        assert torn == 0
    finally:
        stop.set()
        t.join()


def test_stale_marking_follows_the_device_clock():
    s = ChannelStore()
    s.set_stale_after("g", 0.5)
    s.update("g", [Sample("index", 1.0, time.monotonic_ns() - 2_000_000_000)])
    s.update("h", [Sample("x", 1.0, time.monotonic_ns())])
    snap = s.snapshot()
    assert snap.stale("g.index") and not snap.stale("h.x") and snap.stale("nobody.x")
    assert snap.value("g.index") == 1.0  # the last value is kept


def test_unknown_scheme_and_option_name_the_expected_form():
    with pytest.raises(ValueError, match="unknown device scheme 'nope://'.*osc://"):
        devices.open("nope://x")
    with pytest.raises(ValueError, match=r"unknown option 'bogus'.*osc://HOST:PORT"):
        devices.open("osc://127.0.0.1:9000?bogus=1")
    with pytest.raises(ValueError, match="bad value rate="):
        devices.open("sim://glove?rate=fast")
    with pytest.raises(ValueError, match="protocol="):
        devices.open("serial:///dev/ttyUSB0")
    with pytest.raises(ValueError, match="no scheme"):
        devices.open("glove")
    with pytest.raises(ValueError, match="sim://glove"):
        devices.open("sim://hand")


def test_user_registered_scheme(wait):
    class Const(devices.Device):
        scheme = "const"

        def _read(self):
            time.sleep(0.01)
            return [Sample("v", 42.0, time.monotonic_ns())]

    class Handler:
        FORM = "const://"
        OPTIONS = {}

        @staticmethod
        def make(url, opts, alias, store):
            return Const(url.text, alias, store)

    devices.register_scheme("const", Handler)
    with devices.open("const://", alias="c") as d:
        assert wait(lambda: d.store.get("c.v") is not None)
        assert d.store.get("c.v").value == 42.0


def test_open_close_idempotent_and_context_manager(wait):
    d = devices.make("loop://idem")
    assert d.state is DeviceState.CLOSED
    d.open()
    d.open()
    assert wait(lambda: d.state in (DeviceState.LIVE, DeviceState.STALE))
    d.close()
    d.close()
    assert d.state is DeviceState.CLOSED


def test_adapter_exception_is_supervised_and_retried(wait):
    """An exception in the adapter never reaches the consumer: counted, lost, reconnected, live again."""
    store = ChannelStore()
    d = devices.open("loop://sup?stale=0.2", alias="g", store=store)
    try:
        d.retry_min = 0.01
        d.push("x", 1.0)
        assert wait(lambda: store.get("g.x") is not None)
        d.fail(RuntimeError("boom"))
        assert wait(lambda: d.counters.reconnects >= 1)
        assert d.counters.errors == 1 and "boom" in d.last_error
        d.push("x", 2.0)
        assert wait(lambda: store.get("g.x").value == 2.0)
        assert d.state is DeviceState.LIVE
        assert wait(lambda: d.state is DeviceState.STALE, timeout=5)
        assert store.snapshot().stale("g.x") and store.get("g.x").value == 2.0
    finally:
        d.close()


def test_listener_errors_are_counted_not_raised(wait):
    d = devices.open("loop://lis", alias="l")
    try:
        d.subscribe(lambda alias, samples: 1 / 0)
        d.push("x", 1.0)
        assert wait(lambda: d.counters.listener_errors == 1)
        assert d.store.get("l.x").value == 1.0 and d.counters.errors == 0
    finally:
        d.close()


def test_loop_decodes_a_serial_protocol(wait):
    d = devices.open("loop://lp?protocol=5dt", alias="glove")
    try:
        # a 5DT classic report (roll 0xFF; checksum 0x3B0 -> 0xB0), then the next report's sync byte
        loop.write("lp", b"\x13" + bytes.fromhex("80 00 33 66 99 ff 00 ff b0") + b"\x80")
        assert wait(lambda: d.store.get("glove.roll") is not None)
        assert d.store.get("glove.middle").value == pytest.approx(0.4)
        assert d.store.get("glove.roll").value == pytest.approx(180.0)
    finally:
        d.close()


def test_importing_devices_needs_no_hardware_library():
    code = (
        "import sys\n"
        "for m in ('hid','serial','pythonosc','mido','rtmidi','mcap'): sys.modules[m] = None\n"
        "import devices, devices.cli, devices.decoders, devices.schemes.osc\n"
        "try:\n"
        "    devices.open('osc://127.0.0.1:0')\n"
        "except devices.MissingDependency as e:\n"
        "    print(e)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "pip install 'mimesys[osc]'" in r.stdout


def test_devices_imports_nothing_of_ours():
    code = ("import sys, devices, devices.cli, devices.bench, devices.recording, devices.take\n"
            "import devices.schemes.osc, devices.schemes.serial, devices.schemes.midi\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('runtime', 'evolution')]\n"
            "print(bad)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
