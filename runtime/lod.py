"""Levels of detail: a reduced mesh bound to the full one, for renderers that cannot draw the full mesh
in a frame (``--lod auto|0|1|2``).

Level 0 is the full mesh. Level L > 0 keeps about ``KEEP[L]`` of its triangles: the full mesh is
decimated by quadric edge collapse (Garland and Heckbert; the ``fast-simplification`` package,
``pip install mimesys[lod]``), but for small pieces painted with detail, drawn whole (`kept_whole`:
the Frog's eyeballs, whose pupils a decimation smears), and every vertex p of the
reduced mesh is then bound, once, to its nearest triangle (a, b, c) of the same component of the
full mesh: the closest point q = β_a a + β_b b + β_c c (`evolution.attach.closest_on_triangles`,
the surface attachment's machinery, without its offset frame: the vertex *is* q). So the reduced
vertex i is row i of a sparse (n, V) matrix B with three entries, x_lod = B x_full, for the rest
pose and for every pose: the binding is linear, so a motion's samples on the reduced mesh are B
times its samples on the full mesh (``offsets_lod[s] = B @ offsets[s]``) and any blend of them
is B times the same blend of the full motions. The renderer draws the reduced mesh and its bound
motions as an ordinary mesh with morph targets; the Basic Motions and the library stay exactly
those of the full mesh, which is what weights, takes and ``--positions`` are computed on. Vertex
colours are bound the same way; normals are the reduced surface's own (the blender computes them).

``auto`` picks 0 where nothing is drawn or the renderer is a GPU's, and on a software renderer
(llvmpipe) the least reduction that brings the mesh to at most `AUTO_TRIANGLES` triangles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import Mesh
from .motion import BasicMotion, Library
from .parts import components

__all__ = ["Lod", "KEEP", "kept_whole", "level_triangles", "LOD_CHOICES", "AUTO_TRIANGLES", "parse_lod", "build_lod",
           "choose_level", "for_drawing"]

KEEP = {1: 0.25, 2: 0.0625}
"""Fraction of the full mesh's triangles each level keeps (about: the decimation stops near it)."""
LOD_CHOICES = ("auto", "0", "1", "2")
AUTO_TRIANGLES = 30_000
"""On a software renderer, `auto` reduces a mesh with more triangles than this, to the first level with
at most this many (`level_triangles`): the Frog (69,200) to level 1 (24,980: its head at a quarter, its
eyeballs whole)."""


def parse_lod(text) -> str | int:
    """``auto`` or a level 0, 1, 2 (argparse type)."""
    t = str(text).strip().lower()
    if t not in LOD_CHOICES:
        raise ValueError(f"--lod {text!r}: expected one of {', '.join(LOD_CHOICES)}")
    return t if t == "auto" else int(t)


@dataclass(eq=False)
class Lod:
    """A level of detail of `full`: `mesh` (n vertices), vertex i = Σ_k bary[i, k] · full[triangles[i, k]].

    library : the full library's motions bound to `mesh` (same names, order and clamps)
    faces   : (n,) int64 the full mesh's face each vertex is bound to
    """

    level: int
    full: Mesh
    mesh: Mesh
    library: Library
    triangles: np.ndarray
    bary: np.ndarray
    faces: np.ndarray

    def matrix(self):
        """B: the (n, V) float64 binding matrix, x_lod = B @ x_full."""
        import scipy.sparse  # scipy: in the lod extra (the CLI parses --lod without it)

        n = len(self.bary)
        return scipy.sparse.csr_matrix((self.bary.ravel(), (np.repeat(np.arange(n), 3), self.triangles.ravel())),
                                       shape=(n, self.full.n_vertices))

    def place(self, x: np.ndarray) -> np.ndarray:
        """(..., n, 3) float64 positions of the reduced mesh on full-mesh positions x (..., V, 3)."""
        x = np.asarray(x, np.float64)
        t = x[..., self.triangles, :]  # (..., n, 3, 3)
        return np.einsum("nk,...nkc->...nc", self.bary, t)


def _bind(points: np.ndarray, v: np.ndarray, faces: np.ndarray, face_ids: np.ndarray):
    """(face ids (p,), β (p, 3)) of the nearest of `face_ids` (rows of `faces`) to each of `points`: exact
    (every triangle that may be nearer than the nearest corner is a candidate), ties to the lower face."""
    from scipy.spatial import cKDTree

    from evolution.attach import closest_on_triangles

    f = faces[face_ids]
    tri_v = v[f]  # (F, 3, 3)
    centroid = tri_v.mean(axis=1)
    spread = float(np.linalg.norm(tri_v - centroid[:, None, :], axis=2).max())
    corners = np.unique(f)
    d0 = cKDTree(v[corners]).query(points, workers=1)[0]
    lists = cKDTree(centroid).query_ball_point(points, d0 + spread * (1 + 1e-9) + 1e-12, workers=1)
    counts = np.array([len(c) for c in lists])
    rows = np.repeat(np.arange(len(points)), counts)
    cand = np.concatenate([np.asarray(c, np.int64) for c in lists])
    beta = closest_on_triangles(points[rows], tri_v[cand, 0], tri_v[cand, 1], tri_v[cand, 2])
    q = np.einsum("nk,nkc->nc", beta, tri_v[cand])
    dist = np.linalg.norm(points[rows] - q, axis=1)
    order = np.lexsort((cand, dist, rows))
    first = order[np.searchsorted(rows[order], np.arange(len(points)))]
    return face_ids[cand[first]], beta[first]


def _decimate(mesh: Mesh, keep: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (n, 3) float64, faces (m, 3), component of each point (n,)) of the decimated mesh."""
    try:
        import fast_simplification as fs
    except ImportError as exc:  # pragma: no cover - an install without the extra
        raise RuntimeError("--lod 1 or 2 needs the fast-simplification package: pip install 'mimesys[lod]'") \
            from exc
    v = mesh.vertices.astype(np.float64)
    comp = components(mesh)
    whole = kept_whole(mesh)
    cut = ~whole[comp[mesh.faces[:, 0]]]  # the faces decimated
    pts, tris, collapses = fs.simplify(v, mesh.faces[cut], target_reduction=1.0 - keep, return_collapses=True)
    _, tris2, to_lod = fs.replay_simplification(mesh.vertices, mesh.faces[cut], collapses)
    if tris2.shape != tris.shape or (tris2 != tris).any():  # pragma: no cover - a library change
        raise RuntimeError("fast-simplification: the replayed decimation differs from the decimation")
    lod_comp = np.full(len(pts), -1, np.int64)
    ok = to_lod >= 0
    lod_comp[to_lod[ok]] = comp[ok]
    used = np.unique(tris)
    if (lod_comp[used] < 0).any():  # pragma: no cover
        raise RuntimeError("fast-simplification: a reduced vertex descends from no vertex of the mesh")
    # drop points no face uses (the library keeps them for nothing)
    new = np.full(len(pts), -1, np.int64)
    new[used] = np.arange(len(used))
    pts, tris, lod_comp = pts[used], new[tris], lod_comp[used]
    if whole.any():  # the whole pieces as they are, after the rest
        keep_v = np.flatnonzero(whole[comp])
        at = np.full(mesh.n_vertices, -1, np.int64)
        at[keep_v] = len(pts) + np.arange(len(keep_v))
        pts = np.concatenate([pts, v[keep_v]])
        tris = np.concatenate([tris, at[mesh.faces[~cut]]])
        lod_comp = np.concatenate([lod_comp, comp[keep_v]])
    return pts, tris, lod_comp


WHOLE_SHARE = 0.125
"""A piece with at most this share of the mesh's triangles whose vertex colours vary is drawn whole."""
WHOLE_CONTRAST = 0.25
"""... vary: some colour channel spans more than this (linear, 0..1) across the piece."""


def level_triangles(mesh: Mesh, level: int) -> int:
    """About how many triangles level `level` draws: its share of the decimated pieces, all of the whole ones."""
    if level == 0:
        return mesh.n_faces
    whole = kept_whole(mesh)[components(mesh)[mesh.faces[:, 0]]]
    return int(whole.sum() + round(KEEP[level] * (~whole).sum()))


def kept_whole(mesh: Mesh) -> np.ndarray:
    """(components,) bool: the pieces a level of detail draws as they are. Quadric decimation keeps the
    shape, not the colours: on a small piece painted with detail (an eyeball's iris and pupil, a
    patterned button) the few vertices left smear the paint into a blotch, for few triangles saved.
    So a piece with at most `WHOLE_SHARE` of the triangles whose colours span more than `WHOLE_CONTRAST`
    in some channel keeps all of its own; every other piece is decimated."""
    comp = components(mesh)
    n = int(comp.max()) + 1 if comp.size else 0
    out = np.zeros(n, bool)
    if mesh.colors is None or n < 2:
        return out
    faces_of = np.bincount(comp[mesh.faces[:, 0]], minlength=n)
    rgb = np.asarray(mesh.colors, np.float64)[:, :3]
    lo = np.full((n, 3), np.inf)
    hi = np.full((n, 3), -np.inf)
    np.minimum.at(lo, comp, rgb)
    np.maximum.at(hi, comp, rgb)
    return (faces_of <= WHOLE_SHARE * mesh.n_faces) & ((hi - lo).max(axis=1) > WHOLE_CONTRAST)


def _bound_motion(m: BasicMotion, tri: np.ndarray, bary: np.ndarray, n_full: int) -> BasicMotion:
    pos = np.full(n_full, -1, np.int64)
    pos[m.indices] = np.arange(len(m.indices))
    slot = pos[tri]  # (n, 3) position of each corner in the motion's support, -1 off it
    rows = np.flatnonzero((slot >= 0).any(axis=1))
    off = np.zeros((m.segments, len(rows), 3))
    src = m.offsets.astype(np.float64)
    for k in range(3):
        s = slot[rows, k]
        on = s >= 0
        off[:, on] += bary[rows[on], k][None, :, None] * src[:, s[on]]
    return BasicMotion(m.name, rows.astype(np.int32), off, None, m.clamp, dict(m.meta))


def build_lod(mesh: Mesh, library: Library, level: int) -> Lod:
    """Level `level` (1 or 2) of `mesh` with `library` bound to it; built once per mesh, library and level."""
    if level not in KEEP:
        raise ValueError(f"level of detail {level!r}: expected one of {sorted(KEEP)} (0 is the full mesh)")
    key = ("lod", level, id(library))
    hit = mesh._cache.get(key)
    if hit is not None and hit.library_source is library:
        return hit.lod
    pts, faces, comp = _decimate(mesh, KEEP[level])
    v = mesh.vertices.astype(np.float64)
    face_comp = components(mesh)[mesh.faces[:, 0]]
    face_of = np.empty(len(pts), np.int64)
    bary = np.empty((len(pts), 3))
    for c in np.unique(comp):
        sel = np.flatnonzero(comp == c)
        face_of[sel], bary[sel] = _bind(pts[sel], v, mesh.faces, np.flatnonzero(face_comp == c))
    tri = mesh.faces[face_of].astype(np.int64)
    x = np.einsum("nk,nkc->nc", bary, v[tri])
    colors = None
    if mesh.colors is not None:
        colors = np.clip(np.einsum("nk,nkc->nc", bary, mesh.colors[tri].astype(np.float64)), 0.0, 1.0)
    reduced = Mesh(x, faces, colors, name=f"{mesh.name} (level of detail {level})", double_sided=mesh.double_sided)
    lib = Library(len(x), (_bound_motion(m, tri, bary, mesh.n_vertices) for m in library),
                  meta={**library.meta, "lod": level})
    lod = Lod(level, mesh, reduced, lib, tri, bary, face_of)
    mesh._cache[key] = _Cached(library, lod)
    return lod


@dataclass(eq=False)
class _Cached:
    library_source: Library
    lod: Lod


def choose_level(request, ctx, mesh: Mesh) -> tuple[int, str]:
    """(level, why) for ``--lod`` `request` ("auto" or 0, 1, 2) with GL context `ctx` (None: nothing drawn)."""
    if request != "auto":
        level = int(request)
        if level != 0 and level not in KEEP:
            raise ValueError(f"--lod {request!r}: expected one of {', '.join(LOD_CHOICES)}")
        return level, "requested by --lod"
    if ctx is None:
        return 0, "auto: nothing is drawn"
    from .gl import is_software, renderer_name

    if not is_software(ctx):
        return 0, f"auto: {renderer_name(ctx)} draws the full mesh"
    if mesh.n_faces <= AUTO_TRIANGLES:
        return 0, f"auto: {mesh.n_faces} triangles are few enough for {renderer_name(ctx)}"
    level = next((k for k in sorted(KEEP) if level_triangles(mesh, k) <= AUTO_TRIANGLES), max(KEEP))
    return level, (f"auto: {renderer_name(ctx)} is a software renderer and the mesh has {mesh.n_faces} "
                   f"triangles (more than {AUTO_TRIANGLES})")


def for_drawing(mesh: Mesh, library: Library, request, ctx) -> tuple[Mesh, Library, int, str]:
    """(mesh, library, level, why): what a renderer draws for ``--lod`` `request` (0: the full mesh itself)."""
    level, why = choose_level(request if request is not None else 0, ctx, mesh)
    if level == 0:
        return mesh, library, 0, why
    lod = build_lod(mesh, library, level)
    return lod.mesh, lod.library, level, why
