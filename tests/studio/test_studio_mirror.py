"""Mirror: a kept left motion becomes its right twin through the rig's symmetry — exact on a mirror-symmetric
mesh, nearest-point (with the residual said) on one that is not."""

from __future__ import annotations

import numpy as np
import pytest

from evolution.errors import EvolutionError
from evolution.session import Session
from evolution.studio.mirror import twin_map, twin_name
from evolution.studio.model import Studio, session_meta
from evolution.synthetic import nearest_vertex, write_rig
from runtime.mesh import Mesh
from runtime.rig import load_rig

LID_L = [(0.2, 0.3, 0.8), (0.3, 0.35, 0.75), (0.4, 0.3, 0.68)]  # x > 0: the character's left


def _studio(rig_dir, tmp_path):
    rig = load_rig(rig_dir)
    session = Session(tmp_path / "s", meta=session_meta(rig))
    return session, Studio(rig, session, seed=2)


def _mirrored(dense: np.ndarray, twin: np.ndarray, axis: int = 0) -> np.ndarray:
    """(V, 3) the displacement field reflected: vertex twin[x] gets x's displacement with `axis` negated."""
    out = np.zeros_like(dense)
    flip = np.ones(3)
    flip[axis] = -1.0
    out[twin] = dense * flip
    return out


@pytest.fixture
def lid_rig(tmp_path, head_mesh, head_lines):
    lines = dict(head_lines, lid_l=([nearest_vertex(head_mesh, p) for p in LID_L], False))
    return write_rig(tmp_path / "rig", head_mesh, lines, symmetry={"axis": "x", "center": 0.0}, name="head")


def test_a_left_motion_mirrors_exactly_onto_a_new_right_line(lid_rig, tmp_path):
    """Bug caught: the twin moving the left lid again (no twin line), a reflection off by a sign (lids moving
    apart instead of alike), main points paired the wrong way round, or a twin that is not the exact mirror
    image on a mirror-symmetric mesh."""
    session, studio = _studio(lid_rig, tmp_path)
    studio.set_line("lid_l")
    ids = studio.random()
    studio.keep("blink_l", ids[3])
    twin, new = studio.mirror_kept("blink_l")
    assert twin == "blink_r" and session.saved() == {"blink_l": ids[3], "blink_r": new}
    assert studio.lines == ("lid_r",) and studio.grid() == [new] and studio.focus == new
    assert studio.last_mirror["created_lines"] == ["lid_r"] and "lid_r" in load_rig(lid_rig).lines
    assert studio.last_mirror["residual"]["max"] == 0.0  # the synthetic head is mirror-symmetric vertex for vertex
    n = studio.mesh.n_vertices
    left, right = (studio.motions([i])[0].dense(n) for i in (ids[3], new))
    t, _ = twin_map(studio.mesh, studio.rig.symmetry)
    assert np.abs(left).max() > 1e-3
    np.testing.assert_allclose(right, _mirrored(left, t), atol=1e-6 * studio.mesh.d_max)
    ind = studio.individual(new)
    assert ind.operator == "mirror" and ind.parents == (ids[3],)
    # mirrored again: back onto the left line, the same motion
    studio.keep("back", studio.mirror(new))
    assert studio.lines == ("lid_l",)
    np.testing.assert_allclose(studio.motions([session.saved()["back"]])[0].dense(n), left, atol=1e-6)


def test_a_line_that_is_its_own_mirror_image_mirrors_onto_itself(lid_rig, tmp_path):
    """Bug caught: a mouth motion mirrored onto a new 'mouth_mirror' line, or its left and right main
    points left in place (the paths reflected but not swapped)."""
    session, studio = _studio(lid_rig, tmp_path)
    studio.priors = {k: k == "pull" for k in studio.priors}  # one end moves: not symmetric by itself
    ids = studio.random()
    new = studio.mirror(ids[0])
    assert studio.lines == ("mouth",) and studio.last_mirror["created_lines"] == []
    n = studio.mesh.n_vertices
    t, _ = twin_map(studio.mesh, studio.rig.symmetry)
    left, right = (studio.motions([i])[0].dense(n) for i in (ids[0], new))
    np.testing.assert_allclose(right, _mirrored(left, t), atol=1e-6 * studio.mesh.d_max)
    assert np.abs(right - left).max() > 1e-3


def test_on_a_mesh_that_is_not_symmetric_the_twin_is_nearest_point_and_says_how_far(tmp_path, head_mesh, head_lines):
    """Bug caught: mirror refusing a production head that is not mirror-exact, or hiding how far its twin
    can be from a mirror image (a residual of 0 where the vertices do not pair)."""
    v = head_mesh.vertices.astype(np.float64).copy()
    v[v[:, 0] < 0] *= np.array([1.0, 1.0, 1.02])  # the right half bulges 2 % forward
    bent = Mesh(v.astype(np.float32), head_mesh.faces, name="bent")
    lines = dict(head_lines, lid_l=([nearest_vertex(bent, p) for p in LID_L], False))
    rig_dir = write_rig(tmp_path / "rig", bent, lines, symmetry={"axis": "x", "center": 0.0}, name="bent")
    session, studio = _studio(rig_dir, tmp_path)
    studio.set_line("lid_l")
    ids = studio.random()
    new = studio.mirror(ids[0])
    res = studio.last_mirror["residual"]
    assert 0.0 < res["max"] < 0.05 * bent.d_max and res["vertices"] > 10
    t, gap = twin_map(bent, studio.rig.symmetry)
    n = bent.n_vertices
    left, right = (studio.motions([i])[0].dense(n) for i in (ids[0], new))
    # close to the mirror image: within a small share of the motion, the gaps being small
    err = np.abs(right - _mirrored(left, t)).max()
    assert err < 0.3 * np.abs(left).max()


def test_twin_names_and_a_rig_without_symmetry(head_rig, tmp_path):
    """Bug caught: 'lid_l' mirrored onto 'lid_l', or a rig without a symmetry plane failing with a
    traceback instead of saying what to add."""
    assert twin_name("lid_l") == "lid_r" and twin_name("brow_R") == "brow_L" and twin_name("leftEye") == "leftEye_mirror"
    assert twin_name("eye-left") == "eye-right" and twin_name("x", taken={"x_mirror"}) == "x_mirror2"
    toml = head_rig / "rig.toml"
    toml.write_text("\n".join(ln for ln in toml.read_text().splitlines() if not ln.startswith("symmetry")))
    session, studio = _studio(head_rig, tmp_path)
    ids = studio.random()
    with pytest.raises(EvolutionError, match="no symmetry plane"):
        studio.mirror(ids[0])
