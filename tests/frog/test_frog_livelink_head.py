"""The Live Link Face app's head and eye angles move the Frog through its ARKit mapping (and VMC's still do)."""

from __future__ import annotations

import math
import shutil
import threading

import numpy as np
import pytest

from devices.sim.network import _Paced
from tests.helpers import udp_port
from tests.procs import Lines, mimesys, poll, show_ports, stop, udp_rx_queue

pytestmark = [pytest.mark.slow, pytest.mark.devices]


def perform_arkit(tmp_path, face_url: str, make_sender) -> dict:
    """Run `perform frog --mapping mapping-arkit.toml --input face=URL` (URL on port 0) as a process, start
    `make_sender(port)` (a paced simulator with `wait_done`) on the face port its start line says it bound,
    and return the recorded weights by motion name."""
    from runtime.rig import load_rig
    from runtime.show.takes import read_show_take, recorded_weights

    rig = load_rig("frog")
    mapping = tmp_path / "mapping-arkit.toml"
    shutil.copyfile(rig.directory / "mapping-arkit.toml", mapping)
    take = tmp_path / "take.mcap"
    with udp_port() as (_, out):  # the weights go to a port held here, read by nobody
        proc = mimesys("perform", "frog", "--mapping", str(mapping), "--input", f"face={face_url}", "--output",
                       f"osc://127.0.0.1:{out}", "--record", str(take), "--fps", "60", "--quiet", "--no-reload")
        try:
            port = show_ports(Lines(proc.stderr), "face")["face"]   # bound, and listening
            sender = make_sender(port)
            with sender.start():
                assert sender.wait_done(30)
            assert poll(lambda: udp_rx_queue(port) == 0, 10)
        finally:
            assert stop(proc) == 0
    w = recorded_weights(read_show_take(str(take)), rig.library.names)
    return {name: w[:, k] for k, name in enumerate(rig.library.names)}


def test_live_link_head_yaw_turns_the_frog_and_eye_angles_move_the_gaze(tmp_path):
    """Catches: Live Link's HeadYaw/HeadPitch/HeadRoll and eye angles decoded but read by no mapping (a
    +-0.3 rad HeadYaw left head_turn_l at 0), angles read in the wrong units (radians taken for degrees
    move nothing: 0.3 is inside the 4-degree dead band), and one turn moving both sides."""
    from devices.sim.livelink import LiveLinkPhone

    frames = ([{"headYaw": 0.3, "leftEyeYaw": 0.3}] * 40 + [{"headYaw": 0.0}] * 40
              + [{"headYaw": -0.3, "headPitch": 0.3}] * 40 + [{"headYaw": 0.0}] * 20)
    w = perform_arkit(tmp_path, "livelink://127.0.0.1:0?stale=30",
                      lambda port: LiveLinkPhone(f"127.0.0.1:{port}", rate=60, frames=frames))
    left, right = w["head_turn_l"], w["head_turn_r"]
    assert left.max() > 0.3 and right.max() > 0.3                # 0.3 rad = 17 degrees: about 0.43 of [4, 35]
    assert right[int(np.argmax(left))] < 0.01 and left[int(np.argmax(right))] < 0.01   # (a filter's tail)
    assert left.argmax() < right.argmax()                         # + yaw turns left, then - yaw right
    assert w["head_nod"].max() > 0.5                              # + pitch 0.3 rad: about 0.82 of [4, 20]
    assert w["eyeLookOutLeft"].max() > 0.45                        # 0.3 / 0.58 of the iris' travel
    assert w["eyeLookInLeft"].max() < 0.01


class VmcHead(_Paced):
    """A VMC sender's Head bone: Unity yaw -20 degrees (the head's left) for 60 frames, then +20 for 60."""

    def __init__(self, port: int) -> None:
        from pythonosc.udp_client import SimpleUDPClient

        super().__init__(60.0)
        self.client = SimpleUDPClient("127.0.0.1", port)
        self.done = threading.Event()

    def _frame(self, k: int, t: float) -> None:
        if k >= 120:
            self.done.set()
            self._stop.set()
            return
        a = math.radians(-20.0 if k < 60 else 20.0) / 2
        self.client.send_message("/VMC/Ext/Bone/Pos", ["Head", 0.0, 0.0, 0.0, 0.0, math.sin(a), 0.0, math.cos(a)])
        self.client.send_message("/VMC/Ext/Blend/Apply", [])

    def wait_done(self, timeout: float) -> bool:
        return self.done.wait(timeout)


def test_vmc_head_bone_still_turns_the_frog(tmp_path):
    """Catches the Live Link terms breaking the VMC head (an angle of a quaternion that never came read as
    NaN would hold every head entry at rest)."""
    pytest.importorskip("pythonosc")
    w = perform_arkit(tmp_path, "vmc://127.0.0.1:0", VmcHead)
    assert w["head_turn_l"].max() > 0.3 and w["head_turn_r"].max() > 0.3
    assert w["head_turn_l"].argmax() < w["head_turn_r"].argmax()
