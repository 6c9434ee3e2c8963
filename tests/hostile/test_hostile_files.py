"""Hostile meshes and CSVs, and writes that fail: one line, exit 2, every time."""

from __future__ import annotations

import os
import subprocess

import pytest

from tests.hostile import files


def test_obj_face_index_beyond_int32(cli, tmp_path):
    """Catches 4294967299 - 1 cast to int32 = vertex 2: a wrong face that loads silently."""
    neutral = tmp_path / "neutral.obj"
    neutral.write_bytes(files.obj_index_overflow())
    r = cli("library", "import", neutral, neutral, "-o", tmp_path / "lib.glb")
    line = r.one_line_error("library import", f"{neutral}:6", "4294967299")
    assert "4 vertices" in line


@pytest.mark.parametrize("face", ["f 1 2 0", "f 1 2 -9", "f 1 2 5"])
def test_obj_face_index_out_of_range(cli, tmp_path, face):
    """0 (OBJ counts from 1), a relative index before the first vertex, and one past the last."""
    neutral = tmp_path / "neutral.obj"
    neutral.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n" + face + "\n")
    r = cli("library", "import", neutral, neutral, "-o", tmp_path / "lib.glb")
    r.one_line_error("library import", f"{neutral}:6", face.split()[-1])


def test_ply_without_faces_says_so(cli, tmp_path):
    """Catches 'the mesh has no vertices' for a PLY that has three vertices and no faces."""
    p = tmp_path / "cloud.ply"
    p.write_bytes(files.ply_no_faces())
    r = cli("library", "import", p, p, "-o", tmp_path / "lib.glb")
    line = r.one_line_error("library import", str(p), "no faces")
    assert "no vertices" not in line


def test_livelink_csv_field_over_the_csv_limit(cli, tmp_path):
    """Catches _csv.Error ('field larger than field limit (131072)') escaping as a traceback."""
    p = tmp_path / "face.csv"
    p.write_bytes(files.livelink_csv_huge_field())
    r = cli("take", "import", p, "-o", tmp_path / "t.mcap")
    r.one_line_error("take import", f"{p}:3", "131072")
    assert not (tmp_path / "t.mcap").exists()


def test_timeline_csv_field_over_the_csv_limit(cli, tmp_path, rig):
    p = tmp_path / "t.csv"
    p.write_bytes(b"time,m0\n0," + b"1" * 200_000 + b"\n")
    r = cli("render", rig, "--weights", p, "--output", "null://")
    r.one_line_error("render", str(p), "131072")


def test_timeline_span_beyond_a_day(cli, tmp_path, rig):
    """Two rows 10^12 s apart: 3·10^13 frames to render."""
    p = tmp_path / "t.csv"
    p.write_text("time,m0\n0,0\n1e12,1\n")
    r = cli("render", rig, "--weights", p, "--output", "null://")
    r.one_line_error("render", str(p), "24 h")


def test_record_into_a_missing_directory(cli, tmp_path, rig):
    """Catches the Recorder's DeviceError escaping `perform` as a traceback."""
    target = tmp_path / "nonexistent" / "x.mcap"
    r = cli("perform", rig, "--output", "null://", "--duration", "0.2", "--record", target)
    r.one_line_error("perform", str(target))


@pytest.fixture
def tiny_disk(tmp_path):
    """A 1 MiB tmpfs (root only)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)], capture_output=True)
    if done.returncode:
        pytest.skip(f"cannot mount a tmpfs: {done.stderr.decode().strip()}")
    yield mnt
    subprocess.run(["umount", str(mnt)], check=True)


def test_positions_onto_a_full_disk(cli, tmp_path, rig, timeline, tiny_disk):
    """--positions onto a 1 MiB tmpfs: refused before the first frame, with the path."""
    target = tiny_disk / "p.npz"
    r = cli("render", rig, "--weights", timeline, "--output", "null://", "--positions", target)
    r.one_line_error("render", str(target), "free")
    assert not any(tiny_disk.iterdir())


def test_positions_write_failing_midway(cli, tmp_path, rig):
    """A write that fails after the space check passed (here the file-size limit, EFBIG; a disk
    that fills meanwhile gives ENOSPC the same way): OSError without a file name becomes one
    line naming the file; nothing is left behind."""
    t = tmp_path / "long.csv"
    t.write_text("time,m0\n0,0\n20,1\n")
    target = tmp_path / "out" / "p.npz"
    r = cli("render", rig, "--weights", t, "--output", "null://", "--positions", target, fsize=256 * 1024)
    r.one_line_error("render", str(target), "File too large")
    assert not any(target.parent.iterdir())


def test_oserror_keeps_its_path(cli, tmp_path, rig):
    """An OSError raised with a file name anywhere under a command: the top-level handler's line
    names the file (here: --stats under a path whose parent is a file)."""
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    r = cli("perform", rig, "--output", "null://", "--duration", "0.1", "--stats", blocker / "stats.json")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.lines[-1] == f"mimesys perform: error: {blocker}: File exists"  # after the show's own status line
