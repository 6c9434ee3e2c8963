"""Minimum versions: the device tests against the lowest versions pyproject.toml declares.

    python tests/devices/min_versions.py [--force]

A requirement like ``mcap>=1.1`` promises that mcap 1.1 works; only installing
1.1 shows whether it does (it did not: `Writer.flush` came later). This makes a
virtual environment in ``.cache/min-venv`` with every requirement of the
extras in `EXTRAS` pinned to its declared floor (``>=X`` -> ``==X``), plus
numpy (``python -m runtime.cli`` imports it) and the test tools, unpinned (pip
picks versions that go with the floors: mido 1.3.0 pins packaging 23, which
today's pytest refuses), and runs `TESTS` there.

Cached twice: the environment is rebuilt only when the pins change, and the
run is skipped when these pins already passed on exactly this content of
``devices/``, ``tests/devices/`` and pyproject.toml. Exit status: pytest's (0 passed),
2 when a floor is missing or the environment cannot be built.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys

try:
    import tomllib
except ImportError:  # Python 3.10: the same parser, as a package (a core dependency there)
    import tomli as tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
VENV = os.path.join(ROOT, ".cache", "min-venv")
EXTRAS = ("record", "osc", "midi", "serial")
CORE = ("immutables",)  # core dependencies the devices import (the channel store's map), pinned to their floor too
TOOLS = ("pytest", "pytest-timeout", "hypothesis", "numpy")
# the tests that call the extras' APIs, and only those: the main run (./dev test) runs every device test
# on the newest versions, this run proves the floors. mcap + zstandard: the recorder and the reader
# (a take's schema, a replay, Writer.flush surviving SIGKILL, topics, the three wire-level devices);
# python-osc: the OSC decoders and its client as a peer; mido + python-rtmidi: ports on JACK; pyserial:
# ptys; every extra's failure paths. Not here: the pure decoders (no extra) and the tests of our own
# replay timing, CLI and time base (the same on every version of the extras).
R = "tests/devices/test_recording.py::"
TESTS = ["tests/devices/test_osc_hostile.py", "tests/devices/test_network.py", "tests/devices/test_nonfinite.py",
         "tests/devices/test_midi.py", "tests/devices/test_serial.py", "tests/devices/test_failures.py",
         R + "test_take_holds_every_sample_with_a_json_schema", R + "test_60s_take_of_three_devices_replays_sample_exact",
         R + "test_recorder_killed_with_sigkill_leaves_a_readable_take",
         R + "test_wire_level_take_of_three_devices_replays_sample_exact",
         R + "test_topics_are_kept_apart_from_devices_in_one_time_base"]
_FLOOR = re.compile(r"^\s*([A-Za-z0-9_.\-]+)\s*>=\s*([0-9][0-9A-Za-z.]*)\s*(?:,.*)?$")


def floors(pyproject: str = os.path.join(ROOT, "pyproject.toml")) -> list[str]:
    """``name==floor`` for every requirement of `EXTRAS` and the `CORE` ones; ValueError naming one without
    a floor."""
    with open(pyproject, "rb") as f:
        project = tomllib.load(f)["project"]
    extras = project["optional-dependencies"]
    core = [r for r in project.get("dependencies", []) if re.split(r"[<>=;\s]", r, 1)[0].lower() in CORE]
    pins = {}
    for extra, reqs in [*((e, extras[e]) for e in EXTRAS), ("dependencies", core)]:
        for req in reqs:
            m = _FLOOR.match(req.split(";")[0])
            if not m:
                raise ValueError(f"pyproject.toml [{extra}] {req!r}: expected NAME>=VERSION (a floor to test)")
            pins[m.group(1).lower()] = f"{m.group(1)}=={m.group(2)}"
    return sorted(pins.values())


def _digest(*parts: str) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p.encode())
    return h.hexdigest()[:16]


def _tree_digest() -> str:
    h = hashlib.sha256()
    for top in ("devices", os.path.join("tests", "devices")):
        for dirpath, dirnames, files in os.walk(os.path.join(ROOT, top)):
            dirnames[:] = sorted(d for d in dirnames if d != "__pycache__")
            for name in sorted(files):
                if name.endswith((".py", ".toml")):
                    path = os.path.join(dirpath, name)
                    h.update(os.path.relpath(path, ROOT).encode())
                    with open(path, "rb") as f:
                        h.update(f.read())
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        h.update(f.read())
    return h.hexdigest()[:16]


def ensure_venv(pins: list[str]) -> str:
    """The min-venv's python, (re)built when `pins` changed."""
    stamp = os.path.join(VENV, ".pins-" + _digest(*pins))
    py = os.path.join(VENV, "bin", "python")
    if os.path.exists(stamp) and os.path.exists(py):
        return py
    shutil.rmtree(VENV, ignore_errors=True)
    print(f"[min-versions] building {os.path.relpath(VENV, ROOT)}: {' '.join(pins)}", file=sys.stderr)
    subprocess.run([sys.executable, "-m", "venv", VENV], check=True)
    log = os.path.join(VENV, "pip.log")
    with open(log, "w") as out:
        r = subprocess.run([py, "-m", "pip", "install", "--disable-pip-version-check", "-q", *pins],
                           stdout=out, stderr=subprocess.STDOUT)
    if r.returncode:
        with open(log) as f:
            sys.stderr.write(f.read())
        raise RuntimeError(f"pip could not install the declared floors {pins} (log above)")
    open(stamp, "w").close()
    return py


def main(argv: list[str]) -> int:
    try:
        pins = floors()
    except ValueError as exc:
        print(f"[min-versions] {exc}", file=sys.stderr)
        return 2
    tools = list(TOOLS)
    passed = os.path.join(VENV, ".passed-" + _digest(*pins, *tools, _tree_digest()))
    if "--force" not in argv and os.path.exists(passed):
        print(f"[min-versions] {' '.join(pins)}: passed before on this tree", file=sys.stderr)
        return 0
    try:
        py = ensure_venv(pins + tools)
    except (RuntimeError, subprocess.CalledProcessError) as exc:
        print(f"[min-versions] {exc}", file=sys.stderr)
        return 2
    for old in os.listdir(VENV):
        if old.startswith(".passed-"):
            os.unlink(os.path.join(VENV, old))
    print(f"[min-versions] device tests on {' '.join(pins)}", file=sys.stderr)
    env = dict(os.environ, PYTHONPATH=ROOT, PYTHONDONTWRITEBYTECODE="1")
    r = subprocess.run([py, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "not slow", "--durations=15", *TESTS],
                       cwd=ROOT, env=env)
    if r.returncode == 0:
        open(passed, "w").close()
    return r.returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
