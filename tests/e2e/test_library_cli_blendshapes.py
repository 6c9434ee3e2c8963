"""A real morph-target set made by another tool, through ``mimesys library import`` and ``render``.

Data: the Khronos sample "AnimatedMorphCube" (exported by glTF Tools for Unity: 24
vertices, targets "thin" and "angle"), fetched by tests/data/fetch_blendshapes.sh from
Debian's assimp-testmodels package into the git-ignored cache. The glTF is read here
with plain json + numpy (not runtime.gltf) and written out as a blend-shape OBJ set:
neutral.obj (with faces) and one OBJ per target holding neutral + target delta. That
set is imported by the CLI and must reproduce each target to 1e-6·d_max and linear
combinations to 1e-5·d_max — through the Library, and through ``mimesys render
--positions``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import fetched_blendshapes, render_positions, write_obj

REPO = Path(__file__).resolve().parents[2]
CTYPES = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
SIZES = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}


def mimesys(*args) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "runtime.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=REPO, env=env, timeout=600, check=False)


@pytest.fixture(scope="module")
def morph_cube() -> Path:
    return fetched_blendshapes("AnimatedMorphCube/AnimatedMorphCube.gltf")


def read_morph_set(path: Path):
    """(neutral (V,3) float32, faces (F,3), {name: target positions (V,3) float32}) of mesh 0, primitive 0."""
    doc = json.loads(path.read_text())
    buffers = [(path.parent / b["uri"]).read_bytes() for b in doc["buffers"]]

    def accessor(i):
        a = doc["accessors"][i]
        bv = doc["bufferViews"][a["bufferView"]]
        dt = np.dtype(CTYPES[a["componentType"]])
        n = SIZES[a["type"]]
        assert bv.get("byteStride", dt.itemsize * n) == dt.itemsize * n  # tightly packed in this file
        start = bv.get("byteOffset", 0) + a.get("byteOffset", 0)
        return np.frombuffer(buffers[bv["buffer"]], dt, a["count"] * n, start).reshape(a["count"], n)

    (prim,) = doc["meshes"][0]["primitives"]
    neutral = accessor(prim["attributes"]["POSITION"]).astype(np.float32)
    faces = accessor(prim["indices"]).reshape(-1, 3)
    targets = {}
    for t in prim["targets"]:
        name = doc["accessors"][t["POSITION"]]["name"]
        targets[name] = (neutral.astype(np.float64) + accessor(t["POSITION"])).astype(np.float32)
    return neutral, faces, targets


@pytest.fixture(scope="module")
def imported(morph_cube, tmp_path_factory):
    neutral, faces, targets = read_morph_set(morph_cube)
    assert neutral.shape == (24, 3) and sorted(targets) == ["angle", "thin"]
    d = tmp_path_factory.mktemp("morphcube")
    write_obj(d / "neutral.obj", neutral, faces)
    objs = [write_obj(d / f"{name}.obj", pos) for name, pos in targets.items()]
    r = mimesys("library", "import", d / "neutral.obj", *objs, "-o", d / "lib.glb")
    assert r.returncode == 0, r.stderr
    d_max = float(np.linalg.norm(neutral.max(0).astype(np.float64) - neutral.min(0)))
    return d, neutral, targets, d_max


def test_each_target_is_reproduced(imported):
    from runtime.library import read_library

    d, neutral, targets, d_max = imported
    lib = read_library(d / "lib.glb")
    assert lib.names == list(targets)
    for name, pos in targets.items():
        got = neutral.astype(np.float64) + lib[name].dense(len(neutral), 1.0)
        err = np.abs(got - pos.astype(np.float64)).max()
        print(f"{name}: support {lib[name].support}/{len(neutral)}, max error {err / d_max:.2e}·d_max")
        assert err <= 1e-6 * d_max


def test_linear_combinations(imported):
    from runtime.library import read_library

    d, neutral, targets, d_max = imported
    lib = read_library(d / "lib.glb")
    deltas = np.stack([targets[n].astype(np.float64) - neutral for n in lib.names])
    rng = np.random.default_rng(0)
    worst = 0.0
    for w in rng.uniform(0, 1, (50, len(lib))):
        want = np.tensordot(w, deltas, axes=1)
        worst = max(worst, float(np.abs(lib.displacement(w) - want).max()))
    print(f"linear combinations: max error {worst / d_max:.2e}·d_max")
    assert worst <= 1e-5 * d_max


def _node_linear(node: dict) -> np.ndarray:
    """The 3x3 linear part of a glTF node's TRS, from the spec: R(quaternion x, y, z, w) · S."""
    x, y, z, w = node.get("rotation", [0, 0, 0, 1])
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return r @ np.diag(node.get("scale", [1, 1, 1]))


def test_the_gltf_itself_reads_as_the_same_library(imported, morph_cube):
    """Catches: the glTF's targets read other than the exporter wrote them, or its node transform
    (a rotation and a scale of 100 in this Unity export) left off its targets."""
    from runtime.library import read_library

    d, _, _, d_max = imported
    direct = read_library(morph_cube)  # names from the Unity exporter's accessor names, placed by its node
    ours = read_library(d / "lib.glb")  # from the raw mesh-space accessors
    assert direct.names == ours.names
    node = json.loads(morph_cube.read_text())["nodes"][0]
    linear = _node_linear(node)
    for a, b in zip(direct, ours):
        np.testing.assert_allclose(a.dense(24), b.dense(24) @ linear.T, rtol=0, atol=1e-6 * d_max * 100)


def test_through_mimesys_render_positions(imported):
    d, neutral, targets, d_max = imported
    names = list(targets)
    rng = np.random.default_rng(1)
    rows = np.concatenate([np.eye(len(names)), rng.uniform(0, 1, (6, len(names))), np.zeros((1, len(names)))])
    (d / "rig.toml").write_text('name = "morphcube"\nmesh = "neutral.obj"\nlibrary = "lib.glb"\n')
    positions = render_positions(d, names, rows)
    assert positions.shape == (len(rows), 24, 3) and positions.dtype == np.float32
    deltas = np.stack([targets[n].astype(np.float64) - neutral for n in names])
    for i, w in enumerate(rows):
        want = neutral + np.tensordot(w, deltas, axes=1)
        err = float(np.abs(positions[i] - want).max())
        limit = 1e-6 if np.count_nonzero(w) == 1 and w.max() == 1 else 1e-5
        print(f"render frame {i}: max error {err / d_max:.2e}·d_max")
        assert err <= limit * d_max, (i, w, err / d_max)
