"""Fixtures for the evolution tests: small deterministic synthetic meshes, lines and rigs.

The 'head' is the x-symmetric ellipsoid of evolution.synthetic at frequency 16
(2,562 vertices); its 'mouth' line runs across the front through three anchors that
are mirror images of each other (the middle one on the plane x = 0).
"""

from __future__ import annotations

import numpy as np
import pytest

from evolution.distances import line_distances
from evolution.lines import trace_line
from evolution.material import Material, MaterialParams
from evolution.operators import LineFrame
from evolution.synthetic import head, nearest_vertex

MOUTH = [(-0.5, -0.3, 0.6), (0.0, -0.35, 0.85), (0.5, -0.3, 0.6)]
SYMMETRY = {"axis": "x", "center": 0.0}


@pytest.fixture(scope="session")
def head_mesh():
    return head(16)


@pytest.fixture(scope="session")
def mouth_anchors(head_mesh):
    return [nearest_vertex(head_mesh, p) for p in MOUTH]


@pytest.fixture(scope="session")
def mouth(head_mesh, mouth_anchors):
    return trace_line(head_mesh, "mouth", mouth_anchors)


@pytest.fixture(scope="session")
def mouth_distances(head_mesh, mouth):
    return line_distances(head_mesh, mouth, "heat")


@pytest.fixture(scope="session")
def mouth_material(head_mesh, mouth, mouth_distances):
    return Material(head_mesh, mouth, mouth_distances, MaterialParams())


@pytest.fixture(scope="session")
def mouth_frame(head_mesh, mouth):
    return LineFrame.of(head_mesh, mouth, 4, SYMMETRY)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
