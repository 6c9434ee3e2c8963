"""A mapping reload during a show goes on from the running state; an empty save is refused."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

pytest.importorskip("pythonosc")
pytest.importorskip("mcap")
from pythonosc.udp_client import SimpleUDPClient  # noqa: E402

from devices.base import ChannelStore, Sample  # noqa: E402
from runtime.show.loop import Show  # noqa: E402
from runtime.show.mapping import parse_mapping  # noqa: E402
from runtime.show.pipeline import WeightPipeline  # noqa: E402

MAPPING = """
[devices]
src = "loop://{name}?protocol=samples"

[[motion]]
name = "m0"
input = "src.a"
filter = "one_euro:min_cutoff=1.0,beta=0.5"

[[motion]]
name = "m1"
input = "src.b"

[[motion]]
name = "m2"
input = "src.b"
takeover = "soft"

[[expression]]
name = "smile"
weights = {{ m3 = 0.6 }}
trigger = "control"
kind = "latch"
attack = 3.0
release = 0.3
"""


def wait_for(pred, timeout=10.0, interval=0.02):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(interval)
    return bool(pred())


def test_a_comment_only_save_keeps_latched_expressions_overrides_takeovers_and_filters(tmp_path):
    """Catches: a reload that builds a fresh pipeline (a latched expression drops 0.7 -> 0 in one frame,
    a pending takeover jumps to the input, a One Euro filter restarts), an empty or truncated save
    swapped in silently (every motion gone), or a replay of the take that does not carry the state."""
    from devices.schemes.loop import _loops
    from runtime.rig import load_rig
    from runtime.show.takes import take_timeline
    from tests.show.rig_dirs import make_rig

    text = MAPPING.format(name="reload-keeps")
    rig = load_rig(str(make_rig(tmp_path / "rig", n_motions=4, mapping=text)))
    names, clamps = rig.library.names, [m.clamp for m in rig.library]
    path = str(rig.file("mapping"))

    def load(t):
        return parse_mapping(t, names, source=path, clamps=clamps)

    take = tmp_path / "show.mcap"
    show = Show(rig.mesh, rig.library, load(text), inputs=load(text).devices, outputs=[], fps=30, live_line=False,
                control="osc://127.0.0.1:0", mapping_path=path, mapping_loader=load, record=str(take))
    frames, pipes = [], []

    def on_frame(f):
        frames.append((f.snapshot, f.weights.copy()))
        pipes.append(show.pipeline)

    show.on_frame.append(on_frame)
    show.start()
    dev = _loops["reload-keeps"]
    stop = threading.Event()

    def performer():  # a moving input through the One Euro filter, all show long
        k = 0
        while not stop.wait(0.01):
            k += 1
            dev.push("a", 0.5 + 0.4 * np.sin(k / 15.0))
            dev.push("b", 0.3)

    threading.Thread(target=performer, daemon=True).start()
    runner = threading.Thread(target=show.run, daemon=True)
    runner.start()
    try:
        director = SimpleUDPClient(*show.control.address)
        assert wait_for(lambda: len(frames) > 10)
        director.send_message("/mimesys/expression/smile", 1.0)   # a latch: pressed ...
        director.send_message("/mimesys/motion/m1", 0.9)          # held
        director.send_message("/mimesys/motion/m2", 0.9)
        k2, k3 = names.index("m2"), names.index("m3")
        assert wait_for(lambda: abs(frames[-1][1][k2] - 0.9) < 1e-6)
        director.send_message("/mimesys/motion/m2", -1.0)         # handed back: waits for src.b to reach 0.9
        assert wait_for(lambda: frames[-1][1][k3] > 0.25)              # above m3's clamp floor (0.2)
        director.send_message("/mimesys/expression/smile", 0.0)   # ... and let go: it stays on, rising for 3 s
        assert wait_for(lambda: frames[-1][0].values["control.expression.smile"].value == 0.0)
        with open(path, "a", encoding="utf-8") as fh:
            fh.write("\n# the puppeteer's note: nothing else changed\n")
        first = pipes[-1]
        assert wait_for(lambda: pipes[-1] is not first), "the comment-only save was never reloaded"
        reload_at = next(i for i, p in enumerate(pipes) if p is not first)
        assert wait_for(lambda: len(frames) > reload_at + 15)
        open(path, "w").close()                                     # an empty (truncated) save
        assert wait_for(lambda: any("mapping not reloaded" in w for w in show.stats.warnings))
        n = len(frames)
        assert wait_for(lambda: len(frames) > n + 10), "the show stopped after the empty save"
    finally:
        stop.set()
        show.stop()
        runner.join(10)
        stats = show.close()
    assert pipes[-1] is pipes[reload_at]                          # the empty file was not swapped in
    assert any("no [[motion]] entries and no [[expression]]s" in w for w in stats.warnings)

    live = np.array([w for _, w in frames])
    reference = WeightPipeline(load(text), names, clamps)          # the same show with no reload at all
    expected = np.array([reference.evaluate(snap) for snap, _ in frames])
    at = live[reload_at]
    k0, k1 = names.index("m0"), names.index("m1")
    assert 0.25 < at[k3] < 0.6 and live[reload_at + 1, k3] > at[k3]  # mid-attack of the latched expression
    assert at[[k1, k2]] == pytest.approx([0.9, 0.9], abs=1e-6)      # an override and a pending takeover (float32)
    assert abs(live[reload_at + 1, k0] - live[reload_at - 1, k0]) > 1e-4  # the filter was moving
    np.testing.assert_allclose(live, expected, atol=1e-9, rtol=0)

    again = take_timeline(rig, str(take)).weights                   # the take replays the same, reload and all
    from runtime.show.takes import read_show_take

    slots = [f["frame"] for f in read_show_take(str(take)).frames]  # a render has every slot: the drawn ones
    assert len(again) == slots[-1] - slots[0] + 1 and len(slots) == len(live)
    np.testing.assert_allclose(again[[k - slots[0] for k in slots]], live, atol=1e-9, rtol=0)


def test_an_edited_entry_restarts_only_its_own_filter_by_name():
    """Catches: state carried by position instead of by name (an entry inserted above shifts every
    filter onto its neighbour), or a changed entry keeping a filter state of another input."""
    names = ["m0", "m1", "m2", "m3"]
    text = ('[devices]\nsrc = "loop://x?protocol=samples"\n'
            '[[motion]]\nname = "m1"\ninput = "src.a"\nfilter = "one_euro:min_cutoff=0.5,beta=0.1"\n'
            '[[motion]]\nname = "m2"\ninput = "src.b"\nfilter = "ema:alpha=0.2"\n')
    edited = ('[devices]\nsrc = "loop://x?protocol=samples"\n'
              '[[motion]]\nname = "m0"\ninput = "src.b"\n'                                   # new, above
              '[[motion]]\nname = "m1"\ninput = "src.a"\nfilter = "one_euro:min_cutoff=0.5,beta=0.1"\n'
              '[[motion]]\nname = "m2"\ninput = "src.b * 0.5"\nfilter = "ema:alpha=0.2"\n')  # edited
    now = [0]
    store = ChannelStore(clock=lambda: now[0], stamp=True)
    live = WeightPipeline(parse_mapping(text, names), names)
    ref = WeightPipeline(parse_mapping(text, names), names)
    out, want = [], []
    for k in range(120):
        now[0] = k * 10_000_000
        store.update("src", [Sample("a", 0.5 + 0.4 * np.sin(k / 7.0), 0), Sample("b", 0.2 + 0.001 * k, 0)])
        now[0] += 5_000_000
        if k == 60:
            new = WeightPipeline(parse_mapping(edited, names), names)
            assert new.carry(live) == ["m0", "m2"]       # m1 is unchanged: its filter goes on
            live = new
        snap = store.snapshot()
        out.append(live.evaluate(snap))
        want.append(ref.evaluate(snap))
    out, want = np.array(out), np.array(want)
    np.testing.assert_allclose(out[:, 1], want[:, 1], atol=1e-12, rtol=0)
    assert out[60, 2] == pytest.approx(0.5 * (0.2 + 0.06), abs=1e-12)  # restarted at the new input's value
    assert out[60, 0] == pytest.approx(0.2 + 0.06, abs=1e-12)
