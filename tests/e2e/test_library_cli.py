"""``mimesys library import|info|check`` as a user runs them: exit codes, messages, files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import need

REPO = Path(__file__).resolve().parents[2]


def mimesys(*args, cwd=None) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "runtime.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd or REPO, env=env, timeout=300, check=False)


def write_obj(path: Path, verts: np.ndarray, faces: np.ndarray | None = None) -> Path:
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in verts]
    if faces is not None:
        lines += ["f " + " ".join(str(i + 1) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def obj_set(tmp_path):
    """A 6×6 grid neutral (quads) and three targets moving known vertices."""
    y, x = np.mgrid[0:6, 0:6].astype(np.float64)
    verts = np.stack([x.ravel(), y.ravel(), np.zeros(36)], axis=1)
    i = np.arange(36).reshape(6, 6)
    quads = np.stack([i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, 1:].ravel(), i[1:, :-1].ravel()], axis=1)
    neutral = write_obj(tmp_path / "neutral.obj", verts, quads)
    moves = {"jaw_open": {0: (0, -0.5, 0), 1: (0, -0.25, 0)}, "smile_L": {35: (0.1, 0.2, 0)},
             "blink": {7: (0, 0, 0.3), 8: (0, 0, 0.3), 9: (0, 0, 1e-9)}}  # 1e-9: below the default tolerance
    targets = []
    for name, rows in moves.items():
        v = verts.copy()
        for k, d in rows.items():
            v[k] += d
        targets.append(write_obj(tmp_path / f"{name}.obj", v))
    return neutral, targets, verts, moves


def test_import_info_check(tmp_path, obj_set):
    neutral, targets, _, moves = obj_set
    out = tmp_path / "lib.glb"
    r = mimesys("library", "import", neutral, *targets, "-o", out)
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout and "3 motions over 36 vertices" in r.stdout

    r = mimesys("library", "info", out, "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["version"] == 1 and info["vertices"] == 36 and info["faces"] == 50
    assert info["d_max"] == pytest.approx(np.sqrt(50))
    assert [(m["name"], m["segments"], m["support"]) for m in info["motions"]] == [
        ("jaw_open", 1, 2), ("smile_L", 1, 1), ("blink", 1, 2)]

    r = mimesys("library", "info", out)
    assert r.returncode == 0 and "jaw_open" in r.stdout and "36 vertices, 50 faces" in r.stdout

    r = mimesys("library", "check", out)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "ok" in r.stdout

    from runtime.library import read_library

    lib = read_library(out)
    for name, rows in moves.items():
        d = lib[name].dense(36)
        for k, delta in rows.items():
            expected = np.asarray(delta) if np.abs(delta).max() > 1e-7 * np.sqrt(50) else np.zeros(3)
            np.testing.assert_allclose(d[k], expected, atol=1e-6)


def test_tolerance_option_keeps_tiny_displacements(tmp_path, obj_set):
    neutral, targets, _, _ = obj_set
    out = tmp_path / "lib.glb"
    assert mimesys("library", "import", neutral, targets[2], "-o", out, "--tolerance", "0").returncode == 0
    info = json.loads(mimesys("library", "info", out, "--json").stdout)
    assert info["motions"][0]["support"] == 3


def test_vertex_count_mismatch(tmp_path, obj_set):
    neutral, _, verts, _ = obj_set
    short = write_obj(tmp_path / "short.obj", verts[:-1])
    r = mimesys("library", "import", neutral, short, "-o", tmp_path / "x.glb")
    assert r.returncode == 2
    assert "short.obj: target has 35 vertices, the neutral" in r.stderr and "has 36" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "x.glb").exists()


def test_duplicate_names(tmp_path, obj_set):
    neutral, targets, _, _ = obj_set
    (tmp_path / "other").mkdir()
    dup = tmp_path / "other" / "jaw_open.obj"
    dup.write_text(targets[0].read_text())
    r = mimesys("library", "import", neutral, targets[0], dup, "-o", tmp_path / "x.glb")
    assert r.returncode == 2
    assert "duplicate motion name 'jaw_open'" in r.stderr and "Traceback" not in r.stderr


def test_bad_neutral_and_missing_target(tmp_path, obj_set):
    neutral, targets, _, _ = obj_set
    empty = tmp_path / "empty.obj"
    empty.write_text("")
    r = mimesys("library", "import", empty, *targets, "-o", tmp_path / "x.glb")
    assert r.returncode == 2 and "empty.obj: the mesh file is empty" in r.stderr
    r = mimesys("library", "import", neutral, tmp_path / "missing.obj", "-o", tmp_path / "x.glb")
    assert r.returncode == 2 and "missing.obj: file not found" in r.stderr


@pytest.mark.parametrize("cut", ["truncated", "magic", "text"])
def test_corrupt_library(tmp_path, obj_set, cut):
    neutral, targets, _, _ = obj_set
    out = tmp_path / "lib.glb"
    assert mimesys("library", "import", neutral, *targets, "-o", out).returncode == 0
    raw = out.read_bytes()
    bad = tmp_path / "bad.glb"
    bad.write_bytes({"truncated": raw[: len(raw) - 40], "magic": b"glTX" + raw[4:], "text": b"hello"}[cut])
    for action in ("info", "check"):
        r = mimesys("library", action, bad)
        assert r.returncode == 2, (action, r.stdout, r.stderr)
        assert f"mimesys library {action}: error: {bad}:" in r.stderr and "Traceback" not in r.stderr
    expected = {"truncated": "truncated GLB", "magic": "not a GLB file", "text": "not a GLB file"}[cut]
    assert expected in r.stderr


def test_check_reports_validator_errors(tmp_path, obj_set):
    from runtime.library_cli import find_validator

    need(find_validator(), "Khronos glTF validator not available: needs node and `npm install --prefix tests/validator`")
    import struct

    neutral, targets, _, _ = obj_set
    out = tmp_path / "lib.glb"
    assert mimesys("library", "import", neutral, *targets, "-o", out).returncode == 0
    raw = out.read_bytes()
    jlen = struct.unpack_from("<I", raw, 12)[0]
    doc = json.loads(raw[20 : 20 + jlen])
    doc["accessors"][0]["min"] = [-1e9, -1e9, -1e9]  # parses fine, but is invalid glTF
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + raw[20 + jlen :]
    out.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)
    r = mimesys("library", "check", out)
    assert r.returncode == 2
    assert "ACCESSOR_MIN_MISMATCH" in r.stdout and "the Khronos glTF validator reports" in r.stderr
    assert mimesys("library", "check", out, "--no-validator").returncode == 0


def _two_libraries(tmp_path, obj_set):
    """a.glb (jaw_open, smile_L) and b.glb (blink, jaw_open: the same name, another motion), one neutral."""
    neutral, targets, verts, _ = obj_set
    a, b = tmp_path / "a.glb", tmp_path / "b.glb"
    assert mimesys("library", "import", neutral, targets[0], targets[1], "-o", a).returncode == 0
    other = tmp_path / "other"
    other.mkdir()
    v = verts.copy()
    v[20] += (0.0, 0.0, 0.7)
    jaw_b = write_obj(other / "jaw_open.obj", v)
    assert mimesys("library", "import", neutral, targets[2], jaw_b, "-o", b).returncode == 0
    return a, b


def test_merge_keeps_every_motion_exactly_and_refuses_a_name_clash(tmp_path, obj_set):
    """Bug caught: a merge that silently drops (or overwrites) one of two motions of the same name, or
    changes a motion's samples on the way through."""
    from runtime.library import read_library

    a, b = _two_libraries(tmp_path, obj_set)
    out = tmp_path / "c.glb"
    r = mimesys("library", "merge", a, b, "-o", out)
    assert r.returncode == 2 and "'jaw_open' (a.glb and b.glb)" in r.stderr and "--rename" in r.stderr, r.stderr
    assert not out.exists()

    assert mimesys("library", "merge", a, b, "-o", out, "--rename").returncode == 0
    merged, la, lb = read_library(out), read_library(a), read_library(b)
    assert merged.names == ["jaw_open", "smile_L", "blink", "jaw_open_2"]
    for name, src, old in (("jaw_open", la, "jaw_open"), ("smile_L", la, "smile_L"), ("blink", lb, "blink"),
                           ("jaw_open_2", lb, "jaw_open")):
        np.testing.assert_array_equal(merged[name].indices, src[old].indices)
        np.testing.assert_array_equal(merged[name].offsets, src[old].offsets)
    assert merged["jaw_open_2"].meta["source"] == "b.glb"

    assert mimesys("library", "merge", a, b, "-o", out, "--replace").returncode == 0
    merged = read_library(out)
    assert merged.names == ["jaw_open", "smile_L", "blink"]
    np.testing.assert_array_equal(merged["jaw_open"].offsets, lb["jaw_open"].offsets)  # the later one won
    r = mimesys("library", "check", out, "--no-validator")
    assert r.returncode == 0 and "ok" in r.stdout


def test_merge_refuses_libraries_of_another_mesh(tmp_path, obj_set):
    """Bug caught: motions of one mesh merged onto another (they would move the wrong vertices)."""
    neutral, targets, verts, _ = obj_set
    a, _ = _two_libraries(tmp_path, obj_set)
    (tmp_path / "moved").mkdir()
    v = verts.copy()
    v[:, 0] *= 1.5  # the same topology, another shape
    other = write_obj(tmp_path / "moved" / "neutral.obj", v, None)
    other.write_text(other.read_text() + neutral.read_text().split("\n", 36)[-1])  # the neutral's faces
    c = tmp_path / "moved.glb"
    assert mimesys("library", "import", other, targets[2], "-o", c).returncode == 0
    r = mimesys("library", "merge", a, c, "-o", tmp_path / "x.glb")
    assert r.returncode == 2 and "not on the base mesh of a.glb" in r.stderr and "fingerprints" in r.stderr, r.stderr
    assert not (tmp_path / "x.glb").exists()
