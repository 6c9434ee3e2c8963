"""The body performer's journey: a FASTRAK with three stations (head, left wrist, right wrist) on a
pty, writing the binary records the device sends (station digit, status, position in inches and the
quaternion, as its output list 2,11 gives them), into a real `mimesys perform frog` that records the
take. What the body performer must be able to trust: raising a wrist waves that side's arm, holding
it out points, and the head sensor still turns the head, each through the bundled mapping.
"""

from __future__ import annotations

import math
import os
import select
import threading
import tty

import numpy as np
import pytest

from tests.journeys.journey import Perform, mimesys, read_take, take_info

pytestmark = [pytest.mark.slow, pytest.mark.devices]
pytest.importorskip("serial")
pytest.importorskip("mcap")

PER_SECOND = 3 * 7 * 100  # samples a second of records brings: 3 stations x 7 channels (x y z qw qx qy qz) at 100 Hz
REST = {1: (0.0, 1.5, 0.0, 0.0), 2: (0.25, 1.0, 0.25, 0.0), 3: (-0.25, 1.0, 0.25, 0.0)}  # x, y, z (m), yaw (deg)


class ThreeStations:
    """A FASTRAK on a pty: every 1/rate s one binary record per station from `pose` (which the test
    changes as it goes); `link` points at the pty's slave, as /dev/serial/by-id/... does."""

    def __init__(self, link: str, rate: float = 100.0):
        from devices.decoders import trackers

        self.trackers, self.link, self.rate = trackers, link, rate
        self.pose = dict(REST)
        self.master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(self.master, False)
        self.slave = slave
        os.symlink(os.ttyname(slave), link)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def record(self, station: int) -> bytes:
        x, y, z, yaw = self.pose[station]
        half = math.radians(yaw) / 2.0  # azimuth about the transmitter's Z
        quat = (math.cos(half), 0.0, 0.0, math.sin(half))
        inch = self.trackers.INCH
        return self.trackers.encode_fastrak(station, (x / inch, y / inch, z / inch), quat)

    def _run(self) -> None:
        while not self._stop.wait(1.0 / self.rate):
            try:
                os.read(self.master, 4096)  # the host's set-up commands: taken, not answered
            except (BlockingIOError, OSError):
                pass
            data = b"".join(self.record(s) for s in (1, 2, 3))
            try:
                if select.select([], [self.master], [], 0)[1]:
                    os.write(self.master, data)
            except (BlockingIOError, OSError):
                pass  # nobody reads: lost on the line, as on a real port

    def __enter__(self) -> "ThreeStations":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(2)
        os.close(self.master), os.close(self.slave)
        os.unlink(self.link)


def body_samples(tmp_path) -> int:
    return take_info(tmp_path / "show.mcap").get("devices", {}).get("body", {}).get("samples", 0)


def weights_of(take: dict, name: str) -> tuple[np.ndarray, np.ndarray]:
    t = np.array([ns for ns, _ in take["frames"]], np.int64)
    return t, np.array([f["weights"][name] for _, f in take["frames"]])


def first_time(take: dict, channel: str, pred) -> int:
    """Log time of the first recorded body sample on `channel` whose value `pred` accepts."""
    return min(ns for ns, batch in take["samples"]["body"] for s in batch if s["channel"] == channel and pred(s["value"]))


def test_three_stations_drive_the_head_and_both_arms_through_the_studio_mapping(tmp_path):
    """Catches: the wrist stations (2 and 3) not reaching the gesture motions, a wrist driving the other
    side's arm, or the head sensor (station 1) losing the head once the wrists are on: the real show
    reads three stations' binary records from a pty and its take's weights follow each in turn."""
    link = str(tmp_path / "ttyUSB1")
    argv = mimesys() + ["perform", "frog", "--input", f"body=serial://{link}?protocol=fastrak",
                        "--output", "null://", "--record", "show.mcap"]
    steps = [  # (station, pose), each held until 1.5 s of records are in the take
        (2, (0.25, 1.8, 0.25, 0.0)),    # left wrist raised above the shoulder: wave
        (2, REST[2]),
        (3, (-0.25, 1.8, 0.25, 0.0)),   # right wrist raised: the other arm waves
        (3, (-0.8, 1.0, 0.25, 0.0)),    # ... lowered and held out to the side: point
        (3, REST[3]),
        (1, (0.0, 1.5, 0.0, 30.0)),     # the head sensor turned 30 degrees
    ]
    with ThreeStations(link) as fastrak, Perform(argv, tmp_path) as show:
        show.line("perform: frog")
        show.until(lambda: body_samples(tmp_path) > PER_SECOND, what="1 s of three stations in the take")
        for station, pose in steps:
            before = body_samples(tmp_path)
            fastrak.pose[station] = pose
            show.until(lambda: body_samples(tmp_path) > before + int(1.5 * PER_SECOND), what=f"station {station} {pose}")
        assert show.ctrl_c() == 0, "\n".join(show.err[-20:])
    take = read_take(tmp_path / "show.mcap")
    up2 = first_time(take, "s2.y", lambda v: v > 1.7)
    s2 = sorted((ns, s["value"]) for ns, b in take["samples"]["body"] for s in b if s["channel"] == "s2.y")
    down2 = next(ns for ns, v in s2 if ns > up2 and v < 1.2)
    up3 = first_time(take, "s3.y", lambda v: v > 1.7)
    out3 = first_time(take, "s3.x", lambda v: v < -0.7)
    s3 = sorted((ns, s["value"]) for ns, b in take["samples"]["body"] for s in b if s["channel"] == "s3.x")
    back3 = next(ns for ns, v in s3 if ns > out3 and v > -0.3)
    turned = first_time(take, "s1.qz", lambda v: v > 0.2)
    settle = 500_000_000  # the mapping's one-euro filters: half a second to follow a step

    def during(name, start, end):
        t, w = weights_of(take, name)
        return w[(t >= start + settle) & (t < end)]

    def before(name, end):
        t, w = weights_of(take, name)
        return w[t < end]

    for name in ("arm_wave_l", "arm_wave_r", "arm_point_l", "arm_point_r", "head_turn_l"):
        assert np.abs(before(name, up2)).max() < 0.05, f"{name} moved before any station did"
    assert during("arm_wave_l", up2, down2).min() > 0.9                   # station 2 up: the left arm waves
    assert np.abs(during("arm_wave_r", up2, down2)).max() < 0.05          # ... the right one does not
    assert during("arm_wave_r", up3, out3).min() > 0.9                    # station 3 up: the right arm waves
    assert np.abs(during("arm_wave_l", up3, out3)).max() < 0.05
    assert during("arm_point_r", out3, back3).min() > 0.9                 # station 3 out: it points
    assert np.abs(during("arm_point_l", out3, back3)).max() < 0.05
    assert np.abs(during("head_turn_l", up2, turned)).max() < 0.05        # the wrists leave the head alone
    assert during("head_turn_l", turned, take["frames"][-1][0] + 1).max() > 0.6  # station 1: 30 degrees


def test_with_no_devices_the_simulated_body_performer_moves_the_arms_a_little(tmp_path):
    """Catches a simulated body tracker (the mapping's sim://tracker) without wrist stations: `mimesys
    perform frog` with no devices moves the head and, now, each arm's gestures a little (never all the
    way: the simulated wrists stay near the performer's sides)."""
    argv = mimesys() + ["perform", "frog", "--duration", "10", "--output", "null://", "--record", "show.mcap"]
    with Perform(argv, tmp_path) as show:
        assert show.wait(240) == 0, "\n".join(show.err[-20:])
    take = read_take(tmp_path / "show.mcap")
    channels = {s["channel"] for _, b in take["samples"]["body"] for s in b}
    assert {f"s{n}.{c}" for n in (1, 2, 3) for c in ("x", "y", "z", "qw")} <= channels
    for side in ("l", "r"):
        moved = {n: np.ptp(weights_of(take, f"{n}_{side}")[1]) for n in ("arm_wave", "arm_point", "palm_open",
                                                                        "hand_shrug", "thumbs_up")}
        assert all(v > 0.05 for v in moved.values()), moved  # each wrist channel swings every 2-5 s
        assert max(weights_of(take, f"{n}_{side}")[1].max() for n in moved) < 0.9, moved
