"""A show flooded with distinct channel names over real UDP (OSC addresses and VMC blend-shape names,
sent once, then silence): the limit holds, the refusals are counted and visible, the unread names are
retired, the mapped channels are untouched."""

from __future__ import annotations

import logging
import socket
import threading
import time

import pytest

from tests.helpers import random_library, sphere

from devices import oscwire
from runtime.show.loop import Show
from runtime.show.mapping import parse_mapping

LIMIT = 64
FLOOD = 1000


def _wait(cond, timeout=30.0, what=""):
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


@pytest.mark.devices
def test_a_flood_of_names_is_bounded_counted_retired_and_leaves_the_mapping_alone(caplog):
    """Catches: a show that holds every name a sender invents, refusals that are not counted or that
    fill the log, flooded names held for ever, or a flood that takes a mapped channel's value or
    stamp away (retired, refused because the device was full, or overwritten)."""
    mesh = sphere(2, colors=False)
    lib = random_library(mesh, n_motions=2, seed=1, normals=False)
    text = (f'[devices]\nface = "vmc://127.0.0.1:0?max_channels={LIMIT}&stale=60"\n'
            f'cue = "osc://127.0.0.1:0?max_channels={LIMIT}&stale=60"\n'
            '[[motion]]\nname = "m0"\ninput = "face.jawOpen"\nrelease = 0\n'
            '[[motion]]\nname = "m1"\ninput = "cue.fader"\nrelease = 0\n')
    mapping = parse_mapping(text, lib.names)
    show = Show(mesh, lib, mapping, inputs=mapping.devices, outputs=[], live_line=False, fps=60,
                retire_after=0.5, control="osc://127.0.0.1:0")
    frames = []
    show.on_frame.append(lambda f: frames.append(f))
    show.start()
    runner = threading.Thread(target=show.run, args=(120.0,), daemon=True)
    runner.start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        port = {d.alias: d.address[1] for d in show.devices}
        sock.sendto(oscwire.bundle([oscwire.message("/VMC/Ext/Blend/Val", "jawOpen", 0.7),
                                    oscwire.message("/VMC/Ext/Blend/Apply")]), ("127.0.0.1", port["face"]))
        sock.sendto(oscwire.message("/fader", 0.3), ("127.0.0.1", port["cue"]))
        _wait(lambda: frames and list(frames[-1].weights) == pytest.approx([0.7, 0.3]), what="the mapped values")
        before = {n: show.store.get(n) for n in ("face.jawOpen", "cue.fader")}
        with caplog.at_level(logging.WARNING, logger="mimesys.devices"):
            for start in range(0, FLOOD, 100):
                ids = range(start, start + 100)
                sock.sendto(oscwire.bundle([oscwire.message(f"/flood/n{i}", 0.5) for i in ids]),
                            ("127.0.0.1", port["cue"]))
                sock.sendto(oscwire.bundle([oscwire.message("/VMC/Ext/Blend/Val", f"Flood{i}", 0.5) for i in ids]
                                           + [oscwire.message("/VMC/Ext/Blend/Apply")]), ("127.0.0.1", port["face"]))
            devs = {d.alias: d for d in show.devices}
            # LIMIT names held per device: the mapped one and LIMIT - 1 of the flood; the rest refused
            _wait(lambda: all(d.counters.channels_refused == FLOOD - (LIMIT - 1) for d in devs.values()),
                  what="every flooded sample counted")
        lines = [r.getMessage() for r in caplog.records if "distinct channel names" in r.getMessage()]
        assert len(lines) == 2 and {ln.split(":")[0] for ln in lines} == {"face", "cue"}, lines
        _wait(lambda: show.public_state().get("channels", {}).get("cue", {}).get("refused") == FLOOD - (LIMIT - 1),
              what="the refusals in /mimesys/state")
        assert 1 <= show.public_state()["channels"]["face"]["held"] <= LIMIT
        # silence: the flooded names are retired, the mapped ones stay exactly as they were
        _wait(lambda: show.store.count("face") == 1 and show.store.count("cue") == 1, what="retirement")
        assert {n: show.store.get(n) for n in before} == before
        n = len(frames)
        _wait(lambda: len(frames) > n + 3, what="frames after the retirement")
        assert list(frames[-1].weights) == pytest.approx([0.7, 0.3])
        assert not frames[-1].snapshot.stale("face.jawOpen")
        assert show.store.retired == 2 * (LIMIT - 1)
    finally:
        sock.close()
        show.stop()
        runner.join(10)
        st = show.close()
    assert st.devices["cue"]["channels_refused"] == FLOOD - (LIMIT - 1)
    assert st.devices["face"]["channels"] == 1
