"""Deterministic synthetic meshes for tests and benchmarks (no files, no randomness).

- ``geodesic_sphere(f)``: the icosahedron with every face cut into f² triangles and the
  points pushed onto the unit sphere: 10·f² + 2 vertices (f = 45 → 20,252). The
  icosahedron (0, ±1, ±φ) and its cyclic permutations is mirror-symmetric in x, y and z,
  and the subdivision commutes with those mirrors, so the mesh and its triangulation are
  exactly symmetric (a reflected vertex lands bit-for-bit on another vertex).
- ``head(f)``: that sphere scaled to an ellipsoid "head" (still x-symmetric).
- ``two_spheres(f)``: two disjoint spheres in one mesh (surface distance between them is ∞).
- ``write_rig(directory, mesh, lines, ...)``: a rig directory (rig.toml + OBJ) for tests.
- ``make_multipiece_head(out_dir)``: a rig of a head in pieces (skin with lids and a mouth, eyeballs,
  teeth, lash strips, ``[[attach]]`` entries): `evolution.multipiece`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from runtime.mesh import Mesh

__all__ = ["geodesic_sphere", "head", "two_spheres", "mirror_map", "nearest_vertex", "write_rig", "write_obj",
           "make_multipiece_head"]

_PHI = (1.0 + 5.0**0.5) / 2.0


def _icosahedron() -> tuple[np.ndarray, np.ndarray]:
    v = []
    for a in (-1.0, 1.0):
        for b in (-_PHI, _PHI):
            v += [(0.0, a, b), (a, b, 0.0), (b, 0.0, a)]
    verts = np.array(v)
    # faces: every triple of mutually adjacent vertices (edge length 2)
    d = np.linalg.norm(verts[:, None] - verts[None], axis=2)
    adj = np.isclose(d, 2.0)
    faces = []
    for i in range(12):
        for j in range(i + 1, 12):
            for k in range(j + 1, 12):
                if adj[i, j] and adj[j, k] and adj[i, k]:
                    tri = [i, j, k]
                    n = np.cross(verts[j] - verts[i], verts[k] - verts[i])
                    if np.dot(n, verts[i]) < 0:
                        tri = [i, k, j]
                    faces.append(tri)
    return verts / np.linalg.norm(verts, axis=1, keepdims=True), np.array(faces)


def geodesic_sphere(frequency: int) -> Mesh:
    """Unit geodesic sphere with 10·f² + 2 vertices, exactly mirror-symmetric in x, y, z."""
    f = int(frequency)
    if f < 1:
        raise ValueError(f"frequency must be >= 1, got {frequency}")
    base, base_faces = _icosahedron()
    points, tris = [], []
    offset = 0
    for a, b, c in base_faces:
        A, B, C = base[a], base[b], base[c]
        local = {}
        for i in range(f + 1):
            for j in range(f + 1 - i):
                local[i, j] = offset + len(local)
                points.append((i * A + j * B + (f - i - j) * C) / f)
        for i in range(f):
            for j in range(f - i):
                tris.append((local[i, j], local[i + 1, j], local[i, j + 1]))
                if i + j < f - 1:
                    tris.append((local[i + 1, j], local[i + 1, j + 1], local[i, j + 1]))
        offset += len(local)
    p = np.array(points)
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    # merge the copies on shared icosahedron edges; the rounding key makes mirror images
    # (exact negations of coordinates) merge the same way
    key = np.round(p * 1e9).astype(np.int64)
    uniq, inverse = np.unique(key, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    verts = np.zeros((len(uniq), 3))
    verts[inverse] = p
    faces = inverse[np.array(tris)]
    # orient faces outwards
    n = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    flip = (n * verts[faces[:, 0]]).sum(axis=1) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    # symmetrise positions exactly: a vertex and its mirror get bit-identical |coordinates|
    verts = _symmetrise(verts)
    return Mesh(verts.astype(np.float32), faces.astype(np.int32), name=f"geodesic_sphere({f})")


def _symmetrise(v: np.ndarray) -> np.ndarray:
    out = v.copy()
    for axis in range(3):
        m = v.copy()
        m[:, axis] = -m[:, axis]
        idx = _nearest(v, m)
        out[:, axis] = 0.5 * (out[:, axis] - out[idx, axis])
    return out


def _nearest(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    from scipy.spatial import cKDTree

    return cKDTree(points).query(queries)[1]


def head(frequency: int = 45, axes: tuple[float, float, float] = (0.8, 1.0, 0.9)) -> Mesh:
    """An ellipsoid 'head' (x = left/right, y = up, z = front) of 10·f² + 2 vertices; f = 45 → 20,252."""
    s = geodesic_sphere(frequency)
    v = s.vertices.astype(np.float64) * np.asarray(axes)
    return Mesh(v.astype(np.float32), s.faces, name=f"head({frequency})")


def two_spheres(frequency: int = 6, gap: float = 0.5) -> Mesh:
    """Two unit spheres side by side along x, `gap` apart: two connected components."""
    s = geodesic_sphere(frequency)
    v = s.vertices.astype(np.float64)
    shift = np.array([1.0 + gap / 2.0, 0.0, 0.0])
    verts = np.concatenate([v - shift, v + shift])
    faces = np.concatenate([s.faces, s.faces + len(v)])
    return Mesh(verts.astype(np.float32), faces, name=f"two_spheres({frequency})")


def mirror_map(mesh: Mesh, axis: int = 0, center: float = 0.0, tol: float = 1e-5) -> np.ndarray:
    """(V,) int: the vertex each vertex lands on when mirrored; ValueError if the mesh is not symmetric."""
    v = mesh.vertices.astype(np.float64)
    m = v.copy()
    m[:, axis] = 2.0 * center - m[:, axis]
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(v).query(m)
    if dist.max() > tol * mesh.d_max:
        raise ValueError(f"{mesh.name} is not mirror-symmetric about axis {axis} (off by {dist.max():.3g})")
    return idx


def nearest_vertex(mesh: Mesh, point) -> int:
    """Id of the vertex nearest to a point (3,)."""
    d = np.linalg.norm(mesh.vertices.astype(np.float64) - np.asarray(point, np.float64), axis=1)
    return int(np.argmin(d))


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray | None = None) -> None:
    """OBJ text with 'v' lines (repr-exact float32) and, if given, 1-based 'f' lines."""
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(vertices, np.float32).astype(float).tolist()]
    if faces is not None:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces).tolist()]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_rig(
    directory: Path,
    mesh: Mesh,
    lines: dict[str, tuple[list[int], bool]],
    *,
    material: dict | None = None,
    symmetry: dict | None = None,
    name: str = "synthetic",
) -> Path:
    """Write rig.toml + mesh.obj into `directory`; lines = {name: (anchors, closed)}. Returns the directory."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    write_obj(directory / "mesh.obj", mesh.vertices, mesh.faces)
    toml = [f'name = "{name}"', 'mesh = "mesh.obj"']
    if symmetry:
        toml.append(f'symmetry = {{ axis = "{symmetry["axis"]}", center = {float(symmetry.get("center", 0.0))!r} }}')
    toml.append("")
    toml.append("[material]")
    for k, v in (material or {}).items():
        toml.append(f"{k} = {v!r}")
    for lname, (anchors, closed) in lines.items():
        toml += ["", f"[lines.{lname}]", f"anchors = {list(map(int, anchors))}", f"closed = {'true' if closed else 'false'}"]
    (directory / "rig.toml").write_text("\n".join(toml) + "\n", encoding="utf-8")
    return directory


def make_multipiece_head(out_dir, **kw) -> Path:
    """The multi-piece head's rig directory (`evolution.multipiece.make_multipiece_head`)."""
    from .multipiece import make_multipiece_head as make

    return make(out_dir, **kw)
