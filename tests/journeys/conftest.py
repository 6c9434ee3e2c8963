"""User journeys: each a real `mimesys` process, driven as its user drives it, through real sockets,
ptys and MIDI ports; nothing of the show's internals is imported. What they read back is what a
user reads: the process's output, the files it writes (MCAP takes, read with the `mcap` library;
PNG frames), and what it sends (OSC weights, control replies). Helpers: `tests.journeys.journey`.

Fixtures: `jack` (a JACK server with a dummy driver: real MIDI ports), `weights` (an OSC weight
receiver of the show's ``--output osc://``).
"""

from __future__ import annotations

import os

import pytest

from tests.jack import jack_server
from tests.journeys.journey import Weights


@pytest.fixture
def weights():
    w = Weights()
    yield w
    w.close()


@pytest.fixture(scope="session")
def jack():
    """A JACK server (dummy driver) for real MIDI ports: yields (mido, env for the show's process)."""
    with jack_server(f"mimesys-journey-{os.getpid()}") as server:
        yield server
