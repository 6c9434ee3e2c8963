"""`mimesys bench gpu`: one JSON of the blend, latency and studio benchmarks on this machine's GL,
within its budget, a part that fails or overruns reported as such while the others still run."""

import json

import pytest

from runtime.bench import gpu

pytestmark = pytest.mark.gl


def test_a_failing_or_overrunning_part_is_reported_and_the_rest_still_runs(monkeypatch, capsys):
    """Catches: one broken benchmark losing the others' figures, a part let run past the budget
    (the command must end within it), exit 0 when a part has no result, a result that does not
    say which GL (software or not) it ran on."""
    from runtime.cli import main

    monkeypatch.setattr(gpu, "PARTS", [("blend", ["blend", "--no-such-option"], 0.2),
                                       ("latency", ["latency", "--json", "--seconds", "600", "--no-ndi"], 0.4),
                                       ("studio", ["studio", "--help"], 0.4)])
    assert main(["bench", "gpu", "--budget", "40"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["benchmark"] == "gpu" and out["renderer"] and isinstance(out["software"], bool)
    assert out["blend"]["error"].startswith("exit 2")
    assert "did not finish" in out["latency"]["error"]  # a 600 s show cut at its share of the budget
    assert out["studio"]["error"] == "did not print JSON"  # it ran (its help), after the others
    assert out["seconds"] <= 40 + 10
