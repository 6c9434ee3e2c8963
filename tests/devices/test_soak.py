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


def _consistent_timing(r: dict, wall_s: float) -> None:
    """What a soak report says about time, checked against itself and the run (no wall-clock bound):
    it ran its length, its frame loop never ran ahead of its rate (it may fall behind on a loaded
    machine, never burst), its fps is its frames over its time, the longest gap is at least a period
    and p99 at most the longest (0.1 ms bins), and memory figures that bound each other."""
    seconds = r["minutes"] * 60
    assert seconds - 0.05 <= r["elapsed_s"] <= wall_s + 0.05, (r["elapsed_s"], wall_s)
    assert 2 <= r["frames"] <= r["target_fps"] * r["elapsed_s"] + 2, r["frames"]
    assert r["fps"] == pytest.approx(r["frames"] / r["elapsed_s"], rel=0.05)
    assert r["max_frame_gap_ms"] >= 0.9e3 / r["target_fps"]  # frames are paced: gaps of a period at least
    assert r["frame_gap_p99_ms"] <= r["max_frame_gap_ms"] + 0.1
    assert 0 <= r["over_budget_count"] < r["frames"] and len(r["over_budget"]) == min(100, r["over_budget_count"])
    assert 0 < r["rss_mb_start"] <= r["rss_mb_max"] and 0 < r["rss_mb_end"] <= r["rss_mb_max"]


def test_soak_feeds_every_frame_to_the_consumer_and_loses_nothing(tmp_path):
    """Bug: a soak that drops samples, skips the consumer, records other than it received, miscounts a
    consumer's errors or reports figures that contradict each other would report a show's load it never
    carried."""
    import time

    from devices.bench import soak
    from devices.take import read_take

    seen = []

    def consumer(snap):  # fails on every 5th frame: counted, and the soak goes on
        seen.append({name.split(".")[0] for name in snap.values})
        if len(seen) % 5 == 0:
            raise RuntimeError("a consumer's bug")

    take = str(tmp_path / "soak.mcap")
    t0 = time.monotonic()
    r = soak(0.05, rate=200, consumer=consumer, fps=30, take=take, warmup_s=0.5)
    wall = time.monotonic() - t0
    assert len(seen) == r["frames"] and r["consumer_errors"] == r["frames"] // 5 > 0
    assert seen[-1] == {"5dt", "fastrak", "vmc", "osc"}  # every device reached the store
    for k, d in r["devices"].items():
        # the senders keep their rate (they catch up, never skip): 200 frames a second while streaming,
        # which is at least the soak's 3 s and at most the whole call
        assert 0.5 * 200 * r["elapsed_s"] <= d["sent_frames"] <= 200 * wall + 1, (k, d)
        assert d["lost_samples"] == 0 and d["errors"] == 0 and d["parse_errors"] == 0, (k, d)
        assert d["samples"] == 7 * d["sent_frames"]
    assert r["lost_samples"] == 0 and r["samples"] == r["recorded_samples"] == sum(
        d["samples"] for d in r["devices"].values())
    assert r["recorder_errors"] == 0
    t = read_take(take)
    assert sum(len(b.samples) for b in t.batches) == r["samples"] and set(t.devices) == set(r["devices"])
    _consistent_timing(r, wall)


def test_bench_soak_cli_prints_the_report():
    """Bug: `mimesys bench soak --json` missing, printing something a script cannot read, or a report
    whose counts do not add up (devices, samples per frame sent, figures against each other)."""
    import time

    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "runtime.cli", "bench", "soak", "--devices-only", "--minutes", "0.03",
                        "--rate", "100", "--devices", "2", "--json"], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    wall = time.monotonic() - t0
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert set(res["devices"]) == {"5dt", "fastrak"} and res["lost_samples"] == 0 and res["rate"] == 100
    for k, d in res["devices"].items():
        assert 0.5 * 100 * res["elapsed_s"] <= d["sent_frames"] <= 100 * wall + 1, (k, d)
        assert d["samples"] == 7 * d["sent_frames"] and d["errors"] == 0, (k, d)
    assert res["samples"] == res["recorded_samples"] == sum(d["samples"] for d in res["devices"].values())
    assert res["consumer_errors"] == 0 and res["recorder_errors"] == 0
    _consistent_timing(res, wall)
