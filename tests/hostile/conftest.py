"""Fixtures of the hostile suite: the CLI runner and a small valid rig to aim it at."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.hostile.runner import MAPPING, run_cli


@pytest.fixture(scope="session")
def cli():
    """run_cli: ``cli("library", "info", path)`` -> Result."""
    return run_cli


@pytest.fixture(scope="session")
def rig(tmp_path_factory) -> Path:
    """A small valid rig (icosphere, 2 motions m0 m1, a mapping on a simulated glove)."""
    from tests.show.rig_dirs import make_rig

    return make_rig(tmp_path_factory.mktemp("hostile") / "rig", n_motions=2, mapping=MAPPING)


@pytest.fixture(scope="session")
def timeline(tmp_path_factory) -> Path:
    """A valid weight timeline for the rig (0.2 s of m0)."""
    p = tmp_path_factory.mktemp("timeline") / "t.csv"
    p.write_text("time,m0\n0,0\n0.2,1\n")
    return p
