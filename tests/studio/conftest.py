"""Fixtures for the studio tests: a small synthetic rig (fast) and, for the end-to-end run, the Frog.

The synthetic 'head' is evolution.synthetic's x-symmetric ellipsoid at frequency 16
(2,562 vertices) with an open 'mouth' line (3 anchors, mirror images) and a closed
'ring' line around the nose; the studio sees it as any rig directory. The X display for the
window tests is the session's `display` (tests/conftest.py).
"""

from __future__ import annotations

import pytest

from evolution.synthetic import head, nearest_vertex, write_rig

MOUTH = [(-0.5, -0.3, 0.6), (0.0, -0.35, 0.85), (0.5, -0.3, 0.6)]
RING = [(0.0, 0.25, 0.85), (0.3, 0.0, 0.8), (0.0, -0.15, 0.9), (-0.3, 0.0, 0.8)]
SYMMETRY = {"axis": "x", "center": 0.0}


@pytest.fixture(scope="session")
def head_mesh():
    return head(16)


@pytest.fixture(scope="session")
def head_lines(head_mesh):
    return {"mouth": ([nearest_vertex(head_mesh, p) for p in MOUTH], False),
            "ring": ([nearest_vertex(head_mesh, p) for p in RING], True)}


@pytest.fixture
def head_rig(tmp_path, head_mesh, head_lines):
    """A fresh rig directory (rig.toml + mesh.obj) for each test."""
    return write_rig(tmp_path / "rig", head_mesh, head_lines, symmetry=SYMMETRY, name="head")


@pytest.fixture
def piece_rig(tmp_path):
    """A rig of the multi-piece head (tests.piecehead: skin, lashes, eyes, teeth; mirror-symmetric) with the
    lines lid_l, lip_lower and chin on the skin."""
    import numpy as np

    from tests.piecehead import CHIN, LID_L, LIP_LOWER, piece_head, write_piece_rig

    mesh, ids = piece_head()
    skin = ids["skin"]

    def near(p):
        return int(skin[np.argmin(np.linalg.norm(mesh.vertices[skin] - np.asarray(p), axis=1))])

    lines = {name: ([near(p) for p in pts], False) for name, pts in
             (("lid_l", LID_L), ("lip_lower", LIP_LOWER), ("chin", CHIN))}
    return write_piece_rig(tmp_path / "rig", lines)
