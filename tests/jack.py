"""A JACK server for tests that need real MIDI ports: the one running, or one started here (dummy driver).

Started in sync mode with a long client timeout: in JACK's default asynchronous mode a client late for
a cycle (any thread of a loaded 2-core CI machine, without realtime scheduling) misses that cycle's MIDI
events for good - a desk's note-off vanished so in CI. In sync mode the graph waits for the late client
instead (measured: a receiver stopped for 2 s still gets every event).
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import shutil
import subprocess
import sys

from tests.helpers import missing
from tests.procs import poll

BACKEND = "mido.backends.rtmidi/UNIX_JACK"
_PROBE = ("import mido\n"
          f"mido.set_backend('{BACKEND}', load=True)\n"
          "p = mido.open_output('mimesys-probe', virtual=True); p.close()\n")


def _up(env: dict) -> bool:
    try:
        return subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=30).returncode == 0
    except subprocess.TimeoutExpired:
        return False


@contextlib.contextmanager
def jack_server(name: str, period: int = 1024):
    """Yields (mido with its JACK backend, the env a show's process needs); os.environ carries that env
    while the server runs (a running server is used as it is)."""
    for module in ("mido", "rtmidi"):  # under CI a missing one fails (`missing`): no green run with no MIDI tested
        if importlib.util.find_spec(module) is None:
            missing(f"no MIDI binding {module!r} (pip install 'mimesys[midi]')")
    env = {"JACK_NO_START_SERVER": "1", "MIDO_BACKEND": BACKEND}
    proc = None
    if not _up({**os.environ, **env}):
        if not shutil.which("jackd"):
            missing("no JACK server and no jackd (apt-get install jackd2)")
        env["JACK_DEFAULT_SERVER"] = name
        proc = subprocess.Popen(["jackd", "-n", name, "--no-realtime", "--sync", "--timeout", "20000",
                                 "-d", "dummy", "-r", "48000", "-p", str(period)], env={**os.environ, **env},
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        poll(lambda: proc.poll() is not None or _up({**os.environ, **env}), 30, 0.3)  # up, or it ended
        if proc.poll() is not None or not _up({**os.environ, **env}):
            proc.terminate()
            missing(f"jackd did not come up within 30 s (exit {proc.poll()})")
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    import mido

    mido.set_backend(BACKEND, load=True)
    try:
        yield mido, env
    finally:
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
