"""A plain `pip install .` carries the shaders and the bundled rigs as package data."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_installed_copy_finds_shaders_and_rigs_from_another_directory(tmp_path):
    target = tmp_path / "site"
    r = subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--target", str(target), str(ROOT)],
        capture_output=True, text=True, timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    probe = (
        "import runtime, shaders, rigs, importlib.resources as ir\n"
        "from runtime.shaders import load_shader\n"
        "from runtime.rig import bundled_rigs\n"
        "print(runtime.__file__)\n"
        "print(len(load_shader('blend.comp')) > 100, len(load_shader('character.frag')) > 100)\n"
        "print(bundled_rigs())\n"
    )
    env = dict(os.environ, PYTHONPATH=str(target))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=elsewhere, env=env, timeout=60)
    assert r.returncode == 0, r.stderr
    first, second, third = r.stdout.splitlines()
    assert first.startswith(str(target))
    assert second == "True True"
    assert "frog" in third
    r = subprocess.run([sys.executable, "-m", "runtime.cli", "--help"], capture_output=True, text=True,
                       cwd=elsewhere, env=env, timeout=60)
    assert r.returncode == 0 and "demo" in r.stdout and "render" in r.stdout
