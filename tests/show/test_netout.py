"""Weights sent on: vmc:// and osc:// outputs received by python-osc's own server (a foreign decoder)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from tests.helpers import random_library, sphere

pytest.importorskip("pythonosc")

from pythonosc.dispatcher import Dispatcher  # noqa: E402
from pythonosc.osc_server import BlockingOSCUDPServer  # noqa: E402

from runtime.show.loop import Show  # noqa: E402
from runtime.show.mapping import parse_mapping  # noqa: E402
from runtime.show.netout import MAX_DATAGRAM, open_weight_output  # noqa: E402


class Receiver:
    """python-osc's plain UDP server on 127.0.0.1, logging (address, args) in arrival order."""

    def __init__(self):
        self.log: list[tuple[str, tuple]] = []
        self.lock = threading.Lock()
        d = Dispatcher()
        d.set_default_handler(self._on)
        self.server = BlockingOSCUDPServer(("127.0.0.1", 0), d)
        self.port = self.server.server_address[1]
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def _on(self, address, *args):
        with self.lock:
            self.log.append((address, args))

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.server.shutdown()
        self.server.server_close()


def _library(n_motions: int):
    mesh = sphere(2, colors=False)
    return mesh, random_library(mesh, n_motions=n_motions, seed=3, normals=False)


def _loop_mapping(names, alias="src"):
    """Each motion k follows channel src.m<k> of an in-process loop:// device."""
    body = "".join(f'[[motion]]\nname = "{n}"\ninput = "{alias}.m{k}"\n\n' for k, n in enumerate(names))
    return f'[devices]\n{alias} = "loop://netout-{len(names)}?protocol=samples"\n\n' + body


def _frames(log):
    """Split a VMC log into frames at each Apply: [{name: value}], checking every Val precedes its Apply."""
    frames, cur = [], {}
    for address, args in log:
        if address == "/VMC/Ext/Blend/Val":
            cur[args[0]] = args[1]
        elif address == "/VMC/Ext/Blend/Apply":
            frames.append(cur)
            cur = {}
    return frames


@pytest.mark.parametrize("n_motions", [12, 400])
def test_vmc_output_sends_every_motion_before_each_apply(n_motions):
    """Catches: a Val missing from a frame (receivers then keep a stale value), an Apply sent before the
    last Val of a frame split over several datagrams (400 motions do not fit one), or values that are
    not the frame's weights."""
    import time

    from devices.schemes.loop import _loops

    mesh, library = _library(n_motions)
    names = library.names
    mapping = parse_mapping(_loop_mapping(names), names)
    with Receiver() as rx:
        show = Show(mesh, library, mapping, inputs=mapping.devices, outputs=[f"vmc://127.0.0.1:{rx.port}"],
                    fps=30, live_line=False)
        sent = []
        show.on_frame.append(lambda f: sent.append(np.float32(f.weights).copy()))
        show.start()
        dev = _loops[f"netout-{n_motions}"]
        for k in range(n_motions):
            dev.push(f"m{k}", (k + 1) / (n_motions + 1))
        deadline = time.monotonic() + 60
        while dev.queue.qsize() and time.monotonic() < deadline:  # the device thread took every push
            time.sleep(0.01)
        show.run(1.0)  # 30 slots; a loaded machine draws fewer (the last one after every push)
        show.close()

        def applies():
            with rx.lock:
                return sum(a == "/VMC/Ext/Blend/Apply" for a, _ in rx.log)

        while applies() < len(sent) and time.monotonic() < deadline:  # the datagrams on the loopback
            time.sleep(0.01)
    frames = _frames(rx.log)
    assert len(frames) == len(sent) >= 3
    for got, w in zip(frames, sent):
        assert set(got) == set(names)
        np.testing.assert_array_equal(np.float32([got[n] for n in names]), w)
    # the last frames carry the pushed values, read through the mapping, within each motion's clamp
    pushed = [(k + 1) / (n_motions + 1) for k in range(n_motions)]
    lo, hi = np.array([m.clamp for m in library]).T
    np.testing.assert_allclose([frames[-1][n] for n in names], np.clip(pushed, lo, hi), rtol=1e-6)
    assert any(a == "/VMC/Ext/OK" for a, _ in rx.log) and any(a == "/VMC/Ext/T" for a, _ in rx.log)
    if n_motions == 400:
        sender = open_weight_output("vmc://127.0.0.1:9", names)
        per_val = len(sender._prefixes[0]) + 8
        assert per_val * n_motions > MAX_DATAGRAM  # the split path really ran
        sender.close()


def test_osc_output_sends_changed_weights_and_frame_numbers():
    """Catches: an OSC output that resends nothing after the first frame (a receiver that joined late never
    learns a weight), or one that sends unchanged weights every frame (floods the network)."""
    mesh, library = _library(6)
    names = library.names
    with Receiver() as rx:
        sender = open_weight_output(f"osc://127.0.0.1:{rx.port}", names)
        w = np.zeros(6)
        sender.send_frame(0, 0.0, w)
        w[2] = 0.5
        sender.send_frame(1, 0.1, w)
        sender.send_frame(2, 0.2, w)
        sender.send_frame(3, 1.3, w)  # past the refresh interval: everything again
        sender.close()
        import time

        time.sleep(0.3)
    by_frame, cur = [], []
    for address, args in rx.log:
        if address == "/mimesys/frame":
            by_frame.append((args[0], cur))
            cur = []
        else:
            cur.append((address, args[0]))
    assert [i for i, _ in by_frame] == [0, 1, 2, 3]
    assert len(by_frame[0][1]) == 6
    assert by_frame[1][1] == [(f"/mimesys/weight/{names[2]}", 0.5)]
    assert by_frame[2][1] == []
    assert len(by_frame[3][1]) == 6


def test_weight_output_urls_are_checked():
    """Catches: a typo in an output URL silently sending nowhere."""
    with pytest.raises(ValueError, match="names no port"):
        open_weight_output("vmc://127.0.0.1", ["a"])
    with pytest.raises(ValueError, match="unknown option"):
        open_weight_output("osc://127.0.0.1:9000?rate=3", ["a"])
