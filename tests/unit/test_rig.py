"""Rig directories: parsing, containment, and bundled names."""

import pytest

from runtime.errors import RigError
from runtime.rig import load_rig, resolve_rig


def test_a_stray_folder_does_not_hide_a_bundled_rig(tmp_path, monkeypatch):
    (tmp_path / "frog").mkdir()  # e.g. someone's renders, no rig.toml
    monkeypatch.chdir(tmp_path)
    assert (resolve_rig("frog") / "rig.toml").is_file()
    assert resolve_rig("frog").parent != tmp_path


@pytest.mark.parametrize(
    "toml, message",
    [
        ('library = "l.glb"\n', "'mesh' is required"),
        ('mesh = "../../etc/passwd"\n', "escapes the rig directory"),
        ('mesh = "m.obj"\n[material]\nstiffness = 1\n', "unknown [material] key 'stiffness'"),
        ('mesh = "m.obj"\n[material]\nsamples = 0\n', "samples must be >= 1"),
        ('mesh = "m.obj"\n[lines.brow]\nanchors = [1]\n', "needs at least 2 anchors"),
        ('mesh = "m.obj"\n[lines.brow]\nanchors = ["a", 2]\n', "anchors must be a list of vertex ids"),
        ('mesh = "m.obj"\nsymmetry = { axis = "w" }\n', "symmetry must be"),
        ('mesh = = 1\n', "not valid TOML"),
    ],
)
def test_bad_rig_toml_names_the_problem(tmp_path, toml, message):
    (tmp_path / "rig.toml").write_text(toml)
    with pytest.raises(RigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_rig(tmp_path)


def test_defaults_and_lines(tmp_path):
    (tmp_path / "rig.toml").write_text(
        'mesh = "m.obj"\nsymmetry = { axis = "x" }\n[material]\nelasticity = 0.2\n'
        '[lines.lip]\nanchors = [3, 9, 4]\nclosed = true\n'
    )
    rig = load_rig(tmp_path)
    assert rig.material == {"elasticity": 0.2, "mu": 2.0, "inner": 0.5, "samples": 4}
    assert rig.lines["lip"].anchors == [3, 9, 4] and rig.lines["lip"].closed
    assert rig.symmetry == {"axis": "x", "center": 0.0}
    assert rig.name == tmp_path.name
