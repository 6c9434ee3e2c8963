"""`mimesys bench blend --json` prints every key the issue asks for (values are not timed here)."""

import json
import subprocess
import sys

import pytest

KEYS = {"name", "vertices", "motions", "segments", "support", "active", "cpu_ms", "numpy_dense_ms",
        "gpu_ms", "frame_ms", "render_only_ms", "backend", "renderer"}


@pytest.mark.slow
def test_bench_blend_json_has_the_side_by_side_keys():
    r = subprocess.run([sys.executable, "-m", "runtime.cli", "bench", "blend", "--quick", "--json", "--reps", "3"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    names = {c["name"] for c in out["cases"]}
    assert {"sphere V=20000 K=80 S=4", "rig frog"} <= names
    for case in out["cases"]:
        assert KEYS <= set(case), KEYS - set(case)
        assert case["active"] in (1.0, 0.15)
        assert abs(case["support"] - 0.2) < 0.05 or case["name"] == "rig frog"
        assert case["cpu_ms"] > 0 and case["numpy_dense_ms"] > 0 and case["frame_ms"] > 0
