"""Run the real CLI in a child process with a memory ceiling (the hostile suite's runner).

`run_cli(*args)` runs ``python -m runtime.cli ARGS`` with RLIMIT_AS = `MEMORY_LIMIT` on the
child, so a reader that allocates without bound fails the same way on every machine
(its MemoryError is not the message the test expects) instead of swapping. It waits on
the child's exit, with `TIME_LIMIT` as a generous failure bound, never a measured time;
the child's peak RSS (wait4) comes back with its result for the bound and the report.
With ``MIMESYS_HOSTILE_LOG=FILE`` every run appends one JSON line (test, arguments, exit
status, seconds, peak RSS, stderr's last line) to FILE: the measurements, never asserted.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
MEMORY_LIMIT = 2 << 30
"""Address space of a child (bytes): the fuse that makes a runaway allocation fail at once
on every machine. Address space is not memory: `perform` maps ~1.3 GB (numba's LLVM, GL,
a stack per thread) while using ~300 MB, so the bound the tests assert is RSS_LIMIT."""
RSS_LIMIT = 500 * 2**20
"""Peak resident memory a child may reach on a hostile file."""
TIME_LIMIT = 60.0
"""Seconds before a child counts as hung. The attacks cost minutes or hours when unbounded
and well under 5 s bounded; this only has to separate the two on a loaded machine."""

MAPPING = """
[devices]
g = "sim://glove?seed=1&rate=60"

[[motion]]
name = "m0"
input = "g.thumb"
"""
"""The rig fixture's mapping: m0 follows a simulated glove's thumb."""


@dataclass
class Result:
    args: tuple
    returncode: int
    stdout: str
    stderr: str
    max_rss: int  # bytes

    @property
    def lines(self) -> list[str]:
        """Non-empty lines of stderr."""
        return [line for line in self.stderr.splitlines() if line.strip()]

    def one_line_error(self, command: str, *words: str) -> str:
        """Assert exit 2, exactly one stderr line ``mimesys COMMAND: error: ...`` holding every
        word (case-insensitive), no traceback, and the memory bound; returns the line."""
        assert self.returncode == 2, f"exit {self.returncode}, stderr:\n{self.stderr[-3000:]}"
        assert len(self.lines) == 1, f"expected one line on stderr, got:\n{self.stderr[-3000:]}"
        line = self.lines[0]
        assert line.startswith(f"mimesys {command}: error: "), line
        for w in words:
            assert w.lower() in line.lower(), f"{w!r} not in {line!r}"
        assert self.max_rss < RSS_LIMIT, f"peak RSS {self.max_rss / 2**20:.0f} MB"
        return line


def _limits(memory: int | None, fsize: int | None):
    def apply() -> None:
        if memory:
            resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
        if fsize is not None:
            import signal

            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return apply


def run_cli(*args, cwd=None, memory: int | None = MEMORY_LIMIT, fsize: int | None = None,
            timeout: float = TIME_LIMIT, env: dict | None = None) -> Result:
    """``python -m runtime.cli ARGS`` in a child; see the module docstring."""
    cmd = [sys.executable, "-m", "runtime.cli", *map(str, args)]
    child_env = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", **(env or {})}
    started = time.monotonic()
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, stdin=subprocess.DEVNULL, cwd=cwd or REPO,
                                env=child_env, preexec_fn=_limits(memory, fsize))
        done: dict = {}
        waiter = threading.Thread(target=lambda: done.update(zip(("pid", "status", "rusage"),
                                                                 os.wait4(proc.pid, 0))))
        waiter.start()
        waiter.join(timeout)
        timed_out = waiter.is_alive()
        if timed_out:
            proc.kill()
            waiter.join()
        proc.returncode = os.waitstatus_to_exitcode(done["status"])  # reaped here, not by Popen
        out.seek(0)
        err.seek(0)
        result = Result(tuple(args), proc.returncode, out.read().decode(errors="replace"),
                        err.read().decode(errors="replace"), done["rusage"].ru_maxrss * 1024)
    _log(result, time.monotonic() - started)
    if timed_out:
        pytest.fail(f"mimesys {' '.join(map(str, args))} did not finish within {timeout:.0f} s "
                    f"(stderr: {result.stderr[-500:]!r})")
    return result


def _log(r: Result, seconds: float) -> None:
    path = os.environ.get("MIMESYS_HOSTILE_LOG")
    if path:
        with open(path, "a") as f:
            f.write(json.dumps({"test": os.environ.get("PYTEST_CURRENT_TEST", "").split(" ")[0],
                                "args": [str(a) for a in r.args], "rc": r.returncode, "seconds": round(seconds, 2),
                                "max_rss_mb": round(r.max_rss / 2**20), "stderr": (r.lines or [""])[-1]}) + "\n")


def rig_with(base: Path, directory: Path, files: dict[str, str | bytes]) -> Path:
    """A copy of the rig `base` in `directory` with `files` ({name: content}) written over it."""
    import shutil

    shutil.copytree(base, directory)
    for name, content in files.items():
        p = directory / name
        (p.write_bytes if isinstance(content, bytes) else p.write_text)(content)
    return directory

