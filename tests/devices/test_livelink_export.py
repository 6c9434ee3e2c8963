"""A phone's take recorded live exports one CSV row per phone frame, and round-trips through import."""

from __future__ import annotations

import csv
import json
import math
import socket

import pytest

from devices.decoders.livelink import CHANNELS, WIRE_NAMES
from tests.helpers import udp_port
from tests.procs import Lines, mimesys, poll, show_ports, stop, udp_rx_queue

pytestmark = [pytest.mark.devices, pytest.mark.slow]

N = 719                 # the frames of the take
BURST = 90              # datagrams sent back to back: the device drains them into one recorded batch
START = ((19 * 60 + 47) * 60 + 1) * 60


def frame_values(k: int) -> list[float]:
    return [round(0.5 + 0.45 * math.sin(0.05 * k + i), 6) for i in range(61)]


def read_rows(path) -> list[list[str]]:
    with open(path, newline="") as f:
        return list(csv.reader(f))


def test_a_live_phone_take_exports_one_row_per_frame_and_round_trips(tmp_path):
    """Catches: an export that writes one row per recorded batch (a batch holds every datagram the device
    read at once: 719 phone frames became 383 rows), rows at the batch's time instead of the packet's frame
    time, and an import -> export -> import that changes the frame count or the values."""
    from devices.livelinkcsv import export_csv, import_csv, parse_timecode
    from devices.sim.livelink import encode_packet
    from devices.take import read_take

    from tests.show.rig_dirs import make_rig

    rig = make_rig(tmp_path / "ball", mapping='[[motion]]\nname = "m0"\ninput = "face.jawOpen"\n')
    take = tmp_path / "live.mcap"
    stats = tmp_path / "stats.json"
    with udp_port() as (_, out):                                               # the weights: held, read by nobody
        proc = mimesys("perform", str(rig), "--input", "face=livelink://127.0.0.1:0?stale=30", "--output",
                       f"osc://127.0.0.1:{out}", "--record", str(take), "--stats", str(stats), "--fps", "60",
                       "--quiet")
        try:
            port = show_ports(Lines(proc.stderr), "face", timeout=120)["face"]  # the show runs, its phone port bound
            values = [frame_values(k) for k in range(N)]
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                for k0 in range(0, N, BURST):
                    for k in range(k0, min(N, k0 + BURST)):
                        s.sendto(encode_packet(values[k], START + k), ("127.0.0.1", port))
                    assert poll(lambda: udp_rx_queue(port) == 0, 10)         # read: the next burst is a new batch
        finally:
            assert stop(proc) == 0
    assert json.loads(stats.read_text())["devices"]["face"]["samples"] == N * 61
    recorded = read_take(str(take))
    batches = [b for b in recorded.batches if b.alias == "face"]
    assert len(batches) < N / 2                               # the test's premise: frames share batches

    r = export_csv(str(take), str(tmp_path / "a.csv"))
    rows = read_rows(tmp_path / "a.csv")
    assert rows[0][:2] == ["Timecode", "BlendShapeCount"] and rows[0][2:] == list(WIRE_NAMES)
    assert r["face_rows"] == N and r["lost_rows"] == 0 and len(rows) == N + 1
    for k, row in enumerate(rows[1:]):
        label, ff, sub = parse_timecode(row[0])
        assert label * 60 + ff == START + k and sub == 0.0           # the packet's frame time
        assert row[1] == "61"
        assert [float(x) for x in row[2:]] == pytest.approx(values[k], abs=1e-6)

    import_csv(str(tmp_path / "a.csv"), str(tmp_path / "b.mcap"))
    export_csv(str(tmp_path / "b.mcap"), str(tmp_path / "b.csv"))
    import_csv(str(tmp_path / "b.csv"), str(tmp_path / "c.mcap"))
    b, c = read_take(str(tmp_path / "b.mcap")), read_take(str(tmp_path / "c.mcap"))
    assert len(b.batches) == len(c.batches) == N
    for x, y in zip(b.batches, c.batches):
        assert x.log_ns == y.log_ns
        got = {s.channel: s.value for s in y.samples}
        want = {s.channel: s.value for s in x.samples}
        assert set(got) == set(want) == set(CHANNELS)
        assert max(abs(got[n] - want[n]) for n in got) <= 1e-6
