"""Shapes of one line's motions, ready to draw: positions and recomputed normals in one pass.

Every genome of a line moves the same vertices (``Material.support``), so the faces
whose normals can change and their vertex–face incidence are set up once per line:
the *ring* is the support and its one-ring (a vertex next to a moved one keeps its
position but its faces turn), the region's faces are all faces touching the ring. A
batch of shapes (a generation's thumbnails at one weight) then costs one cross
product per region face and one sparse product, ≈1–2 ms a Frog shape; the runtime's
Blender sets the pack and its rings up again for every library it is given, which the
studio would pay for every descendant (measured in ``mimesys bench studio``).

The normals are the runtime's definition: area-weighted sums of the incident faces'
cross products, normalised, (0, 0, 1) where the sum vanishes. The studio uses these
shapes for the thumbnails and the single-motion 3D view; a preview combined with
library motions goes through ``runtime.blend.Blender``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse

try:  # numba is a core dependency (the runtime's blender uses it); the numpy path is the fallback
    import numba

    @numba.njit(cache=True, nogil=True, boundscheck=False)
    def _shape_kernel(out, rest_local, faces, support_at, support, disp, ring_at, ring):  # pragma: no cover - compiled
        # out (B, V, 6) holds rest positions and normals; write the moved positions of the
        # support and the recomputed unit normals of the ring, shape after shape
        n = rest_local.shape[0]
        pos = np.empty((n, 3), np.float32)
        acc = np.empty((n, 3), np.float32)
        for b in range(out.shape[0]):
            pos[:] = rest_local
            for q in range(support_at.shape[0]):
                for c in range(3):
                    pos[support_at[q], c] += disp[b, q, c]
                    out[b, support[q], c] = pos[support_at[q], c]
            acc[:] = 0.0
            for f in range(faces.shape[0]):
                i, j, k = faces[f, 0], faces[f, 1], faces[f, 2]
                ax, ay, az = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
                bx, by, bz = pos[k, 0] - pos[i, 0], pos[k, 1] - pos[i, 1], pos[k, 2] - pos[i, 2]
                cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
                for v in (i, j, k):
                    acc[v, 0] += cx
                    acc[v, 1] += cy
                    acc[v, 2] += cz
            for q in range(ring_at.shape[0]):
                v = ring_at[q]
                x, y, z = acc[v, 0], acc[v, 1], acc[v, 2]
                length = np.sqrt(x * x + y * y + z * z)
                if length > 0.0:
                    out[b, ring[q], 3] = x / length
                    out[b, ring[q], 4] = y / length
                    out[b, ring[q], 5] = z / length
                else:
                    out[b, ring[q], 3] = 0.0
                    out[b, ring[q], 4] = 0.0
                    out[b, ring[q], 5] = 1.0

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - depends on the environment
    HAVE_NUMBA = False

from runtime.mesh import Mesh
from runtime.motion import BasicMotion

__all__ = ["RegionShapes"]


class RegionShapes:
    """Positions and normals of `mesh` displaced on a fixed support.

    support : (m,) sorted vertex ids that may move (a line's material support)
    ring    : (r,) sorted vertex ids whose normal may change (support and its one-ring)
    rest6   : (V, 6) float32 rest positions and unit normals, the renderer's vertex layout
    """

    def __init__(self, mesh: Mesh, support: np.ndarray, use_numba: bool = True):
        self.mesh = mesh
        self.use_numba = use_numba
        self.support = np.asarray(support, np.int64)
        faces = mesh.faces
        moved = np.zeros(mesh.n_vertices, bool)
        moved[self.support] = True
        ring = np.zeros(mesh.n_vertices, bool)
        ring[faces[moved[faces].any(axis=1)].ravel()] = True
        self.ring = np.flatnonzero(ring)
        # every face incident to a ring vertex: a ring vertex's normal needs all its faces
        region = faces[ring[faces].any(axis=1)]
        local, inverse = np.unique(region, return_inverse=True)  # (n,) mesh ids of the region
        self._faces = inverse.reshape(-1, 3).astype(np.int64)  # (F, 3) into `local`
        self._support_at = np.searchsorted(local, self.support)
        self._ring_at = np.searchsorted(local, self.ring)
        n_faces = self._faces.shape[0]
        incidence = scipy.sparse.csr_matrix(
            (np.ones(3 * n_faces, np.float32), (self._faces.ravel(), np.repeat(np.arange(n_faces), 3))),
            shape=(local.size, n_faces),
        )
        self._incidence = incidence[self._ring_at]  # (r, F)
        self._rest_local = np.ascontiguousarray(mesh.vertices[local], np.float32)
        self.rest6 = np.ascontiguousarray(
            np.concatenate([mesh.vertices, mesh.normals], axis=1), np.float32)

    @property
    def n_faces(self) -> int:
        return int(self._faces.shape[0])

    def ring_normals(self, offsets: np.ndarray) -> np.ndarray:
        """(B, r, 3) float32 unit normals of the ring for B shapes.

        offsets : (B, m, 3) displacements of the support vertices (mesh units)
        """
        offsets = np.asarray(offsets, np.float32)
        b = offsets.shape[0]
        pos = np.broadcast_to(self._rest_local, (b,) + self._rest_local.shape).copy()  # (B, n, 3)
        pos[:, self._support_at] += offsets
        f = self._faces
        p0 = pos[:, f[:, 0]]
        fn = np.cross(pos[:, f[:, 1]] - p0, pos[:, f[:, 2]] - p0)  # (B, F, 3): twice the face areas
        flat = np.ascontiguousarray(fn.transpose(1, 0, 2).reshape(f.shape[0], 3 * b))  # (F, 3B)
        summed = np.asarray(self._incidence @ flat, np.float32).reshape(-1, b, 3).transpose(1, 0, 2)
        length = np.linalg.norm(summed, axis=-1, keepdims=True)
        unit = np.where(length > 0, summed / np.maximum(length, 1e-30), np.float32([0.0, 0.0, 1.0]))
        return unit.astype(np.float32)

    def displacement(self, motion: BasicMotion, w: float) -> np.ndarray:
        """(m, 3) float32 displacement of the support at weight w (the motion's clamp applies)."""
        if motion.indices.shape != self.support.shape or not np.array_equal(motion.indices, self.support):
            raise ValueError(f"motion {motion.name!r} is not on this line's support")
        return motion.evaluate(w).astype(np.float32)

    def points(self, motion: BasicMotion, vertices: np.ndarray, w: float) -> np.ndarray:
        """(k, 3) float64 positions of some vertices (in any order; ids of the support or not) on
        the motion's shape at weight w — what the overlay needs, without evaluating the support."""
        vertices = np.asarray(vertices, np.int64)
        rest = self.mesh.vertices[vertices].astype(np.float64)
        at = np.searchsorted(motion.indices, vertices)
        inside = (at < motion.indices.size) & (motion.indices[np.minimum(at, motion.indices.size - 1)] == vertices)
        if not inside.any():
            return rest
        rows = np.unique(at[inside])  # a support is sorted, the asked vertices need not be
        part = BasicMotion("points", motion.indices[rows], motion.offsets[:, rows], clamp=motion.clamp)
        rest[inside] += part.evaluate(w)[np.searchsorted(rows, at[inside])]
        return rest

    def vertices(self, motions: list[BasicMotion], weights) -> np.ndarray:
        """(B, V, 6) float32 positions and unit normals of each motion at its weight, in one pass."""
        weights = np.broadcast_to(np.asarray(weights, np.float64), (len(motions),))
        disp = np.stack([self.displacement(m, float(w)) for m, w in zip(motions, weights)]) if motions else \
            np.zeros((0, self.support.size, 3), np.float32)
        out = np.broadcast_to(self.rest6, (len(motions),) + self.rest6.shape).copy()
        if HAVE_NUMBA and self.use_numba:
            _shape_kernel(out, self._rest_local, self._faces, self._support_at, self.support,
                          np.ascontiguousarray(disp, np.float32), self._ring_at, self.ring)
        else:
            out[:, self.support, :3] += disp
            out[:, self.ring, 3:] = self.ring_normals(disp)
        return out
