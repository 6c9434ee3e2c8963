"""Lines picked in the studio go into rig.toml through tomlkit; a bare mesh gets a rig.toml of its own."""

from __future__ import annotations

import pytest

from evolution.errors import EvolutionError
from evolution.lines import line_from_rig
from evolution.studio import open_rig
from evolution.studio.rigedit import save_line
from evolution.synthetic import nearest_vertex, write_obj
from runtime.rig import load_rig

COMMENTED = """# my character: hand-written, comments must survive
name = "head"
mesh = "mesh.obj"   # the neutral pose

[material]
elasticity = 0.25   # a bit stiffer

[lines.mouth]
anchors = [{a}, {b}, {c}]
closed = false
"""


@pytest.fixture
def commented_rig(head_rig, head_lines):
    a, b, c = head_lines["mouth"][0]
    (head_rig / "rig.toml").write_text(COMMENTED.format(a=a, b=b, c=c), encoding="utf-8")
    return head_rig


def test_a_saved_line_loads_and_traces_and_the_comments_stay(commented_rig, head_mesh):
    """Bug caught: saving a line rewriting the user's rig.toml (comments, order and values lost)."""
    rig = load_rig(commented_rig)
    anchors = [nearest_vertex(head_mesh, p) for p in [(-0.3, 0.4, 0.8), (0.0, 0.45, 0.85), (0.3, 0.4, 0.8)]]
    path = save_line(rig, "brow", anchors, False)
    text = path.read_text(encoding="utf-8")
    old = COMMENTED.split("[lines.mouth]")[0]
    assert text.startswith(old)  # everything before the lines is byte for byte what the user wrote
    assert "# my character: hand-written, comments must survive" in text and "# a bit stiffer" in text
    again = load_rig(commented_rig)
    assert again.lines["brow"].anchors == anchors and not again.lines["brow"].closed
    assert again.material["elasticity"] == 0.25
    assert line_from_rig(again, "brow").n >= 3
    assert rig.lines["brow"].anchors == anchors  # the open rig sees it too


def test_saving_a_line_again_replaces_it(commented_rig, head_lines):
    """Bug caught: a second [lines.mouth] table (TOML that no longer parses)."""
    rig = load_rig(commented_rig)
    a, b, c = head_lines["mouth"][0]
    save_line(rig, "mouth", [c, b, a], True)
    again = load_rig(commented_rig)
    assert again.lines["mouth"].anchors == [c, b, a] and again.lines["mouth"].closed
    assert (commented_rig / "rig.toml").read_text().count("[lines.mouth]") == 1


def test_a_line_that_does_not_trace_leaves_the_file_alone(commented_rig):
    """Bug caught: an unusable line written into rig.toml (the rig then fails to open)."""
    rig = load_rig(commented_rig)
    before = (commented_rig / "rig.toml").read_bytes()
    with pytest.raises(EvolutionError, match="not a vertex of the mesh"):
        save_line(rig, "bad", [1, 10 ** 7], False)
    with pytest.raises(EvolutionError, match="line name"):
        save_line(rig, "bad name", [1, 2], False)
    assert (commented_rig / "rig.toml").read_bytes() == before
    assert sorted(p.name for p in commented_rig.iterdir()) == ["mesh.obj", "rig.toml"]  # no temp files left


def test_a_bare_obj_becomes_a_rig_that_lines_can_be_added_to(tmp_path, head_mesh):
    """Bug caught: the studio refusing a user's own OBJ because it has no rig.toml."""
    obj = tmp_path / "char" / "face.obj"
    obj.parent.mkdir()
    write_obj(obj, head_mesh.vertices, head_mesh.faces)
    rig = open_rig(str(obj))
    assert rig.name == "face" and rig.mesh.n_vertices == head_mesh.n_vertices and rig.lines == {}
    anchors = [nearest_vertex(head_mesh, p) for p in [(-0.5, -0.3, 0.6), (0.5, -0.3, 0.6)]]
    save_line(rig, "mouth", anchors, False)
    assert load_rig(obj.parent).lines["mouth"].anchors == anchors
    assert open_rig(str(obj)).lines["mouth"].anchors == anchors  # opening it again keeps the rig
    other = tmp_path / "char" / "other.obj"
    other.write_bytes(obj.read_bytes())
    with pytest.raises(EvolutionError, match="for mesh 'face.obj', not 'other.obj'"):
        open_rig(str(other))


def test_the_first_export_of_a_rig_without_a_library_becomes_its_library(head_rig, tmp_path):
    """Bug caught: a new character's evolved motions exported where `mimesys perform` never looks."""
    from evolution.studio.rigedit import set_library

    rig = load_rig(head_rig)
    assert rig.library_path is None
    assert set_library(rig, tmp_path / "elsewhere.glb") is None  # outside the rig: rig.toml untouched
    (head_rig / "motions.glb").write_bytes(b"")
    assert set_library(rig, head_rig / "motions.glb") == head_rig / "rig.toml"
    assert load_rig(head_rig).library_path == (head_rig / "motions.glb").resolve()
    assert set_library(load_rig(head_rig), head_rig / "other.glb") is None  # it has one now: kept


def test_edits_keep_the_files_permissions(commented_rig, head_mesh):
    """Bug caught: an edit through mkstemp turning a 0644 rig.toml into 0600 (a shared rig another user
    or the show's machine can no longer read)."""
    import os
    import stat

    toml = commented_rig / "rig.toml"
    os.chmod(toml, 0o644)
    rig = load_rig(commented_rig)
    save_line(rig, "brow", [nearest_vertex(head_mesh, p) for p in [(-0.3, 0.4, 0.8), (0.3, 0.4, 0.8)]], False)
    assert stat.S_IMODE(os.stat(toml).st_mode) == 0o644
    os.chmod(toml, 0o640)
    from evolution.studio.rigedit import delete_line

    delete_line(rig, "brow")
    assert stat.S_IMODE(os.stat(toml).st_mode) == 0o640
    assert "brow" not in load_rig(commented_rig).lines and "brow" not in rig.lines
    assert "# a bit stiffer" in toml.read_text()
    with pytest.raises(EvolutionError, match="no \\[lines.brow\\] to delete"):
        delete_line(rig, "brow")


MAPPING = """# hand-written: these comments must survive
[devices]
face = "sim://face?seed=1"   # a simulated face

[[expression]]
name = "blink"
weights = { smile = 0.5 }
trigger = "face.blink"   # keep me
"""


def test_an_expression_goes_into_the_mapping_with_its_comments_kept(commented_rig):
    """Bug caught: writing an expression reformatting the user's mapping (comments lost), duplicating an
    expression of the same name instead of updating it, or writing a file the show cannot read."""
    import os
    import stat

    from evolution.studio.mapedit import save_expression
    from runtime.show.expressions import parse_expressions
    from runtime.show.mapping import load_mapping

    mapping = commented_rig / "mapping.toml"
    mapping.write_text(MAPPING, encoding="utf-8")
    os.chmod(mapping, 0o644)
    toml = commented_rig / "rig.toml"
    toml.write_text(toml.read_text().replace('mesh = "mesh.obj"', 'mesh = "mesh.obj"\nmapping = "mapping.toml"'))
    rig = load_rig(commented_rig)
    names = ["smile", "blink_l", "blink_r"]
    save_expression(rig, "blink", {"blink_l": 1.0, "blink_r": 0.9, "smile": 0.0}, names)
    save_expression(rig, "wink", {"blink_l": 0.75}, names)
    text = mapping.read_text()
    assert text.startswith(MAPPING.split("[[expression]]")[0])  # byte for byte up to the expressions
    assert "# keep me" in text and text.count('name = "blink"') == 1
    assert stat.S_IMODE(os.stat(mapping).st_mode) == 0o644
    exprs = {e.name: e for e in parse_expressions(load_mapping(mapping, names))}
    assert set(exprs) == {"blink", "wink"}
    assert dict(zip([names[i] for i in exprs["blink"].motions], exprs["blink"].values)) == {"blink_l": 1.0,
                                                                                            "blink_r": 0.9}
    before = mapping.read_bytes()
    with pytest.raises(EvolutionError, match="would not load"):
        save_expression(rig, "bad", {"nope": 1.0}, names)  # a motion the show does not know
    with pytest.raises(EvolutionError, match="weight above 0"):
        save_expression(rig, "none", {"blink_l": 0.0}, names)
    assert mapping.read_bytes() == before


def test_a_rig_without_a_mapping_gets_one_named_in_rig_toml(commented_rig):
    """Bug caught: an expression written where `mimesys perform` never looks (no mapping named)."""
    from evolution.studio.mapedit import save_expression

    rig = load_rig(commented_rig)
    path = save_expression(rig, "smile_all", {"smile": 1.0}, ["smile"])
    assert path == commented_rig / "mapping.toml"
    again = load_rig(commented_rig)
    assert again.mapping_path == path.resolve() and "smile_all" in path.read_text()
