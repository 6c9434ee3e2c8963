"""What user journeys are made of: a running `mimesys perform`, the README's commands, a take read with
the `mcap` library, an OSC weight receiver. Nothing of the show's internals."""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from tests.procs import show_ports

ROOT = Path(__file__).resolve().parents[2]


def wait_for(pred, timeout: float = 30.0, interval: float = 0.05):
    """Poll `pred()` until it is truthy (returned) or `timeout` seconds passed (generous: shared CPUs)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = pred()
        if got:
            return got
        time.sleep(interval)
    return pred()


def mimesys() -> list[str]:
    """The installed console script (what the README's commands run)."""
    script = Path(sys.executable).with_name("mimesys")
    return [str(script)] if script.exists() else [sys.executable, "-m", "runtime.cli"]


def readme_commands(section: str) -> list[str]:
    """Every shell command in the README's ``## SECTION`` (``sh`` blocks, continuations joined)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(rf"^## {re.escape(section)}\n(.*?)(?=^## )", text, re.S | re.M)
    assert m, f"README has no section {section!r}"
    out = []
    for block in re.findall(r"```sh\n(.*?)```", m.group(1), re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split("  #")[0].strip()
            if line and not line.startswith("#"):
                out.append(re.sub(r"\s+", " ", line))
    return out


def wired(command: str, subs: dict[str, str]) -> list[str]:
    """A README command as argv, with wire-level devices and outputs put in for the real ones."""
    for old, new in subs.items():
        assert old in command, f"{old!r} is not in the README's command {command!r}"
        command = command.replace(old, new)
    argv = shlex.split(command)
    assert argv[0] == "mimesys"
    return mimesys() + argv[1:]


class Perform:
    """`mimesys perform ...` running in `cwd`; stderr collected line by line as it comes."""

    def __init__(self, argv: list[str], cwd, env: dict | None = None):
        self.argv = argv
        self.err: list[str] = []
        self.proc = subprocess.Popen(argv, cwd=str(cwd), env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})},
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.out = ""

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.err.append(line.rstrip("\n"))

    def line(self, prefix, timeout: float = 90.0) -> str:
        """The first stderr line starting with `prefix` (or that `prefix`, a predicate, accepts); waits for
        it, fails if the process ends first."""
        test = prefix if callable(prefix) else (lambda ln: ln.startswith(prefix))
        got = wait_for(lambda: next((ln for ln in list(self.err) if test(ln)), None) or
                       (self.proc.poll() is not None and "ENDED"), timeout)
        assert got and got != "ENDED", f"no {prefix!r} line; stderr:\n" + "\n".join(self.err[-30:])
        return got

    def ports(self, *aliases: str, timeout: float = 90.0) -> dict[str, int]:
        """The ports the show's network inputs and control port bound, by alias (``control``), read from its
        start line (`tests.procs.show_ports`): start it with port 0 and send there."""
        return show_ports(self, *aliases, timeout=timeout)

    def until(self, pred, timeout: float = 120.0, what: str = "") -> None:
        """Wait for `pred()` while the show runs; fails with its stderr if it ends or time runs out."""
        got = wait_for(lambda: pred() or self.proc.poll() is not None, timeout, 0.2)
        assert got and self.proc.poll() is None and pred(), \
            f"{what or 'condition'} not reached (exit {self.proc.poll()}); stderr:\n" + "\n".join(self.err[-30:])

    def ctrl_c(self, timeout: float = 120.0) -> int:
        """End the show as the performer does (Ctrl-C); returns the exit status."""
        self.proc.send_signal(signal.SIGINT)
        return self.wait(timeout)

    def wait(self, timeout: float = 120.0) -> int:
        try:
            self.out = self.proc.stdout.read() if self.proc.wait(timeout) is not None else ""
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise
        self._reader.join(5)
        return self.proc.returncode

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)

    def __enter__(self) -> "Perform":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def take_info(path) -> dict:
    """What `mimesys take info TAKE --json` prints (also on a take still being written), or {} while the
    take cannot be read yet. In this process (the function the command runs): the journeys poll it while
    a show runs, and a subprocess per poll (imports, the whole take parsed) took a core from the show."""
    from devices.take import take_info as info

    try:
        return info(str(path))
    except Exception:  # not there yet, or a header still being written: the next poll reads it
        return {}


def read_take(path) -> dict:
    """A finished take through mcap's reader: ``{"frames": [(log_ns, msg)], "samples": {alias: [(log_ns,
    [sample dict])]}, "show": [(log_ns, msg)], "end": [(log_ns, msg)], "audio": {alias: [(log_ns, chunk)]}}``
    in log-time order."""
    from mcap.reader import make_reader

    out = {"frames": [], "samples": {}, "show": [], "end": [], "audio": {}}
    with open(path, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages(log_time_order=True):
            data = json.loads(message.data)
            if channel.topic == "/mimesys/weights":
                out["frames"].append((message.log_time, data))
            elif channel.topic == "/mimesys/show":
                out["show"].append((message.log_time, data))
            elif channel.topic == "/mimesys/end":
                out["end"].append((message.log_time, data))
            elif channel.topic.startswith("/mimesys/audio/"):  # an audio input's PCM chunks
                out["audio"].setdefault(channel.topic.rsplit("/", 1)[1], []).append((message.log_time, data))
            else:
                out["samples"].setdefault(channel.topic, []).append((message.log_time, data["samples"]))
    return out


def control_times(take: dict, channel: str) -> list[tuple[int, float]]:
    """(log_ns, value) of every recorded director message on `channel` (e.g. ``motion.jawOpen``)."""
    return [(t, s["value"]) for t, batch in take["samples"].get("control", []) for s in batch
            if s["channel"] == channel]


class Weights:
    """A receiver of a show's ``--output osc://`` weights: the latest weight of every motion."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.url = f"osc://127.0.0.1:{self.sock.getsockname()[1]}"
        self.now: dict[str, float] = {}
        self.frame = -1
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from pythonosc.osc_packet import OscPacket

        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(65536)
            except (socket.timeout, OSError):
                continue
            for m in OscPacket(data).messages:
                msg = m.message
                if msg.address.startswith("/mimesys/weight/"):
                    self.now[msg.address[len("/mimesys/weight/"):]] = msg.params[0]
                elif msg.address == "/mimesys/frame":
                    self.frame = msg.params[0]

    def near(self, name: str, value: float, tol: float = 1e-6) -> bool:
        return name in self.now and abs(self.now[name] - value) <= tol

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.sock.close()


