"""`mimesys bench soak`: a real show fed by four wire-level devices at 1 kHz (a short run)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.devices, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]


def test_bench_soak_runs_a_show_and_loses_no_sample():
    """Catches: the soak not running the show (no frames, no take), samples lost between the wire
    and the show's store at 4 x 1 kHz, or a report a script cannot read."""
    pytest.importorskip("serial")
    r = subprocess.run([sys.executable, "-m", "runtime.cli", "bench", "soak", "--minutes", "0.1", "--fps", "30",
                        "--size", "160x90", "--json"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert set(res["devices"]) == {"glove", "body", "head", "glove2"}
    for alias, d in res["devices"].items():
        assert d["sent_frames"] > 500 and d["lost_samples"] == 0 and d["parse_errors"] == 0, (alias, d)
    assert res["frames"] > 20 and res["take_mb"] > 0
    for key in ("rss_mb_start", "rss_mb_end", "max_frame_gap_ms", "fps", "samples", "lost_samples"):
        assert key in res
