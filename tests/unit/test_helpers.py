"""The test helpers themselves: a missing environment (real data set, program, server) is a failure in CI,
a skip elsewhere."""

import subprocess

import pytest

from tests.helpers import fetched_blendshapes, missing, need


@pytest.mark.parametrize("ci, outcome", [("true", pytest.fail.Exception), (None, pytest.skip.Exception)])
def test_missing_real_data_fails_in_ci_and_skips_elsewhere(tmp_path, monkeypatch, ci, outcome):
    """Catches real-data tests that CI skips when the download fails: green CI, nothing tested."""
    monkeypatch.setenv("MIMESYS_CACHE", str(tmp_path))
    if ci:
        monkeypatch.setenv("CI", ci)
    else:
        monkeypatch.delenv("CI", raising=False)
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: subprocess.CompletedProcess(a, 3, "", "no network"))
    try:
        fetched_blendshapes("sydney/sydney.md2")
    except BaseException as exc:  # pytest's skip and fail are BaseExceptions: catch both to compare
        got = exc
    else:
        got = None
    assert type(got) is outcome and "real blend-shape set not available" in str(got)


@pytest.mark.parametrize("ci, outcome", [("true", pytest.fail.Exception), ("1", pytest.fail.Exception),
                                         ("false", pytest.skip.Exception), ("", pytest.skip.Exception),
                                         (None, pytest.skip.Exception)])
def test_a_missing_environment_fails_in_ci_and_skips_elsewhere(monkeypatch, ci, outcome):
    """Catches an environment skip (no GL, no Xvfb, no JACK, no validator, ...) that CI=true keeps a skip:
    a green CI run that never ran the test."""
    if ci is None:
        monkeypatch.delenv("CI", raising=False)
    else:
        monkeypatch.setenv("CI", ci)
    assert need("/usr/bin/x", "never raised") == "/usr/bin/x"  # present: the value, no skip
    for call in (lambda: missing("no X server"), lambda: need(None, "no X server")):
        with pytest.raises(BaseException) as got:  # skip and fail are BaseExceptions
            call()
        assert got.type is outcome and "no X server" in str(got.value)
