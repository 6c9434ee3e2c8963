"""A private X server (Xvfb) on a display number it picks itself, checked to be up.

``Xvfb -displayfd FD`` chooses a free display and writes its number to FD once
it accepts connections, so nobody guesses a number (two runs on one machine
would collide) and nobody connects before the server listens.
"""

from __future__ import annotations

import os
import select
import subprocess
import tempfile
import time


def start_xvfb(screen: str = "1280x720x24", timeout: float = 30.0) -> tuple[subprocess.Popen, str]:
    """Start Xvfb; returns (its process, its display ``":N"``) once it accepts connections.

    RuntimeError naming the last lines it printed when it exits or stays silent for `timeout` s
    (OSError when there is no Xvfb to run). Stop it with ``proc.terminate()``.
    """
    log = tempfile.TemporaryFile()  # a file, not a pipe: a pipe nobody reads would block the server
    read_fd, write_fd = os.pipe()
    try:
        proc = subprocess.Popen(["Xvfb", "-displayfd", str(write_fd), "-screen", "0", screen, "-nolisten", "tcp"],
                                pass_fds=(write_fd,), stdout=subprocess.DEVNULL, stderr=log)
    except OSError:
        log.close()
        os.close(read_fd)
        raise
    finally:
        os.close(write_fd)
    text, deadline = b"", time.monotonic() + timeout
    try:
        while not text.endswith(b"\n") and time.monotonic() < deadline:
            ready, _, _ = select.select([read_fd], [], [], 0.1)
            if ready:
                chunk = os.read(read_fd, 64)
                if not chunk:  # the server exited before naming its display
                    break
                text += chunk
    finally:
        os.close(read_fd)
    if not text.strip().isdigit():
        proc.kill()
        proc.wait(timeout=10)
        log.seek(0)
        tail = log.read().decode(errors="replace").strip().splitlines()[-3:]
        log.close()
        raise RuntimeError(f"Xvfb did not start within {timeout:g} s: {' / '.join(tail) or 'no output'}")
    log.close()  # the server keeps its own descriptor of the file
    return proc, f":{int(text)}"
