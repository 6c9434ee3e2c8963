"""The test helpers themselves: a missing real data set is a failure in CI, a skip elsewhere."""

import subprocess

import pytest

from tests.helpers import fetched_blendshapes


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
