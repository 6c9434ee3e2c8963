"""Compile the studio's numba kernels into their on-disk caches, so no first click waits.

The kernels (``evolution.products``, ``studio.normals``, ``studio.pick``, the runtime's CPU
blender and the renderer's draw order) are ``cache=True``: compiled once per machine and install, then loaded from
``__pycache__`` (or ``$NUMBA_CACHE_DIR``). A fresh install would compile them on the first
Random in the studio (seconds). ``./dev setup`` runs this module once after installing:
it drives the studio's own code paths — a random generation, its shapes and normals,
the thumbnails' face culling, a preview through the CPU blender — on a small synthetic
head, with the same argument types as on a real rig, so every signature the studio
uses is compiled and cached. Nothing is drawn and no window opens.

    python -m evolution.studio.warm          prints {"warm_s": ..., "kernels": ...}
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["warm"]

MOUTH = [(-0.5, -0.3, 0.6), (0.0, -0.35, 0.85), (0.5, -0.3, 0.6)]


def warm() -> dict:
    """Run the studio's kernels once on a small head; returns what it did (seconds, kernels touched)."""
    from runtime.blend import Blender
    from runtime.motion import Library
    from runtime.render.order import draw_order
    from runtime.rig import load_rig

    from ..session import Session
    from ..synthetic import head, nearest_vertex, write_rig
    from .model import Studio, session_meta
    from .pick import FaceCuller, line_camera
    from .views import reach

    t0 = time.perf_counter()
    mesh = head(8)
    with tempfile.TemporaryDirectory(prefix="mimesys-warm-") as tmp:
        rig_dir = write_rig(Path(tmp) / "rig", mesh, {"mouth": ([nearest_vertex(mesh, p) for p in MOUTH], False)},
                            symmetry={"axis": "x", "center": 0.0}, name="warm")
        rig = load_rig(rig_dir)
        session = Session(Path(tmp) / "session", meta=session_meta(rig))
        with session:
            studio = Studio(rig, session, seed=1)
            studio.set_line("mouth")
            ids = studio.random()  # the material function: evolution.products
            studio.select(ids[0])
            ids = studio.mutate()
            motions = studio.motions(ids)
            work = studio.work(ids[0])
            shapes = studio.shapes_of(motions[0])
            shapes.vertices(motions, np.linspace(0.0, 1.0, len(motions)))  # studio.normals
            cam = line_camera(rig.mesh, work.lines[0])
            culler = FaceCuller(rig.mesh.vertices, rig.mesh.faces, cam, 1.0)
            culler.visible(reach(motions[0], rig.mesh.n_vertices))  # studio.pick
            blender = Blender(rig.mesh, Library(rig.mesh.n_vertices, motions[:2]), backend="cpu")
            blender.update(np.array([0.5, 1.0]))  # runtime.blend.cpu (a preview with library motions)
            blender.vertices()
            draw_order(rig.mesh.faces, rig.mesh.n_vertices)  # runtime.render.order (every renderer's triangles)
    return {"warm_s": round(time.perf_counter() - t0, 2),
            "kernels": ["evolution.products", "evolution.studio.normals", "evolution.studio.pick", "runtime.blend.cpu",
                        "runtime.render.order"]}


if __name__ == "__main__":  # pragma: no cover - run by ./dev setup
    print(json.dumps(warm()))
