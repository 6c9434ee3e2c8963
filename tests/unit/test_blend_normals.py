"""The normals the Frog is shaded with, over its demo frames, are those of its blended surface."""

import numpy as np

from runtime.blend import Blender
from runtime.rig import load_rig
from runtime.timeline import read_timeline
from tests.helpers import angles_deg, reference_normals

FPS = 30.0  # mimesys demo's default


def test_frog_demo_frames_are_shaded_with_the_blended_surfaces_normals():
    """Catches normals blended from offsets (the Frog's lid ring was up to 177° off, a half blink
    95°): p99 of the angle to float64 normals of the blended positions must stay under 2°."""
    rig = load_rig("frog")
    mesh, lib = rig.mesh, rig.library
    tl = read_timeline(rig.file("timeline") or rig.directory / "demo.csv")
    blender = Blender(mesh, lib, backend="cpu")
    n_frames = int(round(tl.duration * FPS)) + 1
    pooled, worst = [], 0.0
    for i in range(0, n_frames, 3):
        blender.update(tl.weight_vector(i / FPS, lib))
        pos, nrm = blender.positions(), blender.normals()
        ref = reference_normals(pos, mesh.faces)
        changed = angles_deg(ref, mesh.normals) > 0.01  # the vertices whose shading moves this frame
        if changed.any():
            err = angles_deg(nrm[changed], ref[changed])
            pooled.append(err)
            worst = max(worst, float(np.percentile(err, 99)))
    err = np.concatenate(pooled)
    print(f"{len(pooled)} frames, {err.size} changed normals: p99 {np.percentile(err, 99):.3f}°, "
          f"max {err.max():.3f}°, worst frame p99 {worst:.3f}°")
    assert err.size > 10_000  # the timeline really moves the face
    assert np.percentile(err, 99) <= 2.0 and worst <= 2.0
