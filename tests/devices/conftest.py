"""Fixtures for device tests: a JACK server for MIDI, polling helpers, a hang guard."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time

import pytest

from tests.jack import jack_server

# The repository root first, so `import devices` is the package even when pytest runs
# without `pip install -e .` (tests/devices would otherwise shadow it as a namespace).
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

def wait_until(pred, timeout: float = 10.0, interval: float = 0.01) -> bool:
    """Poll `pred()` until true or `timeout` seconds passed (timeouts are generous: shared CPUs)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(interval)
    return bool(pred())


@pytest.fixture(scope="session")
def jack():
    """A JACK server (dummy driver) for real MIDI ports: an existing one, or one started here (tests.jack)."""
    with jack_server(f"mimesys-test-{os.getpid()}", period=256) as (mido, _):
        yield mido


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
