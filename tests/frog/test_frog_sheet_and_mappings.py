"""The Frog's contact sheet, its expressions and its mapping files."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from runtime.rig import load_rig

ROOT = Path(__file__).resolve().parents[2]
FROG = ROOT / "rigs" / "frog"
MAPPINGS = ("mapping.toml", "mapping-arkit.toml", "mapping-desk.toml", "mapping-weather.toml")


@pytest.fixture(scope="module")
def rig():
    return load_rig("frog")


@pytest.mark.gl
def test_rig_sheet_shows_every_motion_and_expression(rig, tmp_path):
    """Catches a sheet that leaves motions or expressions out, or tiles that do not show the motion
    (every tile must differ from the rest pose where the motion acts)."""
    from PIL import Image

    from runtime.rigsheet import sheet_entries

    out = tmp_path / "sheet.png"
    r = subprocess.run([sys.executable, "-m", "runtime.cli", "rig", "sheet", "frog", "-o", str(out), "--tile",
                        "128x104", "--columns", "12", "--blend", "cpu"], capture_output=True, text=True, cwd=ROOT,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    entries = sheet_entries(rig)
    n = len(entries)
    assert n == 1 + len(rig.library) + 23 + 6 + 6  # rest, 87 motions, 8 emotions + 15 visemes + 6 of the voice
    # + the body performer's 6 gestures
    assert f"{n} tiles" in r.stdout
    img = np.asarray(Image.open(out).convert("RGB")).astype(np.int16)
    rows = (n + 11) // 12
    assert img.shape == (rows * 104, 12 * 128, 3)
    tile = lambda k: img[(k // 12) * 104:(k // 12) * 104 + 88, (k % 12) * 128:(k % 12 + 1) * 128]  # noqa: E731
    rest = tile(0)
    still = [entries[k][0] for k in range(1, n) if any(entries[k][1].values()) and np.abs(tile(k) - rest).max() < 40]
    assert still == [], f"tiles that look like the rest pose: {still}"


@pytest.mark.parametrize("name", MAPPINGS)
def test_mapping_files_load_against_the_library(rig, name):
    """Catches a mapping naming motions the Frog lacks, bad expressions, triggers or envelopes: each
    file goes through the show's own parser and expression checks."""
    from runtime.show.expressions import parse_expressions
    from runtime.show.mapping import parse_mapping

    path = rig.directory / name
    text = path.read_text(encoding="utf-8")
    lib = rig.library
    m = parse_mapping(text, lib.names, source=str(path), clamps=[x.clamp for x in lib])
    exprs = parse_expressions(m)
    names = {e.name for e in exprs}
    assert {"angry", "happy", "self_satisfied", "sad", "sceptic", "frightened", "condescending", "disgusted"} <= names
    if name == "mapping.toml":
        assert {"glove", "body", "face"} <= set(m.devices)
        assert len([n for n in names if n.startswith("viseme_")]) == 15
        triggers = {e.name: e.trigger.channel for e in exprs}
        assert triggers["sad"] == "desk.note.1.39" and triggers["viseme_aa"] == "desk.note.2.70"
    if name == "mapping-arkit.toml":
        assert m.devices["face"].startswith("vmc://")
    if name == "mapping-desk.toml":
        assert m.devices["desk"].startswith("midi://")
    if name == "mapping-weather.toml":
        assert set(m.devices) == {"glove", "body", "desk"} and "face." not in text
        assert all(u.startswith("replay://weather.mcap?device=") for u in m.devices.values())


def test_mapping_expression_tables_are_what_make_mappings_writes(tmp_path):
    """Catches expression tables edited by hand in the committed files (or stale against
    expressions.py): the generator rewrites them byte for byte."""
    import shutil

    from rigs.frog import make_mappings

    for name in MAPPINGS:
        shutil.copyfile(FROG / name, tmp_path / name)
    # the generator keeps mapping.toml's hand-written part: run it on a copy whose tables are stale
    text = (tmp_path / "mapping.toml").read_text()
    (tmp_path / "mapping.toml").write_text(text.split(make_mappings.MARKER)[0] + make_mappings.MARKER + "\nstale\n")
    old = make_mappings.HERE
    make_mappings.HERE = tmp_path
    try:
        make_mappings.write(tmp_path)
    finally:
        make_mappings.HERE = old
    for name in MAPPINGS:
        assert (tmp_path / name).read_bytes() == (FROG / name).read_bytes(), name


def test_expressions_name_only_frog_motions_and_pair_sides():
    """Catches an expression weighting a motion the Frog does not have, or a symmetric one that moves
    only one side."""
    from rigs.frog.expressions import GESTURES, HJORTSJO, VISEMES
    from rigs.frog.targets import all_motion_names

    names = set(all_motion_names())
    for table in (HJORTSJO, VISEMES, GESTURES):
        for expr, weights in table.items():
            assert set(weights) <= names, (expr, set(weights) - names)
            assert all(0.0 <= w <= 1.0 for w in weights.values()), expr
    for expr in ("angry", "happy", "sad", "frightened", "disgusted"):
        w = HJORTSJO[expr]
        for n, v in w.items():
            if n.endswith("Left"):
                assert w.get(n[:-4] + "Right") == v, (expr, n)


def test_a_gesture_tile_frames_the_arm_and_a_face_tile_the_face(rig):
    """Catches the sheet's one face camera cutting an arm's gesture off its tile (the body performer's
    tiles showing an unmoved face), or face tiles reframed one by one (they would no longer compare)."""
    from runtime.rigsheet import _face_bounds, tile_bounds

    mesh, lib = rig.mesh, rig.library
    face = _face_bounds(mesh)
    for name in ("eyeBlinkLeft", "jawOpen", "mouthSmileLeft"):
        w = np.zeros(len(lib))
        w[lib.index(name)] = 1.0
        assert tile_bounds(mesh, lib, w, face) is face, name
    w = np.zeros(len(lib))
    w[lib.index("arm_point_l")] = 1.0
    box = tile_bounds(mesh, lib, w, face)
    moved = mesh.vertices.astype(np.float64) + lib.displacement(w)
    hand = moved[np.linalg.norm(lib.displacement(w), axis=1) > 1e-4 * mesh.d_max]
    assert (hand.min(0) >= box[0] - 1e-9).all() and (hand.max(0) <= box[1] + 1e-9).all()  # all of it in
    assert (hand.min(0) < face[0]).any() or (hand.max(0) > face[1]).any()  # the face's frame would cut it
    assert (box[0] <= face[0]).all() and (box[1] >= face[1]).all()  # and the face stays in
