"""The set-up's warm step (`evolution.studio.warm`, run by ``./dev setup``): after it, the studio's first
generation on any rig loads every numba kernel from the disk cache instead of compiling it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.journeys.journey import ROOT

pytestmark = pytest.mark.slow

FIRST_CLICKS = r"""
import json, sys, tempfile
import numpy as np
from runtime.rig import load_rig
from evolution import products
from evolution.session import Session
from evolution.studio import normals, pick
from evolution.studio.model import Studio, session_meta
from evolution.studio.views import grid_camera, reach
from runtime.blend import cpu, Blender
from runtime.motion import Library
rig = load_rig(sys.argv[1])
with Session(tempfile.mkdtemp(), meta=session_meta(rig)) as s:
    st = Studio(rig, s)
    st.set_line("lid_upper_l")
    ids = st.random()
    st.select(ids[0])
    ids = st.mutate()
    ms = st.motions(ids)
    st.shapes_of(ms[0]).vertices(ms, [1.0] * len(ms))
    cam = grid_camera(rig.mesh, [(m, st.work(ids[0]).lines) for m in ms])
    pick.FaceCuller(rig.mesh.vertices, rig.mesh.faces, cam, 1.0).visible(reach(ms[0], rig.mesh.n_vertices))
    b = Blender(rig.mesh, Library(rig.mesh.n_vertices, ms[:2]), backend="cpu")
    b.update(np.array([0.5, 1.0]))
    b.vertices()
kernels = {"products._matmul_t": products._matmul_t, "products._add_pairs": products._add_pairs,
           "normals._shape_kernel": normals._shape_kernel, "pick._keep_faces": pick._keep_faces, "cpu._blend": cpu._blend}
print(json.dumps({k: [sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values())] for k, f in kernels.items()}))
"""


def test_after_the_warm_step_the_first_generation_compiles_nothing(tmp_path):
    """Catches: a studio kernel left out of the warm step, or warmed with other argument types than a real rig's
    (the first Random on a fresh install then waits seconds for numba: issue 21), or a kernel without
    ``cache=True`` (compiled again in every process)."""
    pytest.importorskip("numba")
    from evolution.multipiece import make_multipiece_head

    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    warm = subprocess.run([sys.executable, "-m", "evolution.studio.warm"], env=env, capture_output=True, text=True,
                          timeout=900)
    assert warm.returncode == 0, warm.stderr[-2000:]
    assert json.loads(warm.stdout)["kernels"]
    rig = make_multipiece_head(tmp_path / "head")  # another rig than the warm step's
    r = subprocess.run([sys.executable, "-c", FIRST_CLICKS, str(rig)], env=env, capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    stats = json.loads(r.stdout.strip().splitlines()[-1])
    assert all(misses == 0 for _, misses in stats.values()), stats  # nothing compiled
    assert all(hits > 0 for hits, _ in stats.values()), stats  # every kernel was used, from the cache
