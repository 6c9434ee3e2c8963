"""Triangle meshes in the file's exact vertex order.

Blend-shape OBJ sets are matched by vertex index, so nothing here merges, splits or
reorders vertices: OBJ is parsed line by line (``v`` and ``f``; ``f 1/2/3`` takes
the position index), quads and n-gons are fan-triangulated, PLY and glTF go through
trimesh with ``process=False`` and are checked against the file's vertex count.
"""

from __future__ import annotations

import hashlib
import math
import os
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from .errors import RigError

__all__ = ["Mesh", "MeshWarning", "load_mesh", "mesh_mismatch", "signature_mismatch", "orient", "vertex_normals",
           "displaced_normals", "read_obj_positions", "srgb_to_linear",
           "linear_to_srgb"]


@dataclass(eq=False)
class Mesh:
    """A triangle mesh.

    vertices : (V, 3) float32, in the file's order
    faces    : (F, 3) int32, counter-clockwise
    colors   : (V, 4) float32 in 0..1, optional per-vertex RGBA, **linear** RGB (glTF's
               COLOR_0 convention; 8-bit sRGB colours of PLY files are decoded on load)
    name     : where it came from (a path or a generator name), for messages
    double_sided : the renderer draws back faces too (lit from their side)
    """

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray | None = None
    name: str = "<mesh>"
    double_sided: bool = False  # show back faces (glTF material doubleSided, open meshes)
    _cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int32)
        if self.colors is not None:
            self.colors = np.ascontiguousarray(self.colors, dtype=np.float32)
        validate(self.vertices, self.faces, self.name, self.colors)

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @cached_property
    def edges(self) -> np.ndarray:
        """(E, 2) int32 unique undirected edges, each with the smaller index first, sorted."""
        f = self.faces.astype(np.int64)
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        e.sort(axis=1)
        key = np.unique(e[:, 0] * self.n_vertices + e[:, 1])
        return np.stack([key // self.n_vertices, key % self.n_vertices], axis=1).astype(np.int32)

    @cached_property
    def d_max(self) -> float:
        """Length of the bounding-box diagonal (the paper's d_max), in mesh units."""
        lo = self.vertices.min(axis=0).astype(np.float64)
        hi = self.vertices.max(axis=0).astype(np.float64)
        return float(np.linalg.norm(hi - lo))

    @cached_property
    def bounds(self) -> np.ndarray:
        """(2, 3) float64 min and max corner."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)]).astype(np.float64)

    @cached_property
    def normals(self) -> np.ndarray:
        """(V, 3) float32 area-weighted unit vertex normals of the rest shape."""
        return vertex_normals(self.vertices, self.faces)

    @cached_property
    def content_hash(self) -> str:
        """SHA-256 of positions and faces: the key of every per-mesh cache (distances, lines)."""
        h = hashlib.sha256()
        h.update(np.int64(self.n_vertices).tobytes())
        h.update(self.vertices.tobytes())
        h.update(self.faces.tobytes())
        return h.hexdigest()

    @cached_property
    def topology_hash(self) -> str:
        """SHA-256 of the vertex count and the faces: integers, the same on every machine."""
        h = hashlib.sha256()
        h.update(np.int64(self.n_vertices).tobytes())
        h.update(self.faces.astype("<i4").tobytes())
        return h.hexdigest()

    @cached_property
    def signature(self) -> str:
        """What a recorded session is bound to, tolerant of float rounding (see `signature_mismatch`):
        ``mesh-v1 V F TOPOLOGY G1 … G48 sha CONTENT``: the counts, `topology_hash`, the mean position
        of each of 16 runs of consecutive vertices (relative to the bounding box, in units of d_max,
        7 decimals), and `content_hash` (to accept sessions that recorded only that)."""
        v = self.vertices.astype(np.float64)
        lo, scale = v.min(axis=0), max(self.d_max, 1e-30)
        geometry = []
        for run in np.array_split(np.arange(self.n_vertices), SIGNATURE_RUNS):
            for c in range(3):  # math.fsum: exactly rounded, so no summation order to depend on
                geometry.append((math.fsum(v[run, c].tolist()) / max(len(run), 1) - lo[c]) / scale)
        return " ".join(["mesh-v1", str(self.n_vertices), str(self.n_faces), self.topology_hash[:16],
                         *(f"{g:.7f}" for g in geometry), "sha", self.content_hash[:16]])

    @property
    def fingerprint(self) -> dict:
        """What a library records of its base mesh: counts and ``content_hash``."""
        return {"vertices": self.n_vertices, "faces": self.n_faces, "sha256": self.content_hash}

    def to_trimesh(self):
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False, validate=False)


MESH_TOLERANCE = 1e-6  # of d_max: float32 round trips through text formats stay far below
SIGNATURE_RUNS = 16
SIGNATURE_TOLERANCE = 1e-6  # of d_max, per run mean: float rounding moves one by ~1e-8, 7 decimals by 5e-8


def signature_mismatch(recorded: str, mesh: "Mesh | str", what: str = "the session") -> str | None:
    """Why `mesh` (a Mesh, or its `Mesh.signature`) is not the mesh whose signature — or, in older
    records, `content_hash` — is `recorded`; None when it is. Counts and faces must be equal; the
    positions may differ by float rounding (another CPU or numpy build), not by a reshaped mesh:
    every run mean within SIGNATURE_TOLERANCE · d_max."""
    recorded = str(recorded).strip()
    mine = (mesh.signature if isinstance(mesh, Mesh) else str(mesh)).split()
    parts = recorded.split()
    if len(parts) == 1:  # the older form: the content hash of the exact float32 positions
        if len(recorded) >= 16 and recorded[:16] == mine[-1][:16]:
            return None
        return f"{what} was recorded on a mesh with content hash {recorded[:16]}…, this one has {mine[-1][:16]}…"
    if len(parts) != 6 + 3 * SIGNATURE_RUNS or parts[0] != "mesh-v1" or parts[-2] != "sha":
        return f"{what}: unreadable mesh signature {recorded[:40]!r}…"
    if parts[1:3] != mine[1:3]:
        return (f"{what} was recorded on a mesh of {parts[1]} vertices and {parts[2]} faces, "
                f"this one has {mine[1]} and {mine[2]}")
    if parts[3] != mine[3]:
        return f"{what} was recorded on a mesh with other faces (topology {parts[3]}, this one {mine[3]})"
    try:
        theirs = np.array([float(x) for x in parts[4:-2]])
        dev = float(np.max(np.abs(theirs - np.array([float(x) for x in mine[4:-2]]))))
    except ValueError:
        return f"{what}: unreadable mesh signature {recorded[:40]!r}…"
    if not dev <= SIGNATURE_TOLERANCE:
        return (f"{what} was recorded on a mesh with the same faces but vertices moved (by {dev:.2g} of d_max "
                f"in the mean of a run of vertices, more than {SIGNATURE_TOLERANCE:g})")
    return None


def mesh_mismatch(base: "Mesh", mesh: "Mesh", what: str = "the library") -> str | None:
    """Why `mesh` is not the mesh `base` (a library's) was made for, or None when it is.

    Motions are stored per vertex index, so the meshes must have the same vertices in
    the same order and the same faces; positions may differ by MESH_TOLERANCE · d_max
    (a mesh re-exported by another tool). A permuted or re-meshed file fails here.
    """
    if base.n_vertices != mesh.n_vertices:
        return f"{what} is for {base.n_vertices} vertices, the mesh has {mesh.n_vertices}"
    if base.content_hash == mesh.content_hash:
        return None
    dev = np.linalg.norm(base.vertices.astype(np.float64) - mesh.vertices.astype(np.float64), axis=1)
    worst = int(np.argmax(dev))
    limit = MESH_TOLERANCE * max(base.d_max, 1e-12)
    if dev[worst] > limit:
        return (f"{what}'s base mesh differs from the mesh by up to {dev[worst]:.3g} at vertex {worst} "
                f"({int((dev > limit).sum())} vertices beyond {limit:.2g}): the vertices are not the same or "
                f"not in the same order, and the motions would move the wrong vertices")
    if base.n_faces != mesh.n_faces or not np.array_equal(base.faces, mesh.faces):
        return f"{what}'s base mesh has other faces than the mesh ({base.n_faces} vs {mesh.n_faces})"
    return None


def validate(vertices: np.ndarray, faces: np.ndarray, name: str, colors: np.ndarray | None = None) -> None:
    """Raise RigError naming `name` and the problem when the arrays are not a usable mesh."""
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise RigError(f"{name}: vertices must have shape (V, 3), got {vertices.shape}")
    if vertices.shape[0] == 0:
        raise RigError(f"{name}: the mesh has no vertices")
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.shape[0] == 0:
        raise RigError(f"{name}: the mesh has no faces (triangles expected, got shape {faces.shape})")
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise RigError(f"{name}: vertex {i} is not finite ({vertices[i].tolist()}); {int(bad.sum())} such vertices")
    lo, hi = int(faces.min()), int(faces.max())
    if lo < 0 or hi >= vertices.shape[0]:
        f = int(np.flatnonzero((faces < 0).any(axis=1) | (faces >= vertices.shape[0]).any(axis=1))[0])
        raise RigError(
            f"{name}: face {f} indexes vertex {faces[f].tolist()} but the mesh has {vertices.shape[0]} vertices"
        )
    if colors is not None and colors.shape != (vertices.shape[0], 4):
        raise RigError(f"{name}: colors must have shape ({vertices.shape[0]}, 4), got {colors.shape}")


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) float32 area-weighted unit normals; isolated vertices get (0, 0, 1).

    vertices : (V, 3) positions
    """
    v = np.asarray(vertices, dtype=np.float32)
    tri = v[faces]  # (F, 3, 3)
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    out = np.where(length > 0, n / np.maximum(length, 1e-30), np.array([0, 0, 1], np.float32))
    return out.astype(np.float32)


class MeshWarning(UserWarning):
    """A mesh loads, but not as it was written (faces turned around, drawn two-sided)."""


def orient(mesh: Mesh) -> Mesh:
    """Check the winding of a freshly loaded mesh; fix what can be fixed, warn about it.

    * closed and consistently wound but inside out (negative volume): every face is
      turned around (MeshWarning) — culling would otherwise hide the front;
    * open, or wound inconsistently: drawn double-sided (back faces are not culled and are
      lit from their side), with a MeshWarning for inconsistent winding;
    * a glTF material's doubleSided is kept as the file says.
    """
    f = mesh.faces.astype(np.int64)
    n = mesh.n_vertices
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = directed[:, 0] * n + directed[:, 1]
    _, dup = np.unique(key, return_counts=True)
    consistent = not (dup > 1).any()  # a directed edge used twice: two neighbours disagree
    und = np.sort(directed, axis=1)
    _, per_edge = np.unique(und[:, 0] * n + und[:, 1], return_counts=True)
    closed = bool((per_edge == 2).all())
    if not consistent:
        warnings.warn(f"{mesh.name}: faces are wound inconsistently ({int((dup > 1).sum())} edges are used twice in "
                      "the same direction); drawing it double-sided", MeshWarning, stacklevel=2)
        mesh.double_sided = True
        return mesh
    if not closed:
        mesh.double_sided = True  # an open surface shows its back: nothing to cull
        return mesh
    v = mesh.vertices.astype(np.float64)
    volume = float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum()) / 6.0
    if volume < 0:
        warnings.warn(f"{mesh.name}: every face is wound clockwise (the mesh is inside out); "
                      "turned them around", MeshWarning, stacklevel=2)
        return Mesh(mesh.vertices, f[:, [0, 2, 1]], colors=mesh.colors, name=mesh.name,
                    double_sided=mesh.double_sided)
    return mesh


def srgb_to_linear(c) -> np.ndarray:
    """sRGB-encoded values in 0..1 → linear light (IEC 61966-2-1), float64 array."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c) -> np.ndarray:
    """Linear light in 0..1 → sRGB-encoded values (IEC 61966-2-1), float64 array."""
    c = np.clip(np.asarray(c, np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def displaced_normals(vertices: np.ndarray, faces: np.ndarray, indices: np.ndarray,
                      offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertex normals of a mesh displaced on a sparse support, computed locally.

    vertices : (V, 3), faces : (F, 3), indices : (m,) sorted support, offsets : (S, m, 3)
    Returns local (n,) int64 vertex ids (the support's faces' vertices and their
    neighbours), ring (n,) bool (vertices whose normal can change: the support and its
    one-ring) and normals (S + 1, n, 3) float32 at rest (0) and at each sample.
    Only the faces touching the ring are summed, so a motion costs its region, not the mesh.
    """
    n_vertices = vertices.shape[0]
    moved = np.zeros(n_vertices, bool)
    moved[indices] = True
    ring = np.zeros(n_vertices, bool)
    ring[faces[moved[faces].any(axis=1)].ravel()] = True
    # every face incident to a ring vertex: a ring vertex's normal needs all its faces
    local_faces = faces[ring[faces].any(axis=1)]
    local, inverse = np.unique(local_faces, return_inverse=True)
    local_faces = inverse.reshape(-1, 3).astype(np.int32)
    pos = np.repeat(np.asarray(vertices, np.float32)[local][None], offsets.shape[0] + 1, axis=0)
    pos[1:, np.searchsorted(local, indices)] += offsets
    normals = np.stack([vertex_normals(p, local_faces) for p in pos])
    return local, ring[local], normals


# ----------------------------------------------------------------------------- loading


def load_mesh(path: str | os.PathLike, gltf_mesh: str | None = None) -> Mesh:
    """Load OBJ, PLY, glTF or GLB keeping the file's vertex order; RigError on any problem.

    gltf_mesh : which mesh (or node) of a glTF scene, by name, when it has several
    """
    p = Path(path)
    if not p.exists():
        raise RigError(f"{p}: mesh file not found")
    if p.stat().st_size == 0:
        raise RigError(f"{p}: the mesh file is empty")
    ext = p.suffix.lower()
    if ext == ".obj":
        vertices, faces = read_obj(p)
        return orient(Mesh(vertices, faces, name=str(p)))
    if ext == ".ply":
        return orient(_load_trimesh(p, "ply"))
    if ext in (".glb", ".gltf"):
        return orient(_load_gltf(p, gltf_mesh))
    raise RigError(f"{p}: unknown mesh format '{ext}' (expected .obj, .ply, .gltf or .glb)")


def read_obj(path: Path, with_faces: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Positions (V,3) and fan-triangulated faces (F,3) exactly as the OBJ's ``v``/``f`` lines.

    with_faces : False reads positions only (blend-shape target files) and returns (V,3), (0,3)
    A face index must name a vertex of the file: 1..V, or -1..-n for the n vertices read so far
    (indices past the vertices read so far are checked once the file is read).
    """
    verts: list[list[float]] = []
    faces: list[tuple[int, int, int]] = []
    ahead: list[tuple[int, str, int]] = []  # (line, token, index) of faces naming vertices not read yet
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise RigError(f"{path}: cannot read: {exc}") from exc
    for lineno, line in enumerate(text.splitlines(), 1):
        if line.startswith("v "):
            parts = line.split()
            try:
                verts.append([float(parts[1]), float(parts[2]), float(parts[3])])
            except (IndexError, ValueError):
                raise RigError(f"{path}:{lineno}: bad vertex line {line.strip()!r} (expected 'v x y z')") from None
        elif with_faces and line.startswith("f "):
            idx = []
            for tok in line.split()[1:]:
                head = tok.split("/", 1)[0]
                try:
                    i = int(head)
                except ValueError:
                    raise RigError(f"{path}:{lineno}: bad face index {tok!r}") from None
                # OBJ indices are 1-based; negative ones count back from the last vertex so far.
                k = i - 1 if i > 0 else len(verts) + i
                if i == 0 or k < 0:
                    raise RigError(f"{path}:{lineno}: face index {head} names no vertex (OBJ counts vertices from "
                                   f"1, or back from -1; {len(verts)} vertices so far)")
                if k >= len(verts):
                    ahead.append((lineno, head, k))
                idx.append(k)
            if len(idx) < 3:
                raise RigError(f"{path}:{lineno}: a face needs at least 3 vertices, got {len(idx)}")
            for k in range(1, len(idx) - 1):
                faces.append((idx[0], idx[k], idx[k + 1]))
    if not verts:
        raise RigError(f"{path}: no vertices ('v' lines) in the OBJ file")
    for lineno, head, k in ahead:
        if k >= len(verts):
            raise RigError(f"{path}:{lineno}: face index {head} names no vertex (the file has {len(verts)} vertices)")
    if with_faces and not faces:
        raise RigError(f"{path}: the mesh has no faces ('f' lines)")
    return (np.asarray(verts, np.float64).astype(np.float32),
            np.asarray(faces, np.int64).reshape(-1, 3).astype(np.int32))


def read_obj_positions(path: str | os.PathLike) -> np.ndarray:
    """(V, 3) float32 positions of an OBJ in file order; faces may be absent (target files)."""
    p = Path(path)
    if not p.exists():
        raise RigError(f"{p}: file not found")
    out = read_obj(p, with_faces=False)[0]
    if not np.isfinite(out).all():
        raise RigError(f"{p}: vertex positions contain NaN or inf")
    return out


def _load_trimesh(path: Path, kind: str) -> Mesh:
    import trimesh

    try:
        tm = trimesh.load(str(path), file_type=kind, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        raise RigError(f"{path}: cannot parse {kind.upper()} file: {exc}") from exc
    verts = np.asarray(getattr(tm, "vertices", np.zeros((0, 3))))
    faces = np.asarray(getattr(tm, "faces", np.zeros((0, 3))))
    if len(faces) == 0:  # a point cloud (element face 0, or none): trimesh may drop its vertices too
        n_v, n_f = _ply_count(path, "vertex"), _ply_count(path, "face")
        if n_f not in ("0", "no"):
            raise RigError(f"{path}: cannot parse PLY file: its header promises {n_v} vertices and {n_f} faces, "
                           f"{len(verts)} and 0 were read (a truncated file?)")
        raise RigError(f"{path}: the PLY file has no faces ({n_v} vertices, {n_f} faces): "
                       "a mesh of triangles or polygons is needed")
    colors = None
    vc = getattr(getattr(tm, "visual", None), "vertex_colors", None)
    if vc is not None and len(vc) == len(verts) and getattr(tm.visual, "kind", None) == "vertex":
        colors = np.asarray(vc, np.float32) / 255.0
        colors[:, :3] = srgb_to_linear(colors[:, :3])  # PLY's 8-bit colours are display (sRGB) values
    return Mesh(verts, faces, colors=colors, name=str(path))


def _ply_count(path: Path, element: str) -> str:
    """The count a PLY header gives an element ("element vertex 3"), for messages; "no" when absent."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096).split(b"end_header", 1)[0]
    except OSError:
        return "?"
    for line in head.splitlines():
        words = line.split()
        if len(words) == 3 and words[0] == b"element" and words[1] == element.encode():
            return words[2].decode(errors="replace")
    return "no"


def _load_gltf(path: Path, name: str | None = None) -> Mesh:
    # Our own library files and any glTF: the scene's mesh (the one with morph targets, or
    # the only one), its primitives merged and the node transforms applied (gltf.scene_mesh).
    from .gltf import read_gltf, scene_mesh

    sm = scene_mesh(read_gltf(path), name)
    return Mesh(sm.vertices, sm.faces, colors=sm.colors, name=str(path), double_sided=sm.double_sided)
