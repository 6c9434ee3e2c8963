"""Takes of a show: perform --record, then render TAKE.mcap re-maps them exactly, deterministically."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from tests.helpers import random_library, sphere

pytest.importorskip("mcap")

from runtime.show.loop import Show  # noqa: E402
from runtime.show.mapping import parse_mapping  # noqa: E402
from runtime.show.takes import (SHOW_TOPIC, WEIGHTS_TOPIC, read_show_take, recorded_weights,  # noqa: E402
                                replay_weights)

MAPPING = """
[devices]
glove = "sim://glove?seed=3&rate=240"
face = "sim://face?seed=5&rate=60"

[[motion]]
name = "m0"
input = "glove.thumb"
range = [0.1, 0.9]
curve = "smoothstep"
filter = "one_euro:min_cutoff=1.0,beta=0.05"

[[motion]]
name = "m1"
input = "max(glove.index, face.jawOpen)"
filter = "ema:alpha=0.3"

[[motion]]
name = "m2"
input = "fresh(face.mouthSmileLeft, glove.middle) * 1.2"
curve = "gamma:1.6"
"""


def _perform(tmp_path, seconds=1.5, mapping=MAPPING):
    mesh = sphere(2, colors=False)
    lib = random_library(mesh, n_motions=4, seed=2, normals=False)
    m = parse_mapping(mapping, lib.names)
    take = tmp_path / "show.mcap"
    show = Show(mesh, lib, m, inputs=m.devices, outputs=[], fps=30, record=str(take), live_line=False)
    live = []
    show.on_frame.append(lambda f: live.append(f.weights.copy()))
    show.start().run(seconds)
    show.close()
    return mesh, lib, m, take, np.array(live)


def test_recorded_frames_are_strict_json_with_the_live_weights(tmp_path):
    """Catches: NaN/Infinity or truncated floats in the weights topic (strict JSON readers such as
    Foxglove reject the take), frames missing from the take, or weights recorded other than blended."""
    _, lib, _, take, live = _perform(tmp_path)
    st = read_show_take(str(take))

    def strict(text):
        return json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))

    frames = [strict(d) for _, d in st.take.topics[WEIGHTS_TOPIC]]
    assert len(frames) == len(live) > 30
    assert [f["frame"] for f in frames] == sorted(f["frame"] for f in frames)
    np.testing.assert_array_equal(recorded_weights(st, lib.names), live)  # exact: repr floats round-trip
    info = strict(st.take.topics[SHOW_TOPIC][0][1])
    assert info["motions"] == lib.names and info["fps"] == 30.0 and "[[motion]]" in info["mapping"]
    assert set(st.take.devices) == {"glove", "face"}


def test_replayed_take_remaps_to_the_recorded_weights(tmp_path):
    """Catches: a replay whose frames see other samples than the live frames did (off-by-one in time,
    samples logged at arrival instead of at their store stamp), filters stepped per frame instead of
    per sample time, or fresh() judged without the recorded device state."""
    _, lib, m, take, live = _perform(tmp_path)
    from runtime.show.pipeline import WeightPipeline

    st = read_show_take(str(take))
    clamps = [mo.clamp for mo in lib]
    again = replay_weights(st, WeightPipeline(m, lib.names, clamps), st.frame_ns)
    assert np.abs(live).max() > 0.05 and np.ptp(live[:, 0]) > 0.01  # the motions moved
    np.testing.assert_allclose(again, live, atol=1e-6, rtol=0)
    twice = replay_weights(st, WeightPipeline(m, lib.names, clamps), st.frame_ns)
    assert hashlib.sha256(again.tobytes()).digest() == hashlib.sha256(twice.tobytes()).digest()


def test_a_take_with_a_hot_reloaded_mapping_replays_with_each_mapping_in_its_time(tmp_path):
    """Catches: a replay that re-maps a whole take with its first mapping when the show swapped in an
    edited one mid-take (the re-render then differs from the show after the edit)."""
    from runtime.rig import load_rig
    from runtime.show.takes import take_timeline
    from tests.show.rig_dirs import make_rig

    text = MAPPING.replace('[[motion]]\nname = "m0"', '[[motion]]\nname = "m3"\ninput = "glove.ring"\n\n'
                                                    '[[motion]]\nname = "m0"')
    rig = load_rig(str(make_rig(tmp_path / "rig", n_motions=6, mapping=text)))
    names = rig.library.names
    clamps = [m.clamp for m in rig.library]
    edited = parse_mapping(text.replace('input = "glove.ring"', 'input = "1 - glove.ring"'), names,
                           source="edited.toml", clamps=clamps)
    take = tmp_path / "reload.mcap"
    show = Show(rig.mesh, rig.library, parse_mapping(text, names, clamps=clamps), inputs=parse_mapping(
        text, names).devices, outputs=[], fps=30, record=str(take), live_line=False)
    live = []

    def on_frame(f):
        live.append(f.weights.copy())
        if len(live) == 20:
            show.commands.put(("mapping", edited))

    show.on_frame.append(on_frame)
    show.start().run(1.5)
    show.close()
    live = np.array(live)
    tl = take_timeline(rig, str(take))
    np.testing.assert_allclose(tl.weights, live, atol=1e-6, rtol=0)
    first_only = take_timeline(rig, str(take), mapping_path=str(rig.file("mapping")))
    k3 = names.index("m3")
    assert np.abs(first_only.weights[:20] - live[:20]).max() < 1e-6      # the same before the edit
    assert np.abs(first_only.weights[25:, k3] - live[25:, k3]).max() > 0.05  # and the edit mattered


def test_a_take_re_renders_when_its_devices_came_from_the_command_line(tmp_path):
    """Catches: the recorded mapping re-parsed without the show's --input aliases, so a mapping whose
    devices were all given on the command line could not render its own take ("unknown device")."""
    from runtime.rig import load_rig
    from runtime.show.takes import take_timeline
    from tests.show.rig_dirs import make_rig

    text = '[[motion]]\nname = "m0"\ninput = "glove.thumb"\n'  # no [devices]: the user passes --input
    rig = load_rig(str(make_rig(tmp_path / "rig", n_motions=6, mapping=text)))
    names, clamps = rig.library.names, [m.clamp for m in rig.library]
    inputs = {"glove": "sim://glove?seed=3&rate=240"}
    m = parse_mapping(text, names, aliases=inputs, clamps=clamps)
    take = tmp_path / "cli.mcap"
    show = Show(rig.mesh, rig.library, m, inputs=m.devices, outputs=[], fps=30, record=str(take), live_line=False)
    live = []
    show.on_frame.append(lambda f: live.append(f.weights.copy()))
    show.start().run(1.0)
    show.close()
    tl = take_timeline(rig, str(take))
    np.testing.assert_allclose(tl.weights, np.array(live), atol=1e-6, rtol=0)
    assert np.ptp(tl.weights[:, 0]) > 0.01
