"""A small disk for full-disk tests: a tmpfs of a few hundred KB, mounted for one test.

Mounting needs root (CI runs as root): where it is impossible a test skips, except under
``CI`` set, where it fails — a full-disk test that never ran proves nothing.
"""

from __future__ import annotations

import contextlib
import errno
import os
import subprocess
import time

import pytest


@contextlib.contextmanager
def small_disk(directory, size: str = "256k"):
    """Mount a tmpfs of `size` at `directory` (made if missing); unmounted afterwards."""
    directory.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(directory)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        msg = f"cannot mount a {size} tmpfs at {directory} (needs root): {r.stderr.strip() or r.returncode}"
        if os.environ.get("CI"):
            pytest.fail(msg, pytrace=False)
        pytest.skip(msg)
    try:
        yield directory
    finally:
        subprocess.run(["umount", "-l", str(directory)], capture_output=True)


def fill(directory) -> str:
    """Fill the file system of `directory` to its last byte with one file; returns its path (unlink it
    to give the space back)."""
    path = os.path.join(str(directory), "filler")
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    try:
        for block in (65536, 4096, 512, 1):
            try:
                while True:
                    os.write(fd, bytes(block))
            except OSError as exc:
                if exc.errno != errno.ENOSPC:
                    raise
    finally:
        os.close(fd)
    return path


def wait_for(pred, timeout: float, interval: float = 0.01):
    """Poll `pred()` until it returns something true or `timeout` seconds pass; returns its last value."""
    deadline = time.monotonic() + timeout
    while True:
        got = pred()
        if got or time.monotonic() >= deadline:
            return got
        time.sleep(interval)
