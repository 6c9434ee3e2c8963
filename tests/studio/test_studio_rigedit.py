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
