"""Small builders shared by tests (no fixtures with hidden state)."""

from __future__ import annotations

import numpy as np


def sphere(subdivisions: int = 3, colors: bool = True):
    import trimesh

    from runtime.mesh import Mesh

    ico = trimesh.creation.icosphere(subdivisions)
    col = None
    if colors:
        col = np.ones((len(ico.vertices), 4), np.float32)
        col[:, :3] = [0.4, 0.75, 0.3]
    return Mesh(ico.vertices, ico.faces, colors=col, name="icosphere")


def random_library(mesh, n_motions: int = 9, seed: int = 0, normals: bool = True, radius: float = 0.7):
    """Motions with S in {1, 2, 3, 4}, ball supports, mixed clamps."""
    from runtime.motion import BasicMotion, Library

    rng = np.random.default_rng(seed)
    lib = Library(mesh.n_vertices)
    clamps = [(0.0, 1.0), (-0.5, 1.5), (-1.0, 2.0), (0.2, 0.8)]
    for k in range(n_motions):
        s = 1 + k % 4
        c = mesh.vertices[rng.integers(mesh.n_vertices)]
        d = np.linalg.norm(mesh.vertices - c, axis=1)
        idx = np.flatnonzero(d < radius).astype(np.int32)
        off = rng.normal(0, 0.05, (s, len(idx), 3))
        nrm = rng.normal(0, 0.1, (s, len(idx), 3)) if normals else None
        lib.add(BasicMotion(f"m{k}", idx, off, normal_offsets=nrm, clamp=clamps[k % 4]))
    return lib


def reference_displacement(library, weights) -> tuple[np.ndarray, np.ndarray]:
    """float64 (V, 3) position and normal displacement straight from the definitions:
    clamp the weight, find the polyline segment of p (samples p(j/S), p(0) = 0), and
    interpolate linearly on it; below 0 the first segment and above 1 the last extends."""
    v = library.n_vertices
    dp = np.zeros((v, 3))
    dn = np.zeros((v, 3))
    for m, w in zip(library, weights):
        lo, hi = m.clamp
        w = min(max(float(w), lo), hi)
        s = m.segments
        for arr, out in ((m.offsets, dp), (m.normal_offsets, dn)):
            if arr is None:
                continue
            pts = np.concatenate([np.zeros((1,) + arr.shape[1:]), arr.astype(np.float64)])  # p(0..S)
            x = w * s
            j = int(np.floor(x))
            j = min(max(j, 0), s - 1)  # segment [j, j+1], extended at the ends
            t = x - j
            out[m.indices] += (1 - t) * pts[j] + t * pts[j + 1]
    return dp, dn


def write_obj(path, verts, faces=None):
    """An OBJ with `v` lines (and 1-based `f` lines); %.9g round-trips float32 exactly."""
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in verts]
    if faces is not None:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def fetched_blendshapes(relative: str):
    """A file of the real blend-shape sets (tests/data/fetch_blendshapes.sh fetches them into
    the cache on first use); skips the test with the reason when they cannot be had."""
    import os
    import subprocess
    from pathlib import Path

    import pytest

    repo = Path(__file__).resolve().parents[1]
    fetch = repo / "tests" / "data" / "fetch_blendshapes.sh"
    cache = Path(os.environ.get("MIMESYS_CACHE", repo / ".cache" / "mimesys")) / "blendshapes"
    path = cache / relative
    if not path.exists():
        r = subprocess.run(["bash", str(fetch), str(cache)], capture_output=True, text=True, timeout=600)
        if r.returncode != 0 or not path.exists():
            pytest.skip(f"real blend-shape set not available ({fetch.name}: {r.stderr.strip() or r.returncode})")
    return path


def render_positions(rig_dir, names, rows):
    """Run ``mimesys render RIG --positions`` on a timeline with one row per second at --fps 1,
    so frame i is row i exactly; returns positions (frames, V, 3) float32."""
    import subprocess
    import sys

    csv = rig_dir / "weights.csv"
    csv.write_text("time," + ",".join(names) + "\n"
                   + "".join(f"{i}," + ",".join(f"{x:.17g}" for x in row) + "\n" for i, row in enumerate(rows)))
    out = rig_dir / "positions.npz"
    r = subprocess.run([sys.executable, "-m", "runtime.cli", "render", str(rig_dir), "--weights", str(csv),
                        "--output", "null://", "--fps", "1", "--positions", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    with np.load(out, allow_pickle=False) as z:
        return z["positions"]
