"""The studio on a head with bound pieces (rig.toml ``[[attach]]``, `evolution.attach`): every motion it
makes — grid, drag preview, mirror, keep, export — carries the lashes, eyeballs and teeth exactly as
``MotionSpace.motion`` does; its library records the binding as ``--auto`` does; the binding is part
of the session's material version, so a redefined line the pieces are bound to leaves old motions as
they were; picks land on the skin before a piece in front of it; the line editor hides pieces by the
names ``[[attach]]`` gives them."""

from __future__ import annotations

import numpy as np
import pytest

from evolution.errors import EvolutionError
from evolution.multipiece import head_geometry, make_multipiece_head
from evolution.session import Session
from evolution.space import space_from_rig
from evolution.studio.model import Studio, session_meta
from evolution.studio.pick import hide_groups, pick_vertex
from evolution.studio.rigedit import save_line
from runtime.library import read_library, read_library_file
from runtime.rig import load_rig

LASHES = ("lashes_upper_l", "lashes_lower_l", "lashes_upper_r", "lashes_lower_r")


@pytest.fixture(scope="module")
def geo():
    return head_geometry()


@pytest.fixture
def head(tmp_path):
    return make_multipiece_head(tmp_path / "head")


def _open(rig_dir, session_dir, seed=3):
    rig = load_rig(rig_dir)
    session = Session(session_dir, meta=session_meta(rig))
    return rig, session, Studio(rig, session, seed=seed)


def _same(a, b) -> bool:
    return np.array_equal(a.indices, b.indices) and np.array_equal(a.offsets, b.offsets)


def test_every_studio_motion_carries_the_bound_pieces_as_the_motion_space_does(head, tmp_path, geo):
    """Bug caught: the studio's batched motions (`Spaces.motions`, through `end_offsets_many`) leaving the
    pieces out — thumbnails, play and drag showed the lid moving under still lashes — or computing them
    otherwise than `MotionSpace.motion` (what `--auto` stores)."""
    rig, session, studio = _open(head, tmp_path / "s")
    with session:
        studio.set_line("lid_upper_l")
        ids = studio.random()
        studio.select(ids[0])
        ids += studio.mutate()
        space = space_from_rig(rig, ["lid_upper_l"], genes=False)
        lashes = np.concatenate([geo.parts[p] for p in LASHES[:2]])
        for ident, m in zip(ids, studio.motions(ids)):
            want = space.motion(studio.individual(ident).genome, m.name)
            assert _same(m, want), ident
            assert m.meta["pieces"] == want.meta["pieces"]
            assert np.isin(lashes, m.indices).all()
        assert np.array_equal(studio.work(ids[0]).shapes.support, space.motion_support)
        moving = [m for m in studio.motions(ids) if np.abs(m.offsets).max() > 0]
        assert moving and all(np.abs(m.offsets[:, np.isin(m.indices, lashes)]).max() > 0 for m in moving)
        # a drag's preview, and the drag itself
        genome = studio.dragged(ids[0], 1, (0.0, -0.01, 0.0))
        assert _same(studio.motion_of(genome, studio.work(ids[0])), space.motion(genome, "preview"))
        new = studio.drag(ids[0], 1, (0.0, -0.01, 0.0))
        assert _same(studio.motions([new])[0], space.motion(genome))


def test_the_mirrored_blink_carries_the_right_lashes(head, tmp_path, geo):
    """Bug caught: a mirror twin made on the right lid without the right lashes riding on it."""
    rig, session, studio = _open(head, tmp_path / "s")
    with session:
        studio.set_line("lid_upper_l")
        ids = studio.random()
        twin = studio.mirror(ids[0])
        m = studio.motions([twin])[0]
        right = space_from_rig(rig, ["lid_upper_r"], genes=False)
        assert _same(m, right.motion(studio.individual(twin).genome))
        at = np.isin(m.indices, geo.parts["lashes_upper_r"])
        assert at.sum() == geo.parts["lashes_upper_r"].size and np.abs(m.offsets[:, at]).max() > 0


def test_the_studio_library_stores_the_pieces_and_the_binding_as_auto_does(head, tmp_path, geo):
    """Bug caught: a studio export without the lashes' and teeth's vertices, or without ``extras.attach``
    (a reader cannot tell how the pieces were bound; `--auto` writes it)."""
    rig, session, studio = _open(head, tmp_path / "s")
    with session:
        studio.set_lines(["lip_lower", "jaw"])
        ids = studio.random()
        studio.keep("jaw_open", ids[0])
        path = studio.export(tmp_path / "jaw.glb")
    lib = read_library_file(path)
    (m,) = list(lib.library)
    space = space_from_rig(rig, ["lip_lower", "jaw"], genes=False)
    assert _same(m, space.motion(studio.individual(ids[0]).genome))
    assert lib.extras["attach"] == space.extras()["attach"]
    assert m.meta["pieces"]["attach"] == lib.extras["attach"]["key"] and "attach_versions" not in lib.extras
    assert "teeth_lower" in m.meta["pieces"]["moved"] and np.isin(geo.parts["teeth_lower"], m.indices).all()


def test_a_redefined_line_the_pieces_are_bound_to_leaves_old_motions_as_they_were(head, tmp_path, geo):
    """Bug caught: the pieces of an old individual bound as rig.toml says now — the lower teeth ride on the
    jaw line; a redefined jaw moved the old jaw_open's teeth and changed its export."""
    rig, session, studio = _open(head, tmp_path / "s")
    with session:
        studio.set_lines(["lip_lower"])
        ids = studio.random()
        studio.keep("lip", ids[0])
        before = studio.export(tmp_path / "before.glb").read_bytes()
        old_key = studio.motions([ids[0]])[0].meta["pieces"]["attach"]
        jaw = rig.lines["jaw"].anchors
        save_line(rig, "jaw", [jaw[0], int(geo.lines["lip_lower"][0][1]), jaw[2]], False)  # through the lip
        studio.refresh()
        assert studio.export(tmp_path / "after.glb").read_bytes() == before
        new = studio.random()
        made = studio.motions(new)[0]
        assert made.meta["pieces"]["attach"] != old_key  # new motions: the new binding
        studio.keep("lip_new", new[0])
        lib = read_library_file(studio.export(tmp_path / "both.glb"))
        assert set(lib.extras["attach_versions"]) == {old_key, made.meta["pieces"]["attach"]}
        assert lib.extras["attach"]["key"] == made.meta["pieces"]["attach"]
    rig, session, again = _open(head, tmp_path / "s")  # reopened on the redefined rig
    with session:
        again.delete("lip_new")
        assert again.export(tmp_path / "reopened.glb").read_bytes() == before
    assert read_library(tmp_path / "reopened.glb").names == ["lip"]


def test_a_rig_whose_attach_no_longer_resolves_refuses_new_motions_but_shows_the_old(head, tmp_path):
    """Bug caught: the studio crashing (a RigError out of the window loop) when rig.toml's [[attach]]
    names a line that was deleted; what the session holds must still show and export."""
    rig, session, studio = _open(head, tmp_path / "s")
    with session:
        studio.set_line("lid_upper_l")
        ids = studio.random()
        studio.keep("blink", ids[0])
    text = (head / "rig.toml").read_text()
    (head / "rig.toml").write_text(text.replace('to = "skull"', 'to = "crown"', 1))
    rig, session, again = _open(head, tmp_path / "s")
    with session:
        assert any("crown" in p for p in again.problems)
        assert again.export(tmp_path / "old.glb").exists()
        with pytest.raises(EvolutionError, match="crown"):
            again.set_line("lid_upper_l")


def test_a_pick_lands_on_the_skin_behind_a_lash(head, geo):
    """Bug caught: a click on the lid landing on a lash vertex in front of it (issue 20)."""
    rig = load_rig(head)
    mesh = rig.mesh
    v = mesh.vertices.astype(np.float64)
    lash = geo.parts["lashes_upper_l"]
    face = next(f for f in mesh.faces if set(f.tolist()) <= set(lash.tolist()))
    target = v[face].mean(axis=0)
    origin = target + np.array([0.0, 0.0, 1.0])
    direction = np.array([0.0, 0.0, -1.0])
    assert int(pick_vertex(v, mesh.faces, origin, direction)) in set(lash.tolist())  # without: the lash
    picked = pick_vertex(v, mesh.faces, origin, direction, prefer=rig.skin_mask)
    assert picked is not None and rig.skin_mask[picked]
    # where no skin is under the ray, the pieces are still picked
    ball = geo.parts["eyeball_l"]
    inside = v[ball].mean(axis=0)
    assert pick_vertex(v, mesh.faces, inside, np.array([0.0, 0.0, 1.0]), prefer=rig.skin_mask) in set(ball.tolist())


def test_the_line_editor_hides_pieces_by_their_attach_names(head, geo, tmp_path):
    """Bug caught: pieces offered as numbered components when the rig names them; a part's faces not
    all hidden. Without [[attach]] the components stay (a bare mesh has nothing else to go by)."""
    rig = load_rig(head)
    names, group = hide_groups(rig)
    assert names == [*LASHES, "eyeball_l", "eyeball_r", "teeth_upper", "teeth_lower"]  # the [[attach]] order
    for k, name in enumerate(names):
        assert np.array_equal(np.flatnonzero(group == k), geo.parts[name]), name
    assert (group[geo.parts["skin"]] == -1).all()
    loose = load_rig(make_multipiece_head(tmp_path / "loose", attach=False))
    names, group = hide_groups(loose)
    assert names == [f"piece {k}" for k in range(len(geo.parts))] and group.min() == 0
