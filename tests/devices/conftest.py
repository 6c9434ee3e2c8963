"""Fixtures for device tests: a JACK server for MIDI, polling helpers, a hang guard."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from tests.helpers import missing

# The repository root first, so `import devices` is the package even when pytest runs
# without `pip install -e .` (tests/devices would otherwise shadow it as a namespace).
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

JACK_BACKEND = "mido.backends.rtmidi/UNIX_JACK"


def wait_until(pred, timeout: float = 10.0, interval: float = 0.01) -> bool:
    """Poll `pred()` until true or `timeout` seconds passed (timeouts are generous: shared CPUs)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(interval)
    return bool(pred())


_PROBE = (
    "import mido,sys\n"
    f"mido.set_backend('{JACK_BACKEND}', load=True)\n"
    "p=mido.open_output('mimesys-probe', virtual=True); p.close()\n"
)


def _jack_up(env: dict) -> bool:
    r = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=20)
    return r.returncode == 0


@pytest.fixture(scope="session")
def jack():
    """A JACK server (dummy driver) for real MIDI ports: an existing one, or one started here."""
    pytest.importorskip("mido")
    pytest.importorskip("rtmidi")
    env = dict(os.environ, JACK_NO_START_SERVER="1")
    proc = None
    if not _jack_up(env):
        if not shutil.which("jackd"):
            missing("no JACK server and no jackd (apt-get install jackd2)")
        name = f"mimesys-test-{os.getpid()}"
        env["JACK_DEFAULT_SERVER"] = name
        # --sync with a long client timeout: in JACK's default asynchronous mode a client late for a
        # cycle (any thread of a loaded 2-core CI machine, without realtime scheduling) misses that
        # cycle's MIDI events for good - a desk's note-off vanished so. In sync mode the graph waits
        # for it instead (measured: a receiver stopped 2 s still gets every event).
        proc = subprocess.Popen(["jackd", "-n", name, "--no-realtime", "--sync", "--timeout", "20000", "-d", "dummy", "-r", "48000", "-p", "256"],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        if not wait_until(lambda: proc.poll() is None and _jack_up(env), timeout=20, interval=0.3):
            proc.terminate()
            missing("jackd did not come up within 20 s")
    saved = {k: os.environ.get(k) for k in ("JACK_DEFAULT_SERVER", "JACK_NO_START_SERVER", "MIDO_BACKEND")}
    os.environ.update({k: env[k] for k in ("JACK_NO_START_SERVER",)})
    if "JACK_DEFAULT_SERVER" in env:
        os.environ["JACK_DEFAULT_SERVER"] = env["JACK_DEFAULT_SERVER"]
    os.environ["MIDO_BACKEND"] = JACK_BACKEND
    import mido

    mido.set_backend(JACK_BACKEND, load=True)
    yield mido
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


@pytest.fixture
def wait():
    """`wait(pred, timeout=10)`: poll until pred() holds (tests import no helper modules)."""
    return wait_until


@pytest.fixture
def store():
    from devices import ChannelStore

    return ChannelStore()


class _Hang(BaseException):
    """Raised by the alarm: a BaseException, so no `except Exception` under test swallows it."""


@pytest.fixture(scope="session")
def hang_guard():
    """`with hang_guard(5): ...` fails the test if the block runs longer (an endless loop).

    SIGALRM interrupts even a pure-Python endless loop (python-osc's bundle parser
    on a negative size), so a hang fails one example instead of stalling the run.
    pytest-timeout's own alarm (same signal) is put back with the time it had left.
    """

    @contextlib.contextmanager
    def guard(seconds: float = 5.0):
        def boom(*_):
            raise _Hang()

        t0 = time.monotonic()
        old_handler = signal.signal(signal.SIGALRM, boom)
        old_delay, old_interval = signal.setitimer(signal.ITIMER_REAL, seconds)
        try:
            yield
        except _Hang:
            pytest.fail(f"did not return within {seconds} s: an endless loop", pytrace=False)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old_handler)
            if old_delay > 0:
                left = max(0.001, old_delay - (time.monotonic() - t0))
                signal.setitimer(signal.ITIMER_REAL, left, old_interval)

    return guard
