"""Fixtures for show tests."""

from __future__ import annotations

import pytest

from tests.show.rig_dirs import make_rig


@pytest.fixture
def rig_dir(tmp_path):
    return make_rig(tmp_path / "ball")
