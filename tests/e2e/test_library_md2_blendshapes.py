"""A real vertex-animation set — Irrlicht's "Sydney" (Quake II MD2, 198 key frames of one
mesh) — imported as a blend-shape OBJ set and reproduced through ``mimesys render --positions``.

The MD2 is parsed here from its published layout (header of 17 int32; triangles of
3 + 3 int16; frames of scale, translate, name[16] and per vertex 3 uint8 + a normal
index) with plain numpy, independent of the runtime. Frame 0 is the neutral; a spread
of later frames are the targets (whole-body deformations: dense, large, real).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import fetched_blendshapes, render_positions, write_obj

REPO = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "runtime.cli"]


def mimesys(*args):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=600, cwd=REPO)


@pytest.fixture(scope="module")
def md2_path() -> Path:
    return fetched_blendshapes("sydney/sydney.md2")


def read_md2(path: Path):
    """(frames (N, V, 3) float32 positions, names [N], triangles (T, 3))."""
    raw = path.read_bytes()
    h = np.frombuffer(raw, "<i4", 17)
    assert raw[:4] == b"IDP2" and h[1] == 8
    framesize, n_verts, n_tris, n_frames = int(h[4]), int(h[6]), int(h[8]), int(h[10])
    ofs_tris, ofs_frames = int(h[13]), int(h[14])
    tris = np.frombuffer(raw, "<i2", n_tris * 6, ofs_tris).reshape(n_tris, 6)[:, :3].astype(np.int64)
    frames, names = [], []
    for f in range(n_frames):
        o = ofs_frames + f * framesize
        scale = np.frombuffer(raw, "<f4", 3, o)
        translate = np.frombuffer(raw, "<f4", 3, o + 12)
        names.append(raw[o + 24 : o + 40].split(b"\0")[0].decode("ascii"))
        v = np.frombuffer(raw, np.uint8, n_verts * 4, o + 40).reshape(n_verts, 4)[:, :3]
        frames.append((v * scale + translate).astype(np.float32))
    return np.stack(frames), names, tris


@pytest.fixture(scope="module")
def imported(md2_path, tmp_path_factory):
    frames, names, tris = read_md2(md2_path)
    assert frames.shape == (198, 342, 3) and tris.shape == (679, 3)
    d = tmp_path_factory.mktemp("sydney")
    pick = list(range(10, 198, 12))  # 16 key frames across stand, run, attack, pain, jump, ...
    targets = {names[i]: frames[i] for i in pick}
    assert len(set(targets)) == len(pick)
    write_obj(d / "neutral.obj", frames[0], tris)
    objs = [write_obj(d / f"{n}.obj", p) for n, p in targets.items()]
    r = mimesys("library", "import", d / "neutral.obj", *objs, "-o", d / "lib.glb")
    assert r.returncode == 0, r.stderr
    (d / "rig.toml").write_text('name = "sydney"\nmesh = "neutral.obj"\nlibrary = "lib.glb"\n')
    neutral = frames[0].astype(np.float64)
    d_max = float(np.linalg.norm(neutral.max(0) - neutral.min(0)))
    return d, neutral, targets, d_max


def test_targets_and_combinations_through_render_positions(imported):
    d, neutral, targets, d_max = imported
    names = list(targets)
    k = len(names)
    rng = np.random.default_rng(2)
    rows = np.concatenate([np.eye(k), rng.uniform(0, 1, (8, k)) / 4, np.zeros((1, k))])
    positions = render_positions(d, names, rows).astype(np.float64)
    assert positions.shape == (len(rows), len(neutral), 3)
    deltas = np.stack([targets[n].astype(np.float64) - neutral for n in names])
    worst_target = worst_combo = 0.0
    for i, w in enumerate(rows):
        err = float(np.abs(positions[i] - (neutral + np.tensordot(w, deltas, axes=1))).max()) / d_max
        if i < k:
            worst_target = max(worst_target, err)
        else:
            worst_combo = max(worst_combo, err)
    print(f"sydney: {len(neutral)} vertices, {k} targets; max error targets {worst_target:.2e}·d_max, "
          f"combinations {worst_combo:.2e}·d_max")
    assert worst_target <= 1e-6
    assert worst_combo <= 1e-5
