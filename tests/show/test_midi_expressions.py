"""Expressions on a real MIDI desk (a JACK port): the recorded envelopes match their closed forms."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tests.devices.conftest import jack  # noqa: F401  (the JACK server fixture)

pytestmark = pytest.mark.devices

MAPPING = """
[devices]
desk = "midi://mimesys-expr-desk"

[[expression]]
name = "happy"
weights = {{ m0 = 0.8, m1 = 0.4 }}
trigger = "desk.note.1.36"
attack = {A}
release = {R}

[[expression]]
name = "sad"
weights = {{ m2 = 1.0 }}
trigger = "desk.note.10.38"
kind = "timed"
attack = 0.1
hold = 0.2
release = 0.2
"""


def envelope(t, t_on, t_off, A, R):
    """Momentary: linear rise over A, linear fall over R from the level at t_off (0 before t_on)."""
    rise = lambda x: min(1.0, max(0.0, (x - t_on) / A))  # noqa: E731
    if t < t_on:
        return 0.0
    if t_off is None or t < t_off:
        return rise(t)
    return rise(t_off) * max(0.0, 1.0 - (t - t_off) / R)


def test_notes_on_a_jack_desk_fire_envelopes_recorded_as_their_closed_forms(jack, tmp_path):  # noqa: F811
    """Catches: note velocity not scaling the expression, envelopes timed by frames instead of the notes'
    arrival, a MIDI channel ignored (note 38 on channel 10 is a different pad), or recorded weights that
    differ from the blended ones."""
    mido = jack
    from runtime.show.loop import Show
    from runtime.show.mapping import parse_mapping
    from runtime.show.takes import read_show_take, recorded_weights
    from tests.helpers import random_library, sphere

    A, R = 0.3, 0.4
    mesh = sphere(2, colors=False)
    lib = random_library(mesh, n_motions=3, seed=1, normals=False)
    m = parse_mapping(MAPPING.format(A=A, R=R), lib.names, clamps=[(0.0, 1.0)] * 3)
    take = tmp_path / "desk.mcap"
    port = mido.open_output("mimesys-expr-desk", virtual=True)
    try:
        show = Show(mesh, lib, m, inputs=m.devices, outputs=[], fps=30, record=str(take), live_line=False)
        show.start()
        deadline = time.monotonic() + 10
        while show.devices[0].state.value != "live" and time.monotonic() < deadline:
            time.sleep(0.05)

        def play():
            time.sleep(0.3)
            port.send(mido.Message("note_on", note=36, velocity=100))
            port.send(mido.Message("note_on", channel=0, note=38, velocity=127))  # channel 1: not "sad"
            time.sleep(0.5)
            port.send(mido.Message("note_off", note=36, velocity=0))
            port.send(mido.Message("note_on", channel=9, note=38, velocity=90))
            time.sleep(0.05)
            port.send(mido.Message("note_off", channel=9, note=38, velocity=0))

        import threading

        th = threading.Thread(target=play)
        th.start()
        show.run(2.0)
        th.join()
        show.close()
    finally:
        port.close()
    st = read_show_take(str(take))
    notes = [(s.host_ns, s.channel, s.value) for b in st.take.batches if b.alias == "desk" for s in b.samples]
    on36 = next(t for t, c, v in notes if c == "note.1.36" and v > 0)
    off36 = next(t for t, c, v in notes if c == "note.1.36" and v == 0 and t > on36)
    on38 = next(t for t, c, v in notes if c == "note.10.38" and v > 0)
    vel36 = next(v for t, c, v in notes if c == "note.1.36" and v > 0)
    assert vel36 == pytest.approx(100 / 127)
    w = recorded_weights(st, lib.names)
    t0 = st.frame_ns[0]
    sec = lambda ns: (ns - t0) / 1e9  # noqa: E731  (int ns differences first: wall-clock ns overflow float precision)
    ts = st.frame_ns
    happy = np.array([vel36 * envelope(sec(t), sec(on36), sec(off36), A, R) for t in ts])
    np.testing.assert_allclose(w[:, 0], 0.8 * happy, atol=1e-9)
    np.testing.assert_allclose(w[:, 1], 0.4 * happy, atol=1e-9)
    sad = np.array([(90 / 127) * envelope(sec(t), sec(on38), sec(on38) + 0.3, 0.1, 0.2) for t in ts])
    np.testing.assert_allclose(w[:, 2], sad, atol=1e-9)            # timed: holds after the pad is let go
    assert w[:, 0].max() > 0.5 and w[:, 2].max() > 0.6
