"""Calibration's range rules, from captured inputs: gloves span what they reached, trackers start at rest."""

from __future__ import annotations

import numpy as np

from runtime.show.calibrate import calibratable, ranges
from runtime.show.mapping import parse_mapping

TEXT = """
[devices]
glove = "serial:///dev/null?protocol=5dt"
body = "serial:///dev/null?protocol=fastrak"
face = "vmc://127.0.0.1:1"

[[motion]]
name = "jaw"
input = "glove.thumb"

[[motion]]
name = "turn_l"
input = "body.s1.yaw"
range = [0, 30]

[[motion]]
name = "turn_r"
input = "body.s1.yaw"
range = [0, -30]

[[motion]]
name = "mixed"
input = "max(glove.index, face.jawOpen)"
"""


def test_glove_spans_and_tracker_rest_poses():
    """Catches: a tracker range that ignores the zero pose (a head held slightly turned at rest would
    leave the motion half on), a reversed range turned around, or an entry of two devices calibrated
    from one of them."""
    m = parse_mapping(TEXT, ["jaw", "turn_l", "turn_r", "mixed"])
    entries = calibratable(m, {"glove", "body"})
    assert [m.entries[i].name for i in entries] == ["jaw", "turn_l", "turn_r"]  # "mixed" reads the face too
    rest = np.array([[0.21, 4.0, 4.0], [0.20, 5.0, 5.0], [0.22, 6.0, 6.0]])      # head 5° off at rest
    span = np.array([[0.2, -28.0, -28.0], [0.9, 33.0, 33.0], [np.nan, 10.0, 10.0], [0.5, 0.0, 0.0]])
    got = ranges(m, entries, rest, span)
    assert got == {"jaw": (0.2, 0.9), "turn_l": (5.0, 33.0), "turn_r": (5.0, -28.0)}
