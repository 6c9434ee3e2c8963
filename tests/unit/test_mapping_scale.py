"""The array evaluator at scale: same weights as a per-motion loop, deterministic replays, 500 motions."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from devices.base import ChannelStore, Sample
from runtime.show.mapping import parse_mapping
from runtime.show.mapping_bench import LoopState, bench, main, synthetic_mapping, synthetic_snapshots

DEVICES = ('[devices]\na = "osc://127.0.0.1:9000"\nb = "vmc://127.0.0.1:39539"\n'
           'c = "serial:///dev/ttyS0?protocol=fastrak"\n')
CHANNELS = {"a": ["x", "y", "v"], "b": ["jawOpen", "Head.qx", "Head.qy", "Head.qz", "Head.qw"],
            "c": ["s1.qw", "s1.qx", "s1.qy", "s1.qz"]}
INPUTS = ["a.x", "max(a.x, b.jawOpen)", "fresh(b.jawOpen, a.y)", "mix(a.x, a.y, b.jawOpen)", "a.x / a.y",
          "clamp(a.x - a.y, 0, 1) * 2", "b.Head.yaw / 90", "c.s1.pitch / 45 + 0.5", "-a.v.1 + abs(a.y)",
          "min(fresh(c.s1.roll, 0), a.x) + 0.1", "b.mouthSmile_L + 0.25", "0.5", "fresh(0.3, a.x)",
          "fresh(fresh(a.x, b.jawOpen), c.s1.qw)"]
entry = st.fixed_dictionaries({
    "input": st.sampled_from(INPUTS),
    "range": st.sampled_from([None, (0.0, 1.0), (0.9, 0.1), (-1.0, 2.0)]),
    "curve": st.sampled_from([None, "linear", "smoothstep", "gamma:1.7", "gamma:0.4", "points:0,0;0.3,0.6;1,1"]),
    "deadzone": st.sampled_from([None, 0.0, 0.15]),
    "gain": st.sampled_from([None, 1.3, -0.5]),
    "filter": st.sampled_from([None, "none", "ema:alpha=0.3", "one_euro", "one_euro:min_cutoff=0.5,beta=4"]),
    "clamp": st.sampled_from([None, (-1.0, 1.0), (0.1, 0.8)]),
    "release": st.sampled_from([None, 0.0, 0.05, 0.3]),
    "on_loss": st.sampled_from([None, "release", "hold"]),
})


def mapping_text(entries: list[dict]) -> str:
    out = DEVICES
    for i, e in enumerate(entries):
        out += f'[[motion]]\nname = "m{i}"\ninput = "{e["input"]}"\n'
        for key in ("range", "clamp"):
            if e[key] is not None:
                out += f"{key} = [{e[key][0]}, {e[key][1]}]\n"
        for key in ("curve", "filter", "on_loss"):
            if e[key] is not None:
                out += f'{key} = "{e[key]}"\n'
        for key in ("deadzone", "gain", "release"):
            if e[key] is not None:
                out += f"{key} = {e[key]}\n"
    return out


events = st.lists(st.tuples(st.integers(0, 2), st.integers(0, 4), st.floats(-1.5, 1.5), st.integers(0, 3)),
                  min_size=1, max_size=80)


def play(text: str, n: int, evs: list, seed: int):
    """Drive both MappingState paths and LoopState with the same samples, losses and frames; yield the weights."""
    m = parse_mapping(text, [f"m{i}" for i in range(n)] + ["jawOpen"], clamps=[(-1.0, 1.5)] * n + [(0.0, 1.0)])
    vec, num, loop = m.state(use_numba=True), m.state(use_numba=False), LoopState(m)
    now = [0]
    store = ChannelStore(clock=lambda: now[0])
    store.set_stale_after("a", 0.05)
    store.set_stale_after("b", None)
    store.set_stale_after("c", 0.02)
    rng = np.random.default_rng(seed)
    t = 0
    for dev, ch, value, what in evs:
        alias = "abc"[dev]
        names = CHANNELS[alias]
        t += int(rng.integers(1, 30)) * 1_000_000
        if what == 0:
            store.set_lost(alias, not store.snapshot()._lost.__contains__(alias))
        elif what == 3 and alias == "a":
            store.update("a", [Sample("v", (value, -value), t - 500_000)])
        else:
            v = math.nan if value > 1.45 else value
            store.update(alias, [Sample(names[ch % len(names)], v, t - int(rng.integers(0, 900_000)))])
        now[0] = t
        snap = store.snapshot()
        w_vec, w_num = vec.evaluate(snap), num.evaluate(snap)
        assert w_vec == pytest.approx(w_num, abs=1e-12, rel=1e-12)
        assert vec.nonfinite == num.nonfinite
        assert np.allclose(vec.inputs, num.inputs, rtol=1e-12, atol=1e-12, equal_nan=True)  # libm vs numpy: ulps
        yield w_vec, loop.evaluate(snap)


_PLAIN = {"input": "a.x", **{k: None for k in ("range", "curve", "deadzone", "gain", "filter", "clamp", "release",
                                               "on_loss")}}


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(entry, min_size=1, max_size=8), events, st.integers(0, 1000))
# a bone that sent qy alone (the array program took a quaternion without qx for none), a station that sent
# qx = 0 alone (the loop took one without qw for none, then four zeros for a NaN): found by hypothesis
@example([_PLAIN] * 4 + [dict(_PLAIN, input="b.Head.yaw / 90")], [(1, 2, 1.0, 1)], 0)
@example([_PLAIN] * 7 + [dict(_PLAIN, input="min(fresh(c.s1.roll, 0), a.x) + 0.1")], [(2, 1, 0.0, 1)], 0)
def test_array_program_matches_the_per_motion_loop(entries, evs, seed):
    """Catches the vectorised pipeline disagreeing with a plain per-motion reading of the same rules
    (update masks, fresh switches, easing, NaN holds, tuple components, angles of quaternions that
    arrive a component at a time) on random shows."""
    for w_vec, w_loop in play(mapping_text(entries), len(entries), evs, seed):
        assert np.isfinite(w_vec).all()
        assert w_vec == pytest.approx(w_loop, abs=1e-9, rel=1e-9)


@pytest.mark.parametrize("use_numba", [True, False], ids=["numba", "numpy"])
def test_five_hundred_motions_match_the_loop_and_survive_a_lost_device(use_numba):
    """Catches index mix-ups that only show with many entries and shared sub-expressions."""
    text, names, clamps = synthetic_mapping(500)
    m = parse_mapping(text, names, clamps=clamps)
    assert len(m.motion_names) == 500 and m.state().driven.all()
    vec, loop = m.state(use_numba=use_numba), LoopState(m)
    snaps = synthetic_snapshots(40, seed=5)
    for k, snap in enumerate(snaps):
        if k >= 20:  # the face tracker loses the face: every face-only entry releases
            snap = type(snap)(snap.values, snap.seq, snap.taken_ns, snap._device_last, snap._stale_after,
                              frozenset({"face"}))
        w = vec.evaluate(snap)
        assert np.isfinite(w).all()
        assert w == pytest.approx(loop.evaluate(snap), abs=1e-12)
    face_only = [e.motion for e in m.entries if {c.split(".")[0] for c in e.refs} == {"face"}]
    assert len(face_only) == 52 + 44 and np.allclose(w[face_only], 0.0)  # 0.5 s after the loss: all at rest


@pytest.mark.parametrize("use_numba", [True, False], ids=["numba", "numpy"])
def test_replay_on_a_virtual_clock_gives_identical_weights(use_numba):
    """Catches anything read from the wall clock, or state that depends on how the store was filled."""
    text, names, clamps = synthetic_mapping(120)
    m = parse_mapping(text, names, clamps=clamps)
    rng = np.random.default_rng(2)
    log = []  # (host_ns, alias, channel, value): what a take records
    for k in range(400):
        t = k * 4_000_000 + int(rng.integers(0, 3_000_000))
        alias = ["face", "glove", "desk"][k % 3]
        chan = {"face": "jawOpen", "glove": "thumb_near", "desk": "cc.0.3"}[alias]
        log.append((t, alias, chan, float(rng.random())))
    frames = [k * 16_666_667 for k in range(1, 95)]
    live = m.state(use_numba=use_numba)
    now = [0]
    store = ChannelStore(clock=lambda: now[0])
    for a in m.devices:
        store.set_stale_after(a, 0.1)
    got_live, i = [], 0
    for f in frames:  # live: samples arrive in time, frames sample the store
        while i < len(log) and log[i][0] <= f:
            store.update(log[i][1], [Sample(log[i][2], log[i][3], log[i][0])])
            i += 1
        now[0] = f
        got_live.append(live.evaluate(store.snapshot()))
    for state in (m.state(use_numba=use_numba), live):  # a replay: a fresh store per frame from the log, and a reset state
        state.reset()
        out = []
        for f in frames:
            vstore = ChannelStore(clock=lambda f=f: f)
            for a in m.devices:
                vstore.set_stale_after(a, 0.1)
            for t, alias, chan, v in log:
                if t <= f:
                    vstore.update(alias, [Sample(chan, v, t)])
            out.append(state.evaluate(vstore.snapshot()))
        assert np.array_equal(np.array(out), np.array(got_live))


def test_bench_reports_both_evaluators(capsys):
    """Catches the bench losing its side-by-side alternative or its JSON keys (the lead reports them)."""
    res = bench(30, frames=20)
    assert set(res) == {"motions", "entries", "channels", "compiled", "vector_us", "vector_cpu_us", "numpy_us",
                        "numpy_cpu_us", "loop_us", "loop_cpu_us", "loop_over_vector"}
    assert res["motions"] == 30 and res["compiled"] and min(res["vector_us"], res["numpy_us"], res["loop_us"]) > 0
    main(["--motions", "12", "--frames", "15"])
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"motions_12"} and out["motions_12"]["entries"] == 12
