"""`mimesys evolve --auto ... --export` on a head in pieces, as a real process: the exported motion
holds the lashes that ride on the lid it evolved, and the library says how they were bound."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from evolution.genome import MainPath
from evolution.multipiece import head_geometry, make_multipiece_head
from evolution.space import space_from_rig
from evolution.synthetic import write_obj
from runtime.library import read_library_file
from runtime.rig import load_rig

CLI = [sys.executable, "-m", "runtime.cli"]


def test_an_evolved_blink_exports_its_lashes(tmp_path):
    """Catches the batch evolution's export leaving the bound pieces out (a blink whose lashes stay)."""
    d = make_multipiece_head(tmp_path / "head")
    rig, geo = load_rig(d), head_geometry()
    space = space_from_rig(rig, ["lid_upper_l"], genes=False)
    c = geo.eyes["l"][0]
    blink = space.motion(space.rest().with_paths([MainPath("rigid", (0, 0, 0), (a, 0, 0), c) for a in (0, 0.6, 0)]))
    target = rig.mesh.vertices.astype(np.float64)
    target[blink.indices] += blink.offsets[-1]
    write_obj(tmp_path / "target.obj", target)
    r = subprocess.run([*CLI, "evolve", d, "--auto", "--line", "lid_upper_l", "--target", tmp_path / "target.obj",
                        "--budget", "24", "--user", "oracle", "--no-floor", "--session", tmp_path / "session",
                        "--save", "blink", "--export", tmp_path / "blink.glb", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["export"]
    lib = read_library_file(tmp_path / "blink.glb")
    (m,) = list(lib.library)
    lashes = geo.parts["lashes_upper_l"]
    assert np.isin(lashes, m.indices).all()
    assert np.abs(m.dense(rig.mesh.n_vertices, 1.0)[lashes]).max() > 0.002
    assert m.meta["pieces"]["attach"] == lib.extras["attach"]["key"]
