"""The private X server the window tests and `bench studio` use: a display Xvfb picks itself, up when named."""

from __future__ import annotations

import shutil
import socket

import pytest

from runtime.render.xvfb import start_xvfb
from tests.helpers import need


def test_two_servers_get_two_free_displays_each_accepting_connections_when_named():
    """Catches display numbers guessed (from the pid: two runs collide, or meet a server already there)
    and a display named before its server listens (the first window test then fails to connect)."""
    need(shutil.which("Xvfb"), "Xvfb is not installed (./dev test installs it)")
    started = [start_xvfb(), start_xvfb()]
    try:
        names = [name for _, name in started]
        assert names[0] != names[1] and all(n[0] == ":" and n[1:].isdigit() for n in names), names
        for name in names:
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
                s.connect(f"/tmp/.X11-unix/X{name[1:]}")  # listening already: no wait, no retry
    finally:
        for proc, _ in started:
            proc.terminate()
            proc.wait(10)


def test_a_server_that_cannot_start_says_why():
    need(shutil.which("Xvfb"), "Xvfb is not installed (./dev test installs it)")
    with pytest.raises(RuntimeError, match="Xvfb did not start.*Invalid screen configuration"):
        start_xvfb("nonsense", timeout=20)
