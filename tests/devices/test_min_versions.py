"""The minimum-versions job's pins (the job itself: tests/devices/min_versions.py, run by ./dev test)."""

from __future__ import annotations

import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import min_versions  # noqa: E402


def test_pins_are_the_declared_floors_of_the_device_extras():
    """Bug: mcap>=1.1 was declared while the recorder calls Writer.flush (mcap 1.5); the job installs
    exactly the floors, so a floor below what the code needs fails it."""
    pins = dict(p.split("==") for p in min_versions.floors())
    assert set(pins) == {"mcap", "zstandard", "python-osc", "mido", "python-rtmidi", "pyserial", "immutables"}
    assert pins["mcap"] == "1.5" and pins["python-rtmidi"] == "1.5.3"


def test_a_requirement_without_a_floor_is_refused(tmp_path):
    """Bug: an unbounded requirement would make the job test the newest version, not the lowest."""
    p = tmp_path / "pyproject.toml"
    p.write_text('[project.optional-dependencies]\nrecord = ["mcap"]\nosc = []\nmidi = []\nserial = []\n')
    with pytest.raises(ValueError, match=r"\[record\] 'mcap': expected NAME>=VERSION"):
        min_versions.floors(str(p))
