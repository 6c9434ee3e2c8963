"""An ARKit face sender over VMC drives the Frog with no mapping entry: its motions carry ARKit's names."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.slow, pytest.mark.devices]


def test_arkit_names_over_vmc_move_the_frog_without_a_mapping_entry(tmp_path, capsys, monkeypatch):
    """Catches Frog motions named off ARKit's 52 (a phone's face tracker would drive nothing without a
    hand-written mapping): python-osc's plain client sends all 52 shapes as VMC blend values to
    `mimesys perform frog` with a mapping of no [[motion]] entries, and at least 45 motions move."""
    pytest.importorskip("pythonosc")
    pytest.importorskip("mcap")
    from pythonosc.udp_client import SimpleUDPClient

    from devices.decoders.osc import ARKIT52
    from runtime.cli import main
    from runtime.rig import load_rig
    from runtime.show.takes import read_show_take, recorded_weights

    from tests.helpers import started_shows

    mapping = tmp_path / "face-only.toml"  # port 0: the show binds one, the phone sends there once it does
    mapping.write_text('[devices]\nface = "vmc://127.0.0.1:0"\n\n[auto]\nface = "arkit"\n', encoding="utf-8")
    take = tmp_path / "face.mcap"
    stop = threading.Event()
    shows = started_shows(monkeypatch)

    def phone():
        while not stop.is_set() and not (shows and shows[0].devices and shows[0].devices[0].address):
            time.sleep(0.01)
        if stop.is_set():
            return
        client = SimpleUDPClient("127.0.0.1", shows[0].devices[0].address[1])
        t0 = time.monotonic()
        while not stop.is_set():
            t = time.monotonic() - t0
            for k, name in enumerate(ARKIT52):  # each shape its own slow wave, 0..1
                client.send_message("/VMC/Ext/Blend/Val", [name, 0.5 + 0.5 * math.sin(2.0 * t + 0.7 * k)])
            client.send_message("/VMC/Ext/Blend/Apply", [])
            time.sleep(1 / 60)

    sender = threading.Thread(target=phone, daemon=True)
    sender.start()
    try:
        assert main(["perform", "frog", "--mapping", str(mapping), "--duration", "4", "--quiet", "--output",
                     "null://", "--record", str(take)]) == 0
    finally:
        stop.set()
        sender.join(timeout=5)
    rig = load_rig("frog")
    w = recorded_weights(read_show_take(str(take)), rig.library.names)
    moved = [n for k, n in enumerate(rig.library.names) if np.ptp(w[:, k]) > 0.1]
    print(f"{len(moved)} Frog motions followed the face: {', '.join(moved)}")
    assert len(moved) >= 45
    assert set(moved) <= set(ARKIT52)  # only the ARKit-named ones: nothing else is mapped
