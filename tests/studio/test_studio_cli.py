"""`mimesys evolve RIG` without --auto: clear one-line errors before any window, and the bench's JSON."""

from __future__ import annotations

import pytest

from runtime.cli import main


def test_without_a_display_the_studio_says_so_in_one_line(head_rig, monkeypatch, capsys):
    """Bug caught: a traceback (or a hang) where a person without a display runs the studio."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["evolve", str(head_rig)]) == 2
    err = capsys.readouterr().err.strip()
    assert "needs a display" in err and "--auto" in err and len(err.splitlines()) == 1


def test_a_bad_script_fails_before_a_window_opens(head_rig, tmp_path, monkeypatch, capsys):
    """Bug caught: a script error found only after the studio had opened (and loaded the rig)."""
    monkeypatch.setenv("DISPLAY", ":12345")  # no such display: reaching the window would fail differently
    script = tmp_path / "s.jsonl"
    script.write_text('{"click": "op.random"}\n{"click": }\n')
    assert main(["evolve", str(head_rig), "--script", str(script)]) == 2
    err = capsys.readouterr().err.strip()
    assert f"{script}:2: not a JSON object" in err and len(err.splitlines()) == 1


def test_auto_still_needs_its_arguments(head_rig, capsys):
    """Bug caught: --auto routed to the studio (the batch mode must stay as it was)."""
    assert main(["evolve", str(head_rig), "--auto", "--target", "x.obj"]) == 2
    assert "--auto needs --line" in capsys.readouterr().err


@pytest.mark.gl
@pytest.mark.slow
def test_bench_studio_reports_the_figures_the_issue_asks_for(head_rig, head_mesh, capsys):
    """Bug caught: bench keys renamed or missing (the note and CI read generation_ms and ui_frame_ms), or
    figures that do not describe the run: counts other than the generations timed (all of them, the
    alternative's on the first three), percentiles out of order, the rig's figures not the rig's."""
    assert main(["bench", "studio", str(head_rig), "--generations", "4", "--ui-seconds", "0", "--json"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    counts = {"generation_ms": 4, "generation_cpu_ms": 4, "material_ms": 4, "blender_generation_ms": 3,
              "flipbook_fill_ms": 3, "floor_ms": 4, "thumbnails_full_draw_ms": 4}
    for key, n in counts.items():
        assert set(out[key]) == {"p50", "p99", "n"} and out[key]["n"] == n, (key, out[key])
        assert 0 < out[key]["p50"] <= out[key]["p99"], (key, out[key])
    assert out["generations"] == 4
    assert out["ratio_to_floor"] == pytest.approx(out["generation_ms"]["p50"] / out["floor_ms"]["p50"], abs=0.01)
    assert (out["rig"], out["vertices"], out["faces"]) == ("head", head_mesh.n_vertices, head_mesh.n_faces)
    assert out["line"] == "mouth" and out["cells"] == 9 and 0 < out["support"] <= head_mesh.n_vertices
    assert 0 < out["faces_drawn_mean"] <= 1  # a share of the mesh's faces
    assert out["ui_frame_ms"] is None and out["ui_skipped"] == "--ui-seconds 0"
    parts = out["generation_breakdown_ms_p50"]
    assert set(parts) == {"operator_ms", "commit_ms", "material_ms", "thumbnails_ms"}
    # each part is timed inside its generation: no part's median above the generation's (0.01 ms rounding)
    assert all(0 <= v <= out["generation_ms"]["p50"] + 0.05 for v in parts.values()), parts


@pytest.mark.gl
@pytest.mark.slow
def test_bench_studio_takes_any_rig_and_reports_the_frogs_keys(tmp_path, capsys):
    """Bug caught (issue 20): bench studio failing on a production head of several pieces without lines, or
    on one whose pieces are bound (``[[attach]]``: `evolution.multipiece`), or reporting other keys there
    than on the Frog (the note compares them); the rig's own rig.toml edited by the bench's line."""
    import json

    from evolution.multipiece import make_multipiece_head
    from tests.piecehead import write_piece_rig

    rig = write_piece_rig(tmp_path / "head", {})  # no lines: the bench traces one across the skin
    bound = make_multipiece_head(tmp_path / "bound")  # lines and [[attach]]: the bench takes its first line
    before = (rig / "rig.toml").read_bytes()
    results = {}
    for name, spec in (("head", rig), ("bound", bound), ("frog", "frog")):
        assert main(["bench", "studio", str(spec), "--generations", "2", "--ui-seconds", "0", "--json"]) == 0
        results[name] = json.loads(capsys.readouterr().out)
    head, frog, bound_out = results["head"], results["frog"], results["bound"]
    from evolution.studio.bench import KEYS

    assert list(head) == list(frog) == list(bound_out) == list(KEYS)  # every key, None where not measured (the UI)
    assert head["pieces"] == 6 and frog["pieces"] >= 1 and head["bench_line"] is True and frog["bench_line"] is False
    assert bound_out["pieces"] == 9 and bound_out["bench_line"] is False and bound_out["line"] == "lid_upper_l"
    for out in (head, frog, bound_out):
        assert out["generation_ms"]["n"] == 2 and 0 < out["support"] <= out["vertices"]
        assert all(out[k] is not None for k in ("material_ms", "flipbook_fill_ms", "faces_drawn_mean", "renderer"))
    assert (rig / "rig.toml").read_bytes() == before and sorted(p.name for p in rig.iterdir()) == ["head.obj", "rig.toml"]
