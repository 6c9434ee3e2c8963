"""Blending Basic Motions: one interface, two backends.

``Blender(mesh, library, backend="auto", ctx=None)`` packs the library once; each
``update(weights)`` merges the motions at their weights into a (V, 6) float32
vertex buffer of positions and normals that the renderer draws from. The normals
are those of the blended surface: recomputed each frame on the supports of the
active motions and their one-rings (see packed.py). A library with bound pieces
(``library.bound``, runtime/bound.py) has them placed on the blended skin in between:
lashes by their surface binding, teeth and eyeballs by their region's rigid motion.

* ``cpu`` — a compiled scatter over the sparse supports of the active motions,
  then one VBO upload. Wins on software renderers.
* ``gpu`` — a compute shader (GL >= 4.3) or transform feedback (GL 3.3) gathering
  per vertex. Must win on real GPUs.

``auto`` picks ``cpu`` on software renderers (llvmpipe, softpipe, swrast) and
``gpu`` otherwise; ``--blend`` or the environment variable ``MIMESYS_BLEND``
override it. ``Blender.describe()`` says what was chosen and why.
"""

from __future__ import annotations

import os

import numpy as np

from ..gl import SOFTWARE_RENDERERS, is_software, renderer_name
from ..errors import RigError
from ..mesh import Mesh, mesh_mismatch
from ..motion import Library
from .cpu import CpuBlend
from .packed import MotionPack, frame_params

__all__ = ["Blender", "choose_backend", "MotionPack", "frame_params", "SOFTWARE_RENDERERS"]

BACKENDS = ("auto", "cpu", "gpu")


def choose_backend(ctx, requested: str | None = None) -> tuple[str, str]:
    """(backend, reason) for a context; `requested` (or $MIMESYS_BLEND) overrides 'auto'."""
    req = (requested or os.environ.get("MIMESYS_BLEND") or "auto").strip().lower()
    if req not in BACKENDS:
        raise ValueError(f"unknown blend backend {req!r}: expected one of {', '.join(BACKENDS)}")
    source = "--blend" if requested else "MIMESYS_BLEND"
    if req == "gpu" and ctx is None:
        raise ValueError("blend backend 'gpu' needs a GL context")
    if req != "auto":
        return req, f"requested by {source}"
    if ctx is None:
        return "cpu", "no GL context"
    if is_software(ctx):
        return "cpu", f"{renderer_name(ctx)} is a software renderer"
    return "gpu", f"{renderer_name(ctx)} is a hardware renderer"


class Blender:
    """Merges a library's motions into a vertex buffer of positions and normals."""

    def __init__(self, mesh: Mesh, library: Library, backend: str | None = None, ctx=None):
        if library.n_vertices != mesh.n_vertices:
            raise ValueError(
                f"library has {library.n_vertices} vertices but the mesh has {mesh.n_vertices}"
            )
        if getattr(library, "base_mesh", None) is not None:  # read from a file: same vertices, same order?
            problem = mesh_mismatch(library.base_mesh, mesh)
            if problem:
                raise RigError(f"{mesh.name}: {problem}")
        self.mesh = mesh
        self.library = library
        self.ctx = ctx
        self.backend, self.reason = choose_backend(ctx, backend)
        self.pack = MotionPack.from_library(library, mesh.vertices, mesh.faces, mesh.normals)
        self._vbo = None
        if self.backend == "cpu":
            self.impl = CpuBlend(self.pack)
            if ctx is not None:
                self._vbo = ctx.buffer(self.pack.rest.tobytes(), dynamic=True)
        else:
            from .gpu import ComputeBlend, FeedbackBlend

            cls = ComputeBlend if ctx.version_code >= 430 else FeedbackBlend
            self.impl = cls(ctx, self.pack)
            self._vbo = self.impl.out
        self.kernel = self.impl.kernel
        self.nan_weights = 0  # NaN weights seen (each rests its motion for that frame)
        self.update(np.zeros(len(library)))

    def describe(self) -> str:
        return f"{self.backend} ({self.kernel}; {self.reason})"

    @property
    def vertex_buffer(self):
        """The moderngl buffer holding (V, 6) float32 positions+normals, or None without GL."""
        return self._vbo

    def update(self, weights) -> None:
        """Blend at `weights` (K,) motion weights in library order (or a name → weight dict).

        NaN rests its motion (and is counted in ``nan_weights``); ±inf is the end of the
        motion's clamp range (``motion.clamp_weights``).
        """
        if isinstance(weights, dict):
            weights = self.library.weight_vector(weights)
        w = np.asarray(weights, dtype=np.float64)
        self.nan_weights += int(np.count_nonzero(np.isnan(w)))
        if self.backend == "cpu":
            host = self.impl.blend(w)
            if self._vbo is not None:
                self._vbo.write(host)
        else:
            self.impl.blend(w)

    def vertices(self) -> np.ndarray:
        """(V, 6) float32 positions and unit normals of the last update."""
        if self.backend == "cpu":
            return self.impl.out.copy()
        return self.impl.read()

    def positions(self) -> np.ndarray:
        """(V, 3) float32 positions of the last update, in the mesh's vertex order."""
        return self.vertices()[:, :3].copy()

    def normals(self) -> np.ndarray:
        """(V, 3) float32 unit normals of the last update: exactly what the renderer shades with."""
        return self.vertices()[:, 3:].copy()

    def frame(self) -> tuple[np.ndarray, np.ndarray]:
        """(positions (V, 3), normals (V, 3)) float32 of the last update, from one read."""
        v = self.vertices()
        return np.ascontiguousarray(v[:, :3]), np.ascontiguousarray(v[:, 3:])

    def release(self) -> None:
        if self.backend == "gpu":
            self.impl.release()
        elif self._vbo is not None:
            self._vbo.release()
        self._vbo = None
