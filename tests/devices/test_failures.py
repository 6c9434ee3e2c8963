"""Inputs that can never open end `failed` (one line, no retry); `mimesys record` exits 2 on them."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pytest

import devices
from devices import DeviceState

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
pytestmark = pytest.mark.devices


def cli(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "runtime.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture
def not_midi(tmp_path):
    path = tmp_path / "notes.mid"
    path.write_text("these are my notes, not a Standard MIDI File\n")
    return str(path)


@pytest.fixture
def taken_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    yield s.getsockname()[1]
    s.close()


def test_missing_serial_path_fails_once():
    """Bug: serial:///dev/ttyNOPE was retried forever, so a typo looked like an unplugged glove."""
    pytest.importorskip("serial")
    dev = devices.open("serial:///dev/ttyNOPE?protocol=5dt&retry_max=0.1", alias="g")
    try:
        assert dev.wait_connected(5) is DeviceState.FAILED
        assert dev.failure == "cannot open serial port /dev/ttyNOPE: No such file or directory"
        assert dev.wait_ended(5) and dev.counters.errors == 1
    finally:
        dev.close()


def test_file_that_is_not_midi_fails_once(not_midi):
    """Bug: a text file given as midifile:// was retried forever as if it might become MIDI."""
    pytest.importorskip("mido")
    dev = devices.open(f"midifile://{not_midi}", alias="m")
    try:
        assert dev.wait_connected(5) is DeviceState.FAILED
        assert dev.failure.startswith(f"{not_midi} is not a readable MIDI file")
        assert dev.wait_ended(5) and dev.counters.errors == 1
    finally:
        dev.close()


def test_file_that_is_not_a_take_fails_once(not_midi):
    """Bug: replay:// of a file that is no take was retried forever."""
    pytest.importorskip("mcap")
    dev = devices.open(f"replay://{not_midi}", alias="r")
    try:
        assert dev.wait_connected(5) is DeviceState.FAILED
        assert dev.failure == f"{not_midi} is not an MCAP take (bad magic)"
    finally:
        dev.close()


def test_missing_midi_port_at_start_fails_but_a_vanished_one_is_retried(jack, wait):
    """Bug: a MIDI port that is not there at start was retried forever (record ran on, empty)."""
    dev = devices.open("midi://no-such-desk?retry_max=0.1", alias="d")
    try:
        assert dev.wait_connected(10) is DeviceState.FAILED
        assert dev.failure.startswith("no MIDI input port matching 'no-such-desk' (ports: ")
    finally:
        dev.close()
    out = jack.open_output("mimesys-vanish", virtual=True)
    dev = devices.open("midi://mimesys-vanish?check=0.1&retry_max=0.1", alias="d")
    try:
        assert dev.wait_connected(10) is DeviceState.LIVE
        out.close()
        assert wait(lambda: dev.counters.errors >= 2)  # lost, then reopen attempts: transient
        assert dev.state is DeviceState.LOST and dev.failure is None
    finally:
        dev.close()


def test_wait_connected_reports_each_first_outcome(tmp_path):
    """Bug: a caller had no way to learn whether a device came up, short of polling its state."""
    live = devices.open("sim://glove?rate=50", alias="a")
    silent = os.openpty()
    try:
        lost = devices.open(f"serial://{os.ttyname(silent[1])}?protocol=5dt&answer=0.1&retry_max=5",
                            alias="b")  # a port that opens, a glove that never answers: transient
        ended = devices.open("sim://glove?rate=50&duration=0.01&realtime=0", alias="c")
        assert live.wait_connected(5) is DeviceState.LIVE
        assert lost.wait_connected(5) is DeviceState.LOST and lost.failure is None
        assert ended.wait_ended(5) and ended.wait_connected(0) is DeviceState.ENDED
        for d in (live, lost, ended):
            d.close()
        assert devices.make("sim://glove").wait_connected(0) is DeviceState.CLOSED  # never opened: no wait
    finally:
        os.close(silent[0])
        os.close(silent[1])


@pytest.mark.parametrize("kind", ["serial", "midifile", "udp"])
def test_record_exits_2_with_one_line_on_an_input_that_cannot_open(kind, tmp_path, not_midi, taken_port):
    """Bug: `mimesys record` exited 0 and left an empty take when an input could never open."""
    url = {"serial": "serial:///dev/ttyNOPE?protocol=5dt", "midifile": f"midifile://{not_midi}",
           "udp": f"osc://127.0.0.1:{taken_port}"}[kind]
    reason = {"serial": "cannot open serial port /dev/ttyNOPE: No such file or directory",
              "midifile": f"{not_midi} is not a readable MIDI file",
              "udp": f"cannot listen on udp 127.0.0.1:{taken_port}: Address already in use"}[kind]
    out = tmp_path / "take.mcap"
    r = cli("record", "--quiet", "--input", "ok=sim://glove?rate=50", "--input", f"bad={url}",
            "-o", str(out), "--duration", "30")
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith("ALSA lib")]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"mimesys record: error: cannot record: bad={url}: {reason}")
    assert not out.exists() and r.stdout == ""
