"""Fixtures for the studio tests: a small synthetic rig (fast) and, for the end-to-end run, the Frog.

The synthetic 'head' is evolution.synthetic's x-symmetric ellipsoid at frequency 16
(2,562 vertices) with an open 'mouth' line (3 anchors, mirror images) and a closed
'ring' line around the nose; the studio sees it as any rig directory.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from evolution.synthetic import head, nearest_vertex, write_rig

MOUTH = [(-0.5, -0.3, 0.6), (0.0, -0.35, 0.85), (0.5, -0.3, 0.6)]
RING = [(0.0, 0.25, 0.85), (0.3, 0.0, 0.8), (0.0, -0.15, 0.9), (-0.3, 0.0, 0.8)]
SYMMETRY = {"axis": "x", "center": 0.0}


@pytest.fixture(scope="session")
def head_mesh():
    return head(16)


@pytest.fixture(scope="session")
def head_lines(head_mesh):
    return {"mouth": ([nearest_vertex(head_mesh, p) for p in MOUTH], False),
            "ring": ([nearest_vertex(head_mesh, p) for p in RING], True)}


@pytest.fixture
def head_rig(tmp_path, head_mesh, head_lines):
    """A fresh rig directory (rig.toml + mesh.obj) for each test."""
    return write_rig(tmp_path / "rig", head_mesh, head_lines, symmetry=SYMMETRY, name="head")


@pytest.fixture(scope="session")
def display():
    """An X display for the studio window: $DISPLAY's, or a private Xvfb (./dev test installs it)."""
    if os.environ.get("MIMESYS_TEST_DISPLAY"):
        yield os.environ["MIMESYS_TEST_DISPLAY"]
        return
    if not shutil.which("Xvfb"):
        pytest.skip("Xvfb is not installed (./dev test installs it)")
    num = 70 + os.getpid() % 20
    # a screen larger than the window: the pointer starts outside it
    proc = subprocess.Popen(["Xvfb", f":{num}", "-screen", "0", "2400x1400x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for _ in range(100):
        if Path(f"/tmp/.X11-unix/X{num}").exists():
            break
        time.sleep(0.05)
    yield f":{num}"
    proc.terminate()
    proc.wait(timeout=10)
