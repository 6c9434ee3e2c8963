"""A library evolved on the multi-piece head carries its bound pieces like any other vertices: a
session exports them, the Khronos validator accepts the file, it reads back bit for bit, and
summing its morph targets the way any glTF viewer does gives the lashes and teeth their places."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evolution.genome import MainPath
from evolution.multipiece import head_geometry, make_multipiece_head
from evolution.session import NewIndividual, Session
from evolution.space import space_from_rig
from runtime.gltf import read_gltf, scene_mesh, sparse_target
from runtime.library import read_library_file
from runtime.library_cli import find_validator, khronos_validate
from runtime.motion import segment_weights
from runtime.rig import load_rig
from tests.helpers import need


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """(rig, geometry, path) of a library exported from a session: a blink and a jaw opening."""
    tmp = tmp_path_factory.mktemp("lib")
    rig = load_rig(make_multipiece_head(tmp / "head"))
    geo = head_geometry()
    out = tmp / "pieces.glb"
    space = space_from_rig(rig, ["lid_upper_l", "jaw"], genes=False)
    c = geo.eyes["l"][0]
    paths = []
    for v in space.slots:
        if v in space.lines[0].main_vertices:  # the lid turns down about the eye (its middle point)
            angle = 0.75 if v == space.lines[0].main_vertices[1] else 0.0
            paths.append(MainPath("rigid", (0, 0, 0), (angle, 0, 0), c))
        else:  # the jaw opens about its hinge
            paths.append(MainPath("rigid", (0, 0, 0), (0.2, 0, 0), (0.0, -0.05, 0.0)))
    genome = space.rest().with_paths(paths)
    with Session(tmp / "session") as session:
        (ident,) = session.add([NewIndividual(genome, "hand", {})])
        session.save("blink_jaw", ident)
        session.export(out, space)
    return rig, geo, space, genome, out


def test_the_library_validates(exported):
    """Catches a library with pieces that a glTF viewer would refuse (sparse indices out of order,
    min/max not matching the data)."""
    _, _, _, _, path = exported
    validator = need(find_validator(), "Khronos glTF validator not available: needs node and "
                     "`npm install --prefix tests/validator`")
    (report,) = khronos_validate([path], validator)
    assert report["numErrors"] == 0, report["messages"]
    assert report["numWarnings"] == 0, report["messages"]


def test_the_library_reads_back_with_the_pieces_and_their_record(exported):
    """Catches pieces dropped on export or on reading, and a library that does not say how its
    pieces were bound."""
    rig, geo, space, genome, path = exported
    lib = read_library_file(path)
    (m,) = list(lib.library)
    want = space.motion(genome, "blink_jaw")
    assert np.array_equal(m.indices, want.indices) and np.array_equal(m.offsets, want.offsets)
    for part in ("lashes_upper_l", "teeth_lower"):
        assert np.isin(geo.parts[part], m.indices).all(), part
    assert m.meta["pieces"]["attach"] == lib.extras["attach"]["key"]
    entries = {tuple(e["parts"]): e for e in lib.extras["attach"]["entries"]}
    assert entries[("teeth_lower",)]["bound_to"].startswith("line jaw")
    assert sorted(m.meta["pieces"]["moved"]) == sorted(
        ["lashes_upper_l+lashes_lower_l+lashes_upper_r+lashes_lower_r", "teeth_lower"])
    json.dumps(lib.extras)  # plain JSON


def test_a_viewer_summing_the_morph_targets_places_the_pieces(exported):
    """Catches pieces that only our reader reproduces: the file's own sparse targets, summed as
    POSITION + Σ w_j·target_j, put the lower teeth where the jaw's rigid motion takes them."""
    rig, geo, space, genome, path = exported
    doc = read_gltf(path)
    sm = scene_mesh(doc)
    names = doc.json["meshes"][0]["extras"]["targetNames"]
    rest = sm.vertices.astype(np.float64)
    teeth = geo.parts["teeth_lower"]
    pivot, omega = np.array([0.0, -0.05, 0.0]), np.array([0.2, 0.0, 0.0])
    for w in (0.25, 0.6, 1.0):
        weights = segment_weights(w, len(names))
        pos = rest.copy()
        for t, name in enumerate(names):
            idx, val = sparse_target(doc, sm, t, name)
            pos[idx] += weights[t] * val.astype(np.float64)
        # Rodrigues about x: the jaw's rigid path at weight w is within a segment a chord of it;
        # at the segment ends exactly the rotation
        if w * len(names) == int(w * len(names)):
            a = w * omega[0]
            R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
            want = (rest[teeth] - pivot) @ R.T + pivot
            assert np.abs(pos[teeth] - want).max() <= 1e-6 * rig.mesh.d_max, w
        moved = np.linalg.norm(pos[teeth] - rest[teeth], axis=1)
        assert moved.min() > 0.005
