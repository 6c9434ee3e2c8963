"""The Frog is the same bytes under another BLAS kernel: built, and replayed by the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from runtime.rig import load_rig

ROOT = Path(__file__).resolve().parents[2]


def _env(**kw) -> dict:
    env = dict(os.environ)  # MIMESYS_CACHE (tests/conftest.py): the bundled build and its distances
    env.update(kw)
    return env


@pytest.mark.slow
def test_frog_built_and_replayed_under_sandybridge_is_the_default_build(tmp_path):
    """Catches a Frog whose bytes depend on the CPU's BLAS kernel or thread count (a float32 BLAS
    product: 77 of 77 motions differed, and --replay said identical: false): the rig directory
    built under OPENBLAS_CORETYPE=SandyBridge on one thread equals the bundled build file for file,
    and `mimesys evolve frog --replay all --json` under SandyBridge on two threads says identical."""
    rig = load_rig("frog")  # built (or cached) in this process's environment
    out = tmp_path / "frog-sandybridge"
    build = subprocess.Popen([sys.executable, "-m", "rigs.frog.build", str(out)], cwd=ROOT, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             env=_env(OPENBLAS_CORETYPE="SandyBridge", OPENBLAS_NUM_THREADS="1"))
    replay = subprocess.Popen([sys.executable, "-m", "runtime.cli", "evolve", "frog", "--replay", "all", "--json",
                               "--export", str(tmp_path / "replayed.glb")], cwd=ROOT, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              env=_env(OPENBLAS_CORETYPE="SandyBridge", OPENBLAS_NUM_THREADS="2"))
    r_out, r_err = replay.communicate(timeout=600)
    b_out, b_err = build.communicate(timeout=600)
    assert build.returncode == 0, b_err
    assert replay.returncode == 0, r_err
    info = json.loads(r_out.strip().splitlines()[-1])
    assert info["identical"] is True and info["motions"] == len(rig.library)
    names = sorted(p.name for p in rig.directory.iterdir() if p.is_file())
    assert names == sorted(p.name for p in out.iterdir())
    differ = [n for n in names if (out / n).read_bytes() != (rig.directory / n).read_bytes()]
    assert differ == [], f"built under SandyBridge, these files differ from the default build: {differ}"
