"""User journeys: each a real `mimesys` process, driven as its user drives it, through real sockets,
ptys and MIDI ports; nothing of the show's internals is imported. What they read back is what a
user reads: the process's output, the files it writes (MCAP takes, read with the `mcap` library;
PNG frames), and what it sends (OSC weights, control replies). Helpers: `tests.journeys.journey`.

Fixtures: `jack` (a JACK server with a dummy driver: real MIDI ports), `weights` (an OSC weight
receiver of the show's ``--output osc://``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest

from tests.journeys.journey import Weights, wait_for

JACK_BACKEND = "mido.backends.rtmidi/UNIX_JACK"


@pytest.fixture
def weights():
    w = Weights()
    yield w
    w.close()


_PROBE = ("import mido\n"
          f"mido.set_backend('{JACK_BACKEND}', load=True)\n"
          "p = mido.open_output('mimesys-probe', virtual=True); p.close()\n")


def _jack_up(env: dict) -> bool:
    r = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=30)
    return r.returncode == 0


@pytest.fixture(scope="session")
def jack():
    """A JACK server (dummy driver) for real MIDI ports: yields (mido, env for the show's process)."""
    pytest.importorskip("mido")
    pytest.importorskip("rtmidi")
    env = {"JACK_NO_START_SERVER": "1", "MIDO_BACKEND": JACK_BACKEND}
    proc = None
    if not _jack_up({**os.environ, **env}):
        if not shutil.which("jackd"):
            (pytest.fail if os.environ.get("CI") else pytest.skip)("no JACK server and no jackd (apt-get install jackd2)")
        env["JACK_DEFAULT_SERVER"] = f"mimesys-journey-{os.getpid()}"
        # --sync with a long client timeout: in JACK's default asynchronous mode a client late for a
        # cycle (any thread of a loaded 2-core CI machine, without realtime scheduling) misses that
        # cycle's MIDI events for good - a desk's note-off vanished so. In sync mode the graph waits
        # for it instead (measured: a receiver stopped 2 s still gets every event).
        proc = subprocess.Popen(["jackd", "-n", env["JACK_DEFAULT_SERVER"], "--no-realtime", "--sync", "--timeout", "20000", "-d", "dummy",
                                 "-r", "48000", "-p", "1024"], env={**os.environ, **env},
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        if not wait_for(lambda: proc.poll() is None and _jack_up({**os.environ, **env}), 30, 0.3):
            proc.terminate()
            (pytest.fail if os.environ.get("CI") else pytest.skip)("jackd did not come up")
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    import mido

    mido.set_backend(JACK_BACKEND, load=True)
    yield mido, env
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    if proc is not None:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
