"""Every kind of library the project writes passes the Khronos glTF validator with 0 errors.

Needs node and ``npm install --prefix tests/validator`` (the test set-up installs both);
without them the tests skip and say so (in CI they fail: `tests.helpers.missing`).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from runtime.library import write_library
from runtime.library_cli import find_validator, khronos_validate
from runtime.mesh import Mesh
from runtime.motion import BasicMotion, Library
from tests.helpers import need

sys.path.insert(0, str(Path(__file__).parent))
from test_library import grid_mesh, random_motion, sample_library


@pytest.fixture(scope="module")
def validator():
    return need(find_validator(), "Khronos glTF validator not available: needs node and "
                "`npm install --prefix tests/validator`")


def _validate(validator, paths):
    reports = khronos_validate(paths, validator)
    assert len(reports) == len(paths)
    for r in reports:
        errors = [m for m in r["messages"] if m["severity"] == 0]
        assert r["numErrors"] == 0, f"{r['path']}: {errors}"
        assert r["numWarnings"] == 0, f"{r['path']}: {r['messages']}"
    return reports


def test_libraries_we_write_validate(tmp_path, validator):
    rng = np.random.default_rng(5)
    paths = []

    def write(name, lib, mesh, **kw):
        p = tmp_path / f"{name}.glb"
        write_library(p, lib, mesh, **kw)
        paths.append(p)

    mesh = grid_mesh()
    v = mesh.n_vertices
    write("mixed", sample_library(mesh), mesh, extras={"k": [1, 2]})
    write("linear", Library(v, [random_motion(rng, f"m{i}", v, 20, 1) for i in range(5)]), mesh)
    write("s4", Library(v, [random_motion(rng, "p", v, 25, 4, clamp=(-0.5, 1.5))]), mesh)
    write("normals", Library(v, [random_motion(rng, "n", v, 25, 4, normals=True)]), mesh)
    colored = grid_mesh(colors=True)
    write("colors", Library(v, [random_motion(rng, "c", v, 10, 2)]), colored)
    write("empty", Library(v), mesh)
    write("empty_colors", Library(v), colored)
    write("all_vertices", Library(v, [random_motion(rng, "all", v, v, 4)]), mesh)
    write("empty_support", Library(v, [BasicMotion("z", np.zeros(0, np.int32), np.zeros((2, 0, 3)))]), mesh)
    big = grid_mesh(260)
    write("big", Library(big.n_vertices, [random_motion(rng, "far", big.n_vertices, 3000, 2)]), big)
    _validate(validator, paths)


def test_degenerate_geometry_still_validates(tmp_path, validator):
    # an isolated vertex (normal falls back to +z) and a motion that collapses a triangle
    verts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]], np.float32)
    mesh = Mesh(verts, [[0, 1, 2]], name="tiny")
    lib = Library(4, [BasicMotion("flat", [2], [[[0.0, -1.0, 0.0]]])])
    write_library(tmp_path / "tiny.glb", lib, mesh)
    reports = khronos_validate([tmp_path / "tiny.glb"], validator)
    assert reports[0]["numErrors"] == 0, reports[0]["messages"]


def test_the_validator_catches_a_broken_file(tmp_path, validator):
    # proves the check can fail: a POSITION min/max that disagrees with the data is an error
    import json
    import struct

    mesh = grid_mesh()
    write_library(tmp_path / "ok.glb", sample_library(mesh), mesh)
    raw = (tmp_path / "ok.glb").read_bytes()
    jlen = struct.unpack_from("<I", raw, 12)[0]
    doc = json.loads(raw[20 : 20 + jlen])
    doc["accessors"][0]["max"] = [1e9, 1e9, 1e9]
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + raw[20 + jlen :]
    (tmp_path / "bad.glb").write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)
    report = khronos_validate([tmp_path / "bad.glb"], validator)[0]
    assert report["numErrors"] >= 1
    assert "ACCESSOR_MAX_MISMATCH" in {m["code"] for m in report["messages"]}


def test_the_foreign_fixtures_are_valid_gltf(tmp_path, validator):
    # the hand-made "other tool" files of test_library_foreign are themselves valid glTF
    from test_library_foreign import build_gltf, dense

    build_gltf(tmp_path / "dense.glb", [dense(4, {1: (0, 0, 0.5)})], [dense(3, {2: (0.25, 0, 0)})], names=["a"])
    build_gltf(tmp_path / "sparse.glb", [dense(4, {2: (1, 2, 3)}), dense(4, {1: (0.5, 0, 0)})],
               [dense(3, {0: (0, 0, -1)}), dense(3, {})], names=["x#1/2", "x#2/2"], sparse_first=True)
    reports = khronos_validate([tmp_path / "dense.glb", tmp_path / "sparse.glb"], validator)
    assert [r["numErrors"] for r in reports] == [0, 0], reports


def test_the_bundled_frog_validates(validator):
    from runtime.rig import load_rig

    rig = load_rig("frog")  # built into the user's cache on first use
    paths = [p for p in (rig.mesh_path, rig.library_path) if p is not None and p.suffix == ".glb"]
    assert paths
    _validate(validator, paths)
