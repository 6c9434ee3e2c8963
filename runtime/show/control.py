"""Director control over OSC (``--control osc://127.0.0.1:9100``), and mapping hot reload.

Messages (UDP, OSC 1.0; bound to 127.0.0.1 unless the URL names another address):

==================================  ==============================================================
``/mimesys/expression/NAME f``      fire expression NAME at strength f (0 lets it go)
``/mimesys/motion/NAME f``          hold motion NAME at f; f < 0 hands it back to the mapping
``/mimesys/mute/ALIAS i``           1: device ALIAS counts as lost (its motions release); 0: back
``/mimesys/calibrate/ALIAS s``      ``start`` / ``stop`` a calibration capture of ALIAS
``/mimesys/record s``               ``start`` / ``stop``: punch a new take in or out, show running
``/mimesys/mapping/reload``         reload the mapping file now
``/mimesys/state``                  answered to the sender: ``/mimesys/state s`` (JSON: fps,
                                    devices, active expressions, overrides)
==================================  ==============================================================

Expression, motion and mute messages become samples of the ``control`` alias in
the show's store (so the take records them and a replay repeats them exactly);
the others become commands the show runs between frames. An unknown address, a
wrong argument type or count, or an unknown name is counted and answered with
``/mimesys/error s`` (what was wrong), never a crash; malformed datagrams are
counted and dropped (`devices.decoders.oscframe` checks their structure first).
"""

from __future__ import annotations

import json
import logging
import os
import queue
import socket
import threading

from devices import oscwire
from devices.base import Sample
from devices.registry import URL

from .pipeline import CONTROL

log = logging.getLogger("mimesys.show")


class _Worker:
    """A daemon thread running `_run` until `close()` (which `_stop` tells it)."""

    name = "worker"

    def _init_thread(self) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2)

    def _run(self) -> None:
        raise NotImplementedError


class ControlServer(_Worker):
    """A UDP OSC server thread feeding the store (``control.*`` channels) and the show's command queue."""

    name = "control"

    def __init__(self, url: str, *, store, names: list[str], expressions: list[str], aliases: list[str],
                 commands: queue.SimpleQueue, state, on_samples=None):
        parsed = URL.parse(url)
        if parsed.scheme != "osc" or parsed.port is None:
            raise ValueError(f"--control {url!r}: expected osc://HOST:PORT (e.g. osc://127.0.0.1:9100)")
        if parsed.query:
            raise ValueError(f"--control {url!r}: unknown option {parsed.query[0][0]!r}")
        self.url = url
        self.addr = (parsed.host or "127.0.0.1", parsed.port)
        self.store = store
        self.names = set(names)
        self.expressions = set(expressions)
        self.aliases = set(aliases)
        self.commands = commands
        self.state = state            # () -> dict, the show's state for /mimesys/state
        self.on_samples = on_samples  # (alias, samples) -> None, e.g. the recorder
        self.received = 0
        self.errors = 0
        self.malformed = 0
        family = socket.AF_INET6 if ":" in self.addr[0] else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self.sock.bind(self.addr)
        except OSError as exc:
            self.sock.close()
            raise ValueError(f"--control {url}: cannot listen on {self.addr[0]}:{self.addr[1]}: {exc}") from None
        self.sock.settimeout(0.1)
        self._init_thread()

    def close(self) -> None:
        super().close()
        self.sock.close()

    # -- the thread -----------------------------------------------------------
    def _run(self) -> None:
        from devices.decoders.oscframe import split
        from pythonosc.osc_message import OscMessage

        while not self._stop.is_set():
            try:
                data, sender = self.sock.recvfrom(65536)
            except (socket.timeout, BlockingIOError):
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            try:
                messages = [OscMessage(m) for m in split(data)]
            except Exception:  # not OSC: counted, dropped, and the sender is told
                self.malformed += 1
                self._reply(sender, "/mimesys/error", "malformed OSC datagram")
                continue
            for m in messages:
                self.received += 1
                try:
                    problem = self.handle(m.address, list(m.params), sender)
                except Exception as exc:  # whatever a message does, the server goes on
                    problem = f"{m.address}: {type(exc).__name__}: {exc}"
                if problem:
                    self.errors += 1
                    self._reply(sender, "/mimesys/error", problem)

    def handle(self, address: str, params: list, sender) -> str | None:
        """Apply one message; returns what was wrong with it, or None."""
        parts = address.strip("/").split("/")
        if parts[0] != "mimesys" or len(parts) < 2:
            return f"unknown address {address}: expected /mimesys/..."
        verb, rest = parts[1], "/".join(parts[2:])
        if verb in ("expression", "motion", "mute"):
            known = {"expression": self.expressions, "motion": self.names, "mute": self.aliases}[verb]
            if not rest or rest not in known:
                return f"{address}: no {verb} {rest!r}"
            if len(params) != 1 or not isinstance(params[0], (int, float)) or isinstance(params[0], str):
                return f"{address}: expected one number, got {params!r}"
            v = float(params[0])
            if v != v or v in (float("inf"), float("-inf")):
                return f"{address}: expected a finite number, got {v}"
            if verb == "expression":
                v = max(v, 0.0)
            elif verb == "mute":
                v = 1.0 if v else 0.0
            self._push(f"{verb}.{rest}", v)
            return None
        if verb in ("calibrate", "record"):
            if verb == "calibrate" and rest not in self.aliases:
                return f"{address}: no device {rest!r}"
            if len(params) != 1 or params[0] not in ("start", "stop"):
                return f"{address}: expected 'start' or 'stop', got {params!r}"
            self.commands.put((verb, rest, params[0]) if verb == "calibrate" else (verb, params[0]))
            return None
        if verb == "mapping" and rest == "reload" and not params:
            self.commands.put(("reload",))
            return None
        if verb == "state" and not rest:
            self._reply(sender, "/mimesys/state", json.dumps(self.state()))
            return None
        return f"unknown address {address}"

    def _push(self, channel: str, value: float) -> None:
        stored = self.store.update(CONTROL, [Sample(channel, value, 0)])
        if self.on_samples is not None:
            self.on_samples(CONTROL, stored)

    def _reply(self, sender, address: str, text: str) -> None:
        try:
            self.sock.sendto(oscwire.message(address, text), sender)
        except OSError:
            pass


class MappingWatcher(_Worker):
    """Watches the mapping file; a change (in place, or saved by rename) is parsed off the render thread.

    A valid file is handed to the show as ``("mapping", Mapping)`` on its command queue; a broken one
    as ``("mapping-error", message)``, once per content, while the running mapping stays.
    """

    name = "mapping-watch"

    def __init__(self, path: str, load, commands: queue.SimpleQueue, interval: float = 0.2):
        self.path = path
        self.load = load  # (text) -> Mapping, raises MappingError
        self.commands = commands
        self.interval = interval
        self._sig = self._stat()
        try:
            with open(path, encoding="utf-8") as fh:
                self._last_text = fh.read()
        except (OSError, UnicodeDecodeError):
            self._last_text = None
        self._init_thread()

    def _stat(self):
        try:
            st = os.stat(self.path)
            return (st.st_ino, st.st_mtime_ns, st.st_size)
        except OSError:
            return None

    def check(self, force: bool = False) -> None:
        sig = self._stat()
        if sig is None or (sig == self._sig and not force):
            return  # an editor's rename in progress: the file comes back at the next look
        self._sig = sig
        try:
            with open(self.path, encoding="utf-8") as fh:
                text = fh.read()
        except (OSError, UnicodeDecodeError) as exc:
            self.commands.put(("mapping-error", f"{self.path}: cannot read: {exc}"))
            return
        if text == self._last_text and not force:
            return
        self._last_text = text
        try:
            self.commands.put(("mapping", self.load(text)))
        except Exception as exc:  # MappingError: file:line:col; the running mapping stays
            self.commands.put(("mapping-error", str(exc)))

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            try:
                self.check()
            except Exception as exc:  # never let the watcher die silently
                log.warning("mapping watcher: %r", exc)
