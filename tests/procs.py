"""Helpers for tests that run `mimesys` as a real process and talk to it over real sockets.

Everything waits on a condition with a deadline; nothing sleeps a fixed time to "let things settle".
"""

from __future__ import annotations

import json
import os
import queue
import re
import socket
import subprocess
import sys
import threading
import time


def poll(test, timeout: float, every: float = 0.01) -> bool:
    """True as soon as test() is, False if it is not within `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if test():
            return True
        time.sleep(every)
    return bool(test())


def udp_bound(port: int, host: str = "127.0.0.1") -> bool:
    """True when someone has bound udp HOST:PORT (we cannot)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((host, port))
            return False
        except OSError:
            return True


def udp_rx_queue(port: int) -> int:
    """Bytes waiting in the receive queue of the socket bound to udp 127.0.0.1:PORT (Linux /proc/net/udp);
    -1 when there is none."""
    with open("/proc/net/udp") as f:
        for line in f.readlines()[1:]:
            cols = line.split()
            if cols[1] == f"0100007F:{port:04X}":
                return int(cols[4].split(":")[1], 16)
    return -1


class Lines:
    """The lines a stream (a process's stderr) writes, read on a thread; `wait` for one that matches."""

    def __init__(self, stream) -> None:
        self.q: queue.Queue = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._pump, args=(stream,), daemon=True).start()

    def _pump(self, stream) -> None:
        for line in iter(stream.readline, ""):
            self.q.put(line)
        self.q.put(None)

    def wait(self, test, timeout: float) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.q.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                break
            if line is None:
                break
            self.seen.append(line)
            if test(line):
                return line
        raise AssertionError(f"no such line within {timeout} s; the last ones:\n{''.join(self.seen[-8:])}")

    def line(self, match, timeout: float) -> str:
        """The next line that `match` accepts (a predicate, or a prefix it starts with), without its newline."""
        test = match if callable(match) else (lambda ln: ln.startswith(match))
        return self.wait(test, timeout).rstrip("\n")

    def rest(self, timeout: float = 5.0) -> str:
        """Everything still to come, until the stream ends."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.q.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                break
            if line is None:
                break
            self.seen.append(line)
        return "".join(self.seen)


_START = re.compile(r"^perform: .+?, \d+ motions, \d+ inputs \(")
_LISTENING = re.compile(r"(?<![^\s(])([^\s=,;()]+)=\S+ \(\w+, listening on (\S+?)\)")
_CONTROL = re.compile(r"; control osc://(\S+?);?(?:\s|$)")


def is_start_line(line: str) -> bool:
    """A show's start line (``perform: RIG, N motions, K inputs (...)``), not one of its warnings."""
    return bool(_START.match(line))


def _hostport(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host.strip("[]"), int(port)


def listening(line: str) -> dict[str, tuple[str, int]]:
    """Where a show's start line says it listens: alias -> (host, port) of every network input as bound
    (``face=vmc://127.0.0.1:0 (real, listening on 127.0.0.1:40123)``), and ``control`` -> the control port's
    (``; control osc://127.0.0.1:40124``; no input may take that alias)."""
    out = {alias: _hostport(where) for alias, where in _LISTENING.findall(line)}
    m = _CONTROL.search(line)
    if m:
        out["control"] = _hostport(m.group(1))
    return out


def show_ports(lines, *aliases: str, timeout: float = 180.0) -> dict[str, int]:
    """Wait (at most `timeout` s) for a show's start line and return the port each network input and the
    control port bound, by alias (``control`` for the control port); fails, with the line, unless every one
    of `aliases` is there. Start the show with port 0 (``--input face=vmc://127.0.0.1:0``,
    ``--control osc://127.0.0.1:0``) and send where this says: the show binds the port the OS gives it and
    keeps it, so no other process can take it between a test's choosing it and the show's binding it.

    lines: a `Lines` of a `mimesys()` process's stderr, or a journey's `Perform` (anything whose
    ``line(match, timeout)`` waits for the first line `match`, a predicate, accepts)."""
    line = lines.line(is_start_line, timeout)
    got = listening(line)
    missing = [a for a in aliases if a not in got]
    assert not missing, f"the start line names no bound address for {', '.join(missing)}: {line}"
    return {alias: port for alias, (_, port) in got.items()}


def mimesys(*args: str, **kw) -> subprocess.Popen:
    """`python -m runtime.cli ARGS` as a process, stdout and stderr as text pipes."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1", **kw.pop("env", {})}
    return subprocess.Popen([sys.executable, "-m", "runtime.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kw)


def stop(proc: subprocess.Popen, sig=None, timeout: float = 60.0) -> int:
    """End a process (SIGTERM unless told), killing it if it does not end within `timeout`."""
    import signal

    if proc.poll() is None:
        proc.send_signal(sig or signal.SIGTERM)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise


def recorded_frames(path) -> list[dict]:
    """The /mimesys/weights frames a take being recorded holds so far ([] before its first chunk)."""
    from devices.errors import DeviceError
    from runtime.show.takes import read_show_take

    try:
        return read_show_take(str(path)).frames
    except (DeviceError, FileNotFoundError):
        return []


class StateClient:
    """Asks a show's control port for /mimesys/state and reads the answer (JSON)."""

    def __init__(self, port: int) -> None:
        from pythonosc.osc_message_builder import OscMessageBuilder

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.5)
        self.port = port
        self.ask = OscMessageBuilder("/mimesys/state").build().dgram

    def get(self) -> dict:
        from pythonosc.osc_message import OscMessage

        self.sock.sendto(self.ask, ("127.0.0.1", self.port))
        try:
            data = self.sock.recv(65536)
        except OSError:
            return {}
        msg = OscMessage(data)
        return json.loads(msg.params[0]) if msg.address == "/mimesys/state" else {}

    def close(self) -> None:
        self.sock.close()

    def frames_after(self, n: int, timeout: float = 10.0) -> bool:
        """Wait until the show has run `n` more frames."""
        start = self.get().get("frames", 0)
        return poll(lambda: self.get().get("frames", 0) >= start + n, timeout, every=0.02)
