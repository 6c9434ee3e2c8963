"""The soak bench: four wire-level devices into a store and a take, with a frame loop calling a consumer."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
pytestmark = pytest.mark.devices
pytest.importorskip("serial")
pytest.importorskip("pythonosc")
pytest.importorskip("mcap")


def test_soak_feeds_every_frame_to_the_consumer_and_loses_nothing(tmp_path):
    """Bug: a soak that drops samples, skips the consumer, or records other than it received
    would report a show's load it never carried."""
    from devices.bench import soak
    from devices.take import read_take

    seen = []

    def consumer(snap):
        seen.append({name.split(".")[0] for name in snap.values})

    take = str(tmp_path / "soak.mcap")
    r = soak(0.05, rate=200, consumer=consumer, fps=30, take=take, warmup_s=0.5)
    assert len(seen) == r["frames"] and r["consumer_errors"] == 0
    assert seen[-1] == {"5dt", "fastrak", "vmc", "osc"}  # every device reached the store
    for k, d in r["devices"].items():
        assert d["sent_frames"] > 0 and d["lost_samples"] == 0 and d["errors"] == 0, (k, d)
        assert d["samples"] == 7 * d["sent_frames"]
    assert r["lost_samples"] == 0 and r["samples"] == r["recorded_samples"] == sum(
        d["samples"] for d in r["devices"].values())
    t = read_take(take)
    assert sum(len(b.samples) for b in t.batches) == r["samples"] and set(t.devices) == set(r["devices"])
    for key in ("rss_mb_start", "rss_mb_end", "max_frame_gap_ms", "fps"):
        assert isinstance(r[key], float), key


def test_bench_soak_cli_prints_the_report():
    """Bug: `mimesys bench soak --json` missing or printing something a script cannot read."""
    pytest.importorskip("runtime.cli")
    r = subprocess.run([sys.executable, "-m", "runtime.cli", "bench", "soak", "--devices-only", "--minutes", "0.03",
                        "--rate", "100", "--devices", "2", "--json"], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert set(res["devices"]) == {"5dt", "fastrak"} and res["lost_samples"] == 0
    assert {"samples", "lost_samples", "rss_mb_start", "rss_mb_end", "max_frame_gap_ms", "fps"} <= set(res)
