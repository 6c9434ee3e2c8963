"""`mimesys bench soak`: a real show fed by four wire-level devices at 1 kHz (a short run)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.devices, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]


def test_bench_soak_runs_a_show_and_loses_no_sample(tmp_path):
    """Catches: the soak not running the show (no frames, no take), samples lost between the wire
    and the show's store at 4 x 1 kHz, a take that is not what the show received, or a report whose
    figures do not add up (frames and dropped slots against the run's length, samples against what
    was sent, at the senders' rate)."""
    pytest.importorskip("serial")
    from devices.take import read_take

    take = tmp_path / "soak.mcap"
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "runtime.cli", "bench", "soak", "--minutes", "0.1", "--fps", "30",
                        "--size", "160x90", "--take", str(take), "--json"], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    wall = time.monotonic() - t0
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert set(res["devices"]) == {"glove", "body", "head", "glove2"}
    for alias, d in res["devices"].items():
        # 1 kHz at most (the senders catch up, never run ahead); a loaded machine slows the senders'
        # process (2,683 of 6,000 at load 9 on 2 cores), so the floor only says they streamed all along
        assert 0.2 * 1000 * 6 <= d["sent_frames"] <= 1000 * wall + 1, (alias, d)
        assert d["lost_samples"] == 0 and d["parse_errors"] == 0 and d["errors"] == 0, (alias, d)
        assert d["samples"] == 7 * d["sent_frames"], (alias, d)
    assert res["samples"] == sum(d["samples"] for d in res["devices"].values()) and res["lost_samples"] == 0
    # every slot of the 6 s at 30 fps is a frame or a counted drop (how many of each depends on the load)
    assert res["frames"] + res["dropped"] == 180 and res["frames"] >= 10
    assert res["fps_target"] == 30 and res["nonfinite_inputs"] == 0
    assert 0 < res["rss_mb_start"] <= res["rss_mb_max"] and 0 < res["rss_mb_end"] <= res["rss_mb_max"]
    st = read_take(str(take))
    assert st.complete and len(st.topics["/mimesys/weights"]) == res["frames"]  # one weights message per frame
    recorded = {a: sum(len(b.samples) for b in st.batches if b.alias == a) for a in res["devices"]}
    assert recorded == {a: d["samples"] for a, d in res["devices"].items()}  # the take holds what the show got
