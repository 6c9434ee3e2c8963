"""The user's surface: `mimesys devices`, errors as one line and exit status 2, `bench ingest`."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
pytest.importorskip("runtime.cli")


def cli(*args, timeout=120, env=None):
    return subprocess.run([sys.executable, "-m", "runtime.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env=env)


def test_devices_lists_every_section_readably():
    r = cli("devices")
    assert r.returncode == 0, r.stderr
    for title in ("HID devices:", "Serial ports:", "MIDI inputs:"):
        assert title in r.stdout
    j = json.loads(cli("devices", "--json").stdout)
    assert set(j) == {"hid", "serial", "midi"}
    assert all("devices" in v or "unavailable" in v for v in j.values())


def test_devices_lists_jack_midi_ports(jack):
    out = jack.open_output("mimesys-listed", virtual=True)
    try:
        r = cli("devices", "--json", env=dict(os.environ))
        midi = json.loads(r.stdout)["midi"]
        assert any("mimesys-listed" in d["name"] for d in midi["devices"]), midi
    finally:
        out.close()


def test_channels_of_a_url():
    r = cli("devices", "--channels", "serial:///dev/ttyUSB0?protocol=opengloves")
    assert r.returncode == 0 and "pinky" in r.stdout.split() and "grab" in r.stdout.split()
    r = cli("devices", "--channels", "vmc://127.0.0.1:39539", "--json")
    assert "jawOpen" in json.loads(r.stdout)


@pytest.mark.parametrize("args,needle", [
    (("devices", "--channels", "serial:///dev/x?protocol=5dt&bogus=1"), "unknown option 'bogus'"),
    (("record", "--input", "g=nope://x", "-o", "/tmp/never.mcap"), "unknown device scheme 'nope://'"),
    (("record", "--input", "nourl", "-o", "/tmp/never.mcap"), "expected ALIAS=URL"),
    (("take", "info", "/nonexistent/take.mcap"), "cannot read take"),
    (("replay", "/nonexistent/take.mcap"), "cannot read take"),
])
def test_errors_are_one_line_and_status_2(args, needle):
    r = cli(*args)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith("ALSA lib")]
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr


@pytest.mark.devices
def test_bench_ingest_json_keys():
    r = cli("bench", "ingest", "--json", "--messages", "2000", timeout=300)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    for key in ("osc_msgs_per_s", "osc_loss", "baseline_msgs_per_s", "ratio", "vmc_msgs_per_s",
                "store_us_per_sample", "decoders"):
        assert key in res
    assert set(res["decoders"]) == {"5dt", "5dt16", "cyberglove", "opengloves", "fastrak", "flock"}
    assert res["osc_msgs_per_s"] > 0 and res["baseline_msgs_per_s"] > 0
