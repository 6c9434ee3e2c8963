"""`mimesys bench blend`: the dense alternative it times computes the shapes our kernel computes, its
timing helper reports the median of what it timed, and `--json` reports every case side by side with
figures consistent with each other and with the case (values are not timed here)."""

import json

import numpy as np
import pytest

from runtime.bench import blend as bench

KEYS = {"name", "vertices", "motions", "segments", "support", "active", "cpu_ms", "numpy_dense_ms",
        "gpu_ms", "frame_ms", "render_only_ms", "floor_ms", "ratio_to_floor", "backend", "renderer"}


def test_the_dense_alternative_computes_the_same_shapes():
    """Catches a comparison of unequal work: dense targets that miss segments, motions or vertices would
    time something cheaper (or dearer) than the blend they are set beside."""
    from runtime.blend import Blender
    from runtime.motion import segment_weights

    mesh = bench.sphere_mesh(600)
    lib = bench.synthetic_library(mesh, 6, 3)
    dense = bench.dense_targets(Blender(mesh, lib, backend="cpu").pack)
    assert dense.shape == (6 * 3, 3 * mesh.n_vertices)
    rng = np.random.default_rng(0)
    for w in (rng.uniform(-0.5, 1.5, 6), bench._weights(rng, 6, 0.15)):
        seg = np.concatenate([segment_weights(m.clamp_weight(x), m.segments) for m, x in zip(lib, w)])
        got = (seg @ dense.astype(np.float64)).reshape(-1, 3)
        np.testing.assert_allclose(got, lib.displacement(w), rtol=0, atol=1e-6)


def test_median_ms_is_the_median_of_the_runs_it_timed(monkeypatch):
    """Catches a timing helper that times the wrong span, a different number of runs, or the mean."""
    clock = [0.0]
    durations = [0.004, 0.001, 0.009, 0.002, 0.100]  # one outlier: the median ignores it
    calls = []
    monkeypatch.setattr(bench.time, "perf_counter", lambda: clock[0])

    def fn(arg):
        calls.append(arg)
        clock[0] += durations[len(calls) - 1]

    def prepare(i):
        clock[0] += 1.0  # preparing is not timed
        return i * 10

    assert bench._median_ms(fn, 5, prepare) == pytest.approx(4.0)
    assert calls == [0, 10, 20, 30, 40]


@pytest.mark.gl
def test_bench_blend_json_reports_each_case_side_by_side_and_consistently(monkeypatch, capsys):
    """Catches: a case missing or measured on another mesh than it names, the dense alternative or the
    frame figures missing beside ours, a frame figure without its floor (or the rig's frames without
    one at some size and anti-aliasing), ratios that are not the ratios of the figures, --reps ignored.
    The CLI as a user runs it, on two small spheres (the shipped cases time the same code, larger)."""
    from runtime.cli import main
    from runtime.rig import load_rig

    monkeypatch.setattr(bench, "CASES_QUICK", [(2000, 8, 1), (2000, 8, 4)])
    monkeypatch.setattr(bench, "FRAME_SIZES", [(160, 90), (320, 180)])  # two sizes, as shipped; small here
    timed = []
    median = bench._median_ms
    frames = bench.frame_timings
    monkeypatch.setattr(bench, "_median_ms", lambda fn, reps, prepare=None: timed.append(reps) or median(fn, reps, prepare))
    monkeypatch.setattr(bench, "frame_timings", lambda *a, reps: timed.append(reps) or frames(*a, reps=reps))
    assert main(["bench", "blend", "--quick", "--json", "--reps", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    frog = load_rig("frog")
    sphere = bench.sphere_mesh(2000).n_vertices
    want = {("sphere V=2000 K=8 S=1", a) for a in (1.0, 0.15)} | {("sphere V=2000 K=8 S=4", a) for a in (1.0, 0.15)} \
        | {("rig frog", a) for a in (1.0, 0.15)}
    assert sorted((c["name"], c["active"]) for c in out["cases"]) == sorted(want)
    for c in out["cases"]:
        assert KEYS <= set(c), KEYS - set(c)
        if c["name"] == "rig frog":
            assert (c["vertices"], c["motions"]) == (frog.mesh.n_vertices, len(frog.library))
            assert c["segments"] == max(m.segments for m in frog.library)
        else:
            assert (c["vertices"], c["motions"], c["segments"]) == (sphere, 8, int(c["name"][-1]))
            assert abs(c["support"] - 0.2) < 0.05
        assert c["cpu_vs_dense"] == round(c["cpu_ms"] / c["numpy_dense_ms"], 3)
        assert c["frame_vs_render"] == round(c["frame_ms"] / c["render_only_ms"], 3)
        assert c["ratio_to_floor"] == {k: round(c[k] / c["floor_ms"], 3) for k in ("frame_ms", "render_only_ms")}
        if c["name"] == "rig frog" and c["active"] == 1.0:
            rows = c["frames"]
            configs = {f["config"] for f in rows}
            assert configs - set(bench.FRAME_AA) <= {"live"}  # the show's default, if none of those
            assert sorted((f["size"], f["config"]) for f in rows) == sorted(
                (f"{w}x{h}", a) for w, h in bench.FRAME_SIZES for a in configs)
            for f in rows:
                assert f["ratio_to_floor"] == round(f["render_ms"] / f["floor_ms"], 3)
                assert (f["floor_render_size_ms"] is None) == ("supersampling" not in f["aa"])
            assert sum(f["live_default"] for f in rows) == len(bench.FRAME_SIZES)  # one per size, whichever
        else:
            assert "frames" not in c
        assert c["renderer"] == out["renderer"] and c["backend"] in ("cpu", "gpu")
        assert (c["gpu_ms"] is None) == ("gpu_note" in c) and (c["gpu_ms"] is None) != ("gpu_kernel" in c)
    assert set(timed) == {3} and len(timed) >= 4 * len(want)  # cpu, dense, normals, frames (and gpu): --reps runs each
