"""Screen ↔ mesh geometry for the 3D view: projection, rays, picking, drags, culling.

Screen coordinates are window pixels with y down; a view rectangle is
(x, y, width, height) in those pixels. Cameras are ``runtime.render.Camera``.
"""

from __future__ import annotations

import math

import numpy as np

try:  # a core dependency; the numpy expression below is the fallback and the reference
    import numba

    @numba.njit(cache=True, nogil=True, boundscheck=False)
    def _keep_faces(faces, dist, reach, facing, n_len, edges, eye_dist, keep):  # pragma: no cover - compiled
        for i in range(faces.shape[0]):
            a, b, c = faces[i, 0], faces[i, 1], faces[i, 2]
            culled = False
            for p in range(dist.shape[1]):
                if dist[a, p] + reach[a] < 0.0 and dist[b, p] + reach[b] < 0.0 and dist[c, p] + reach[c] < 0.0:
                    culled = True
                    break
            if not culled:
                delta = max(reach[a], max(reach[b], reach[c]))
                turn = 2.0 * delta * edges[i] + 4.0 * delta * delta
                margin = turn * eye_dist[i] + (n_len[i] + turn) * delta + 1e-6 * n_len[i] * eye_dist[i]
                culled = facing[i] > margin
            keep[i] = not culled

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - depends on the environment
    HAVE_NUMBA = False

__all__ = ["project", "ray", "pick_vertex", "screen_delta_to_world", "pan_target", "line_camera", "region_camera",
           "frustum_planes", "FaceCuller", "visible_faces", "pieces", "hide_groups"]


def _clip_matrix(camera, aspect: float) -> np.ndarray:
    return camera.projection(aspect).astype(np.float64) @ camera.view().astype(np.float64)


def project(camera, rect, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) window pixels and (N,) view depth (distance along the view axis) of points (N, 3)."""
    x, y, w, h = rect
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    clip = np.c_[pts, np.ones(len(pts))] @ _clip_matrix(camera, w / h).T
    ndc = clip[:, :3] / clip[:, 3:4]
    screen = np.stack([x + (ndc[:, 0] + 1.0) * 0.5 * w, y + (1.0 - ndc[:, 1]) * 0.5 * h], axis=1)
    return screen, clip[:, 3]


def ray(camera, rect, px: float, py: float) -> tuple[np.ndarray, np.ndarray]:
    """(origin (3,), unit direction (3,)) of the eye ray through window pixel (px, py)."""
    x, y, w, h = rect
    nx = 2.0 * (px - x) / w - 1.0
    ny = 1.0 - 2.0 * (py - y) / h
    inv = np.linalg.inv(_clip_matrix(camera, w / h))
    far = inv @ np.array([nx, ny, 1.0, 1.0])
    eye = np.asarray(camera.eye, np.float64)
    d = far[:3] / far[3] - eye
    return eye, d / np.linalg.norm(d)


def pick_vertex(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, direction: np.ndarray,
                prefer: np.ndarray | None = None) -> int | None:
    """The vertex of the first triangle the ray hits that is nearest to the hit point (Möller–Trumbore,
    both windings); None when the ray misses the mesh.

    vertices : (V, 3), faces : (F, 3)
    prefer   : (V,) bool, optional: the faces whose vertices are all preferred are tried first (the skin,
               ``Rig.skin_mask``: a click on a lid lands on the lid, not on a lash in front of it), the
               others only where the ray misses those
    """
    f = np.asarray(faces, np.int64)
    if prefer is not None and not np.all(prefer):
        hit = _first_hit(vertices, f[np.asarray(prefer, bool)[f].all(axis=1)], origin, direction)
        if hit is not None:
            return hit
    return _first_hit(vertices, f, origin, direction)


def _first_hit(vertices: np.ndarray, f: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> int | None:
    v = np.asarray(vertices, np.float64)
    if not len(f):
        return None
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    e1, e2 = b - a, c - a
    p = np.cross(direction, e2)
    det = (e1 * p).sum(1)
    ok = np.abs(det) > 1e-18
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin - a
    u = (s * p).sum(1) * inv
    q = np.cross(s, e1)
    w = (q @ direction) * inv
    t = (e2 * q).sum(1) * inv
    hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 0)
    if not hit.any():
        return None
    k = int(np.flatnonzero(hit)[np.argmin(t[hit])])
    point = origin + t[k] * direction
    corners = f[k]
    return int(corners[np.argmin(np.linalg.norm(v[corners] - point, axis=1))])


def screen_delta_to_world(camera, rect, at: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """(3,) the displacement, parallel to the screen at the depth of point `at`, that moves its
    projection by (dx, dy) window pixels (y down)."""
    _, _, w, h = rect
    view = camera.view().astype(np.float64)
    right, up = view[0, :3], view[1, :3]
    depth = float(-(view[2, :3] @ np.asarray(at, np.float64) + view[2, 3]))
    per_pixel = 2.0 * depth * math.tan(math.radians(camera.fov) / 2.0) / h
    return (dx * right - dy * up) * per_pixel


def pan_target(camera, rect, dx: float, dy: float) -> np.ndarray:
    """(3,) the camera target after a pan by (dx, dy) window pixels: the point under the pointer stays
    under it (the scene moves with the pointer, at the target's depth)."""
    return np.asarray(camera.target, np.float64) - screen_delta_to_world(camera, rect, camera.target, dx, dy)


def pieces(mesh) -> np.ndarray:
    """(V,) int the piece (connected component) of each vertex, numbered by size: 0 is the largest.
    Cached on the mesh. What the line editor hides while picking (lashes over a lid)."""
    got = mesh._cache.get("evolution.studio.pieces")
    if got is None:
        from scipy.sparse.csgraph import connected_components

        from ..lines import edge_graph

        _, labels = connected_components(edge_graph(mesh), directed=False)
        sizes = np.bincount(labels)
        rank = np.empty_like(sizes)
        rank[np.argsort(-sizes, kind="stable")] = np.arange(sizes.size)
        got = mesh._cache["evolution.studio.pieces"] = rank[labels]
    return got


def hide_groups(rig) -> tuple[list[str], np.ndarray]:
    """(names, group (V,) int64): what the line editor can hide while picking, and which of them each
    vertex belongs to (-1: none, the skin). Cached on the mesh.

    A rig with ``[[attach]]``: each part its entries name (``lashes_upper_l``, ``eyeball_l``, …), then
    the loose pieces of the skin (connected components no entry names, but the one holding most of
    the skin), ``piece K`` by their `pieces` rank. Without: every connected component, ``piece K``
    (K = its `pieces` rank, 0 the largest), as a bare mesh has nothing else to go by."""
    specs = list(getattr(rig, "attach", None) or [])
    mesh = rig.mesh
    key = ("evolution.studio.hide", tuple(repr(s.to_json()) for s in specs))
    got = mesh._cache.get(key)
    if got is not None:
        return got
    label = pieces(mesh).astype(np.int64)
    if not specs:
        got = ([f"piece {k}" for k in range(int(label.max()) + 1)], label)
    else:
        from runtime.parts import resolve_names

        names, group = [], np.full(mesh.n_vertices, -1, np.int64)
        for s in specs:
            for part in s.parts:
                ids = resolve_names([part], rig.parts, mesh.n_vertices, f"[[attach]] #{s.index + 1}")
                group[ids[group[ids] < 0]] = len(names)
                names.append(part)
        skin = group < 0
        main = int(np.bincount(label[skin]).argmax())
        for k in np.unique(label[skin]).tolist():
            loose = skin & (label == k)
            if k != main and not (label[~skin] == k).any():
                group[loose] = len(names)
                names.append(f"piece {k}")
        got = (names, group)
    mesh._cache[key] = got
    return got


def region_camera(mesh, points: np.ndarray, normals: np.ndarray, fov: float = 30.0, aspect: float = 1.0,
                  margin: float = 1.25, least: float = 0.02):
    """A camera framing `points` (N, 3) from between the front (+Z) and their mean normal (`normals`
    (N, 3)): their extent across the view, times `margin`, fits the picture, and at least `least`·d_max
    does. A motion's region (a lid) fills the picture instead of a fixed share of the character."""
    from runtime.render import Camera

    pts = np.asarray(points, np.float64)
    center = 0.5 * (pts.min(0) + pts.max(0))
    n = np.asarray(normals, np.float64).sum(0)
    n = n / max(np.linalg.norm(n), 1e-30) + np.array([0.0, 0.0, 1.0])
    n = n / max(np.linalg.norm(n), 1e-30) if np.linalg.norm(n) > 1e-6 else np.array([0.0, 0.0, 1.0])
    yaw = math.degrees(math.atan2(n[0], n[2]))
    pitch = float(np.clip(math.degrees(math.asin(np.clip(n[1], -1.0, 1.0))), -25.0, 35.0))
    # the clip planes come from `radius`: give them the whole mesh so nothing in front is cut
    cam = Camera(target=center, distance=1.0, yaw=yaw, pitch=pitch, fov=fov, radius=0.5 * mesh.d_max)
    view = cam.view().astype(np.float64)
    rel = pts - center
    half_w = max(float(np.abs(rel @ view[0, :3]).max()) * margin, least * mesh.d_max)
    half_h = max(float(np.abs(rel @ view[1, :3]).max()) * margin, least * mesh.d_max)
    tan_y = math.tan(math.radians(fov) / 2.0)
    depth = float(np.abs(rel @ view[2, :3]).max())
    cam.distance = depth + max(half_h / tan_y, half_w / (tan_y * aspect))
    return cam


def line_camera(mesh, line, fov: float = 30.0, aspect: float = 1.0, margin: float = 1.6):
    """A camera that frames a line's neighbourhood (`region_camera` of its vertices, at least 16 % of
    d_max: a short line's motion shows in its context) — the main view's "Frame line"."""
    return region_camera(mesh, mesh.vertices[line.vertices], mesh.normals[line.vertices], fov, aspect, margin, 0.16)


def frustum_planes(camera, aspect: float) -> np.ndarray:
    """(6, 4) unit-normal planes (a, b, c, d) with a·x + b·y + c·z + d ≥ 0 inside the view frustum."""
    m = _clip_matrix(camera, aspect)
    planes = np.stack([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], m[3] + m[2], m[3] - m[2]])
    return planes / np.linalg.norm(planes[:, :3], axis=1, keepdims=True)


class FaceCuller:
    """The faces that can cover a pixel for a fixed camera while each vertex stays within a
    given reach of its rest position — the rest can be left out of the draw, and the
    picture is the same, only cheaper.

    A face goes when one frustum plane has all three corners' reach balls outside it (the
    triangle, their convex hull, is then outside too), or when it faces away from the eye
    by more than its corners' reach can turn it: with corners moved by at most δ, the
    area normal n = e1 × e2 changes by at most E = 2δ(|e1| + |e2|) + 4δ², so
    n'·(a' − eye) ≥ n·(a − eye) − E·|a − eye| − (|n| + E)·δ, and a face with
    n·(a − eye) above that margin stays back-facing (the renderer culls those).
    The camera's quantities are computed once; each reach costs a few vector operations.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, camera, aspect: float):
        v = np.asarray(vertices, np.float64)
        self.faces = np.asarray(faces, np.int64)
        f = self.faces
        planes = frustum_planes(camera, aspect)
        self._dist = np.ascontiguousarray(v @ planes[:, :3].T + planes[:, 3])  # (V, 6) signed distances, inside ≥ 0
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        e1, e2 = b - a, c - a
        n = np.cross(e1, e2)
        to_face = a - np.asarray(camera.eye, np.float64)
        self._facing = (n * to_face).sum(1)  # > 0: back-facing (counter-clockwise fronts)
        self._n_len = np.linalg.norm(n, axis=1)
        self._edges = np.linalg.norm(e1, axis=1) + np.linalg.norm(e2, axis=1)
        self._eye_dist = np.linalg.norm(to_face, axis=1)

    def visible(self, reach: np.ndarray, use_numba: bool = True) -> np.ndarray:
        """(F',) indices of the faces to draw; reach : (V,) mesh units each vertex can move."""
        r = np.ascontiguousarray(reach, np.float64)
        f = self.faces
        if HAVE_NUMBA and use_numba:
            keep = np.empty(f.shape[0], np.bool_)
            _keep_faces(f, self._dist, r, self._facing, self._n_len, self._edges, self._eye_dist, keep)
            return np.flatnonzero(keep)
        outside = (self._dist + r[:, None]) < 0.0
        culled = (outside[f[:, 0]] & outside[f[:, 1]] & outside[f[:, 2]]).any(axis=1)
        delta = r[f].max(axis=1)
        turn = 2.0 * delta * self._edges + 4.0 * delta * delta
        margin = turn * self._eye_dist + (self._n_len + turn) * delta
        back = self._facing > margin + 1e-6 * self._n_len * self._eye_dist
        return np.flatnonzero(~(culled | back))


def visible_faces(vertices: np.ndarray, faces: np.ndarray, reach: np.ndarray, camera, aspect: float) -> np.ndarray:
    """FaceCuller(vertices, faces, camera, aspect).visible(reach), for one reach."""
    return FaceCuller(vertices, faces, camera, aspect).visible(reach)
