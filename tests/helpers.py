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
