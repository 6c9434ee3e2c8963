"""OSC and VMC over real UDP sockets on 127.0.0.1, with python-osc and liblo's oscsend as peers."""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys

import pytest

import devices
from devices import DeviceState, oscwire
from tests.helpers import need

pytestmark = pytest.mark.devices


def sender():
    return socket.socket(socket.AF_INET, socket.SOCK_DGRAM)


def test_osc_messages_and_bundles_applied_as_a_unit(store, wait):
    batches = []
    dev = devices.make("osc://127.0.0.1:0", alias="in", store=store)
    dev.subscribe(lambda alias, samples: batches.append([s.channel for s in samples]))
    with dev:
        addr = dev.address
        s = sender()
        s.sendto(oscwire.bundle([oscwire.message("/glove/index", 0.25), oscwire.message("/glove/xy", 1.0, 2.0),
                                 oscwire.bundle([oscwire.message("/deep", True)])], 1234.5), addr)
        assert wait(lambda: store.get("in.deep") is not None)
        assert batches[0] == ["glove.index", "glove.xy", "glove.xy.1", "deep"]
        assert store.get("in.glove.xy.1").value == 2.0 and store.get("in.deep").value == 1.0
        s.sendto(b"\x00garbage", addr)
        s.sendto(oscwire.message("/after", 3.0), addr)
        assert wait(lambda: store.get("in.after") is not None)
        assert dev.counters.parse_errors == 1 and dev.counters.errors == 0


def _rmem_max() -> int:
    with open("/proc/sys/net/core/rmem_max") as f:
        return int(f.read())


@pytest.mark.parametrize("asked", [1 << 20, 3 << 20])
def test_receive_buffer_is_what_was_asked_or_the_kernel_cap(asked, caplog):
    """Bug: the old check (`>= 4 MiB or > 0`) passed whatever the socket got, even the 208 KiB default
    that loses 90 % of a burst; the buffer must be the one asked for (root: SO_RCVBUFFORCE), or the
    kernel's cap with a warning naming the sysctl."""
    import logging
    import os

    with caplog.at_level(logging.WARNING, logger="mimesys.devices"):
        with devices.open(f"osc://127.0.0.1:0?rcvbuf={asked}", alias="b") as dev:
            assert dev.wait_connected(5) is DeviceState.LIVE
            got = dev.rcvbuf_effective
    if os.geteuid() == 0:
        assert got == asked and not caplog.records
    else:
        assert got == min(asked, _rmem_max())
        assert (got < asked) == any("net.core.rmem_max" in r.getMessage() for r in caplog.records)


def test_vmc_apply_is_atomic_over_the_wire(store, wait):
    with devices.open("vmc://127.0.0.1:0", alias="face", store=store) as dev:
        s = sender()
        s.sendto(oscwire.message("/VMC/Ext/Blend/Val", "jawOpen", 0.5), dev.address)
        s.sendto(oscwire.message("/VMC/Ext/Blend/Val", "mouthSmile_R", 0.75), dev.address)
        s.sendto(oscwire.message("/VMC/Ext/Bone/Pos", "Head", 0.0, 1.5, 0.0, 0.0, 0.0, 0.0, 1.0, 99.0), dev.address)
        assert wait(lambda: store.get("face.Head.qw") is not None)
        assert store.get("face.jawOpen") is None  # not applied yet
        s.sendto(oscwire.message("/VMC/Ext/Blend/Apply"), dev.address)
        assert wait(lambda: store.get("face.mouthSmileRight") is not None)
        a, b = store.get("face.jawOpen"), store.get("face.mouthSmileRight")
        assert (a.value, b.value) == (0.5, 0.75) and b.seq == a.seq + 1
        assert store.get("face.Head.py").value == 1.5


_BURST = """
import sys
from pythonosc.udp_client import SimpleUDPClient
c = SimpleUDPClient("127.0.0.1", int(sys.argv[1]))
for i in range(int(sys.argv[2])):
    c.send_message("/burst/n", i)
"""


def test_osc_burst_of_20000_arrives_without_loss(store, wait):
    """20,000 messages from python-osc's own client in another process: every one arrives, in order."""
    seen = []
    dev = devices.make("osc://127.0.0.1:0", alias="b", store=store)
    dev.subscribe(lambda alias, samples: seen.extend(int(s.value) for s in samples))
    with dev:
        need(dev.address and dev.rcvbuf_effective >= 4 << 20, f"UDP receive buffer capped at "
             f"{dev.rcvbuf_effective} bytes: run as root or sysctl -w net.core.rmem_max=4194304")
        r = subprocess.run([sys.executable, "-c", _BURST, str(dev.address[1]), "20000"], timeout=120)
        assert r.returncode == 0
        assert wait(lambda: len(seen) >= 20000, timeout=30)
        assert seen == list(range(20000))
        assert store.get("b.burst.n").value == 19999.0


def test_oscsend_from_liblo_is_understood(store, wait):
    need(shutil.which("oscsend"), "liblo-tools (oscsend) not installed (./dev test installs it)")
    with devices.open("osc://127.0.0.1:0", alias="lo", store=store) as osc, \
            devices.open("vmc://127.0.0.1:0", alias="vmc", store=store) as vmc:
        p1, p2 = str(osc.address[1]), str(vmc.address[1])
        for args in (["/glove/index", "f", "0.5"], ["/glove/pair", "fi", "0.25", "3"], ["/glove/on", "T"]):
            subprocess.run(["oscsend", "127.0.0.1", p1, *args], check=True, timeout=20)
        subprocess.run(["oscsend", "127.0.0.1", p2, "/VMC/Ext/Blend/Val", "sf", "eyeBlink_L", "0.8"],
                       check=True, timeout=20)
        subprocess.run(["oscsend", "127.0.0.1", p2, "/VMC/Ext/Blend/Apply"], check=True, timeout=20)
        assert wait(lambda: store.get("lo.glove.on") is not None and store.get("vmc.eyeBlinkLeft") is not None)
        assert store.get("lo.glove.index").value == 0.5
        assert store.get("lo.glove.pair").value == 0.25 and store.get("lo.glove.pair.1").value == 3.0
        assert store.get("vmc.eyeBlinkLeft").value == pytest.approx(0.8)


def test_address_in_use_at_start_fails_once(wait):
    """Bug: a port another program holds was retried forever (record exited 0 with an empty take)."""
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", 0))
    port = blocker.getsockname()[1]
    dev = devices.open(f"osc://127.0.0.1:{port}?retry_max=0.1", alias="x")
    try:
        assert dev.wait_connected(5) is DeviceState.FAILED
        assert dev.wait_ended(5) and dev.counters.errors == 1
        assert dev.failure == f"cannot listen on udp 127.0.0.1:{port}: Address already in use"
        assert dev.store.snapshot().stale("x.anything")
    finally:
        blocker.close()
        dev.close()


def test_rebind_after_a_loss_is_retried_until_the_port_is_free(wait):
    """Bug: a transient failure (the port taken while the device reconnects) must not end the device."""
    dev = devices.make("osc://127.0.0.1:0", alias="x")
    dev.retry_min = dev.retry_max = 0.5  # a window to take the port while the device is down
    dev.open()
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        assert dev.wait_connected(5) is DeviceState.LIVE
        port = dev.address[1]
        feed = dev.decoder.feed

        def boom(data, t):
            dev.decoder.feed = feed
            raise RuntimeError("socket went away")

        for attempt in range(5):  # a loaded machine may let the device rebind before we take the port: again
            dev.decoder.feed = boom
            sender().sendto(oscwire.message("/a", 1.0), ("127.0.0.1", port))
            assert wait(lambda: dev.state is DeviceState.LOST)
            try:
                blocker.bind(("127.0.0.1", port))
                break
            except OSError:
                assert wait(lambda: dev.state is DeviceState.LIVE)
        else:
            pytest.fail("could not take the port while the device was down, in 5 tries")
        errors = dev.counters.errors
        assert wait(lambda: dev.counters.errors >= errors + 2)  # rebinds that failed
        assert dev.state is DeviceState.LOST and "Address already in use" in dev.last_error
        assert dev.failure is None
        blocker.close()
        assert wait(lambda: dev.state is DeviceState.LIVE)
        sender().sendto(oscwire.message("/ok", 1.0), ("127.0.0.1", port))
        assert wait(lambda: dev.store.get("x.ok") is not None)
        assert dev.counters.reconnects == attempt + 1
    finally:
        blocker.close()
        dev.close()
