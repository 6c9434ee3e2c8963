"""`mimesys bench latency --json` measures sample in → NDI frame received (`input_to_output_ms.ndi`)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_bench_latency_reports_input_to_ndi_frame_received_p50_and_p99():
    """Catches: the bench without its NDI figure, a receiver that gets no frames, or frames matched to
    the wrong probes (a frame cannot arrive over NDI before the show handed it to its outputs)."""
    if not os.environ.get("CI"):
        pytest.importorskip("NDIlib")
    env = {k: v for k, v in os.environ.items() if k != "NDI_CONFIG_DIR"}  # the bench's own loopback set-up
    r = subprocess.run([sys.executable, "-m", "runtime.cli", "bench", "latency", "--json", "--seconds", "5",
                        "--size", "160x90", "--fps", "30"], cwd=ROOT, env={**env, "PYTHONPATH": ROOT},
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads(r.stdout)
    out, ndi = report["input_to_output_ms"], report["ndi"]
    print(f"input_to_output_ms {out}; ndi {ndi}")
    assert ndi["url"] == "ndi://mimesys-bench-latency"
    assert ndi["frames_received"] >= 0.8 * ndi["frames"] > 0 and ndi["samples"] >= 0.8 * report["samples"] > 10
    assert set(out["ndi"]) == {"p50", "p99"} and 0 < out["ndi"]["p50"] <= out["ndi"]["p99"]
    assert out["ndi"]["p50"] >= out["p50"]  # each probe: received over NDI after it was handed to the outputs
    floor = report["floor"]  # the show's renderer beside the bare draw of its triangles, on its context
    assert floor["size"] == "160x90" and report["floor_ms"] == floor["floor_ms"] > 0
    assert floor["ratio_to_floor"] == round(floor["render_ms"] / floor["floor_ms"], 3)
    assert report["ratio_to_floor"] == round(report["frame_ms"]["p50"] / report["floor_ms"], 3)
