"""The user's surface: `mimesys devices`, errors as one line and exit status 2, `bench ingest`."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

import runtime.cli  # noqa: F401  our own CLI: if it cannot be imported, these tests fail (never skip)

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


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
def test_bench_ingest_reports_the_best_of_its_runs_beside_the_baseline():
    """Catches a report that says other than it measured: the headline rates not the best of the runs
    it lists (ours and python-osc's, as many of each), ratios and per-message costs not those of the
    rates, losses out of range, a decoder missing."""
    r = cli("bench", "ingest", "--json", "--messages", "2000", timeout=300)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["messages"] == 2000 and len(res["osc_runs"]) == len(res["baseline_runs"]) == 3
    assert res["osc_msgs_per_s"] == max(res["osc_runs"]) > 0
    assert res["baseline_msgs_per_s"] == max(res["baseline_runs"]) > 0
    assert res["ratio"] == pytest.approx(res["osc_msgs_per_s"] / res["baseline_msgs_per_s"], abs=2e-3)
    assert res["osc_us_per_msg"] == pytest.approx(1e6 / res["osc_msgs_per_s"], rel=1e-3, abs=0.01)
    assert 0 <= res["osc_loss"] <= 1 and 0 <= res["baseline_loss"] <= 1 and res["vmc_msgs_per_s"] > 0
    assert set(res["decoders"]) == {"5dt", "5dt16", "cyberglove", "opengloves", "fastrak", "flock"}
    for name, d in res["decoders"].items():
        assert d["frames_per_s"] > 0 and d["mb_per_s"] > 0 and d["us_per_sample"] > 0, (name, d)