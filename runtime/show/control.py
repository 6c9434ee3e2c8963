"""Director control over OSC (``--control osc://127.0.0.1:9100``), and mapping hot reload.

Messages (UDP, OSC 1.0; bound to 127.0.0.1 unless the URL names another address). Options:
``?allow=ADDR,NET/BITS,...`` the senders taken (default: loopback only, 127.0.0.0/8 and ::1;
others' datagrams are dropped unanswered and counted as ``refused``), ``?max_takes=N`` the most
take files ``/mimesys/record start`` makes in one show (default 20; the take of ``--record``
counts). Bound beyond loopback (``0.0.0.0``, a LAN address) the server warns at start.

==================================  ==============================================================
``/mimesys/expression/NAME f``      fire expression NAME at strength f (0 lets it go), whatever
                                    its own trigger
``/mimesys/motion/NAME f``          hold motion NAME at f; f < 0 hands it back to the mapping
``/mimesys/mute/ALIAS i``           1: device ALIAS counts as lost (its motions release); 0: back
``/mimesys/neutral i``              1: every motion eases to rest and stays; 0: back to live
``/mimesys/calibrate/ALIAS s``      ``start`` / ``stop`` a calibration capture of ALIAS
``/mimesys/record s``               ``start``: punch a new take in beside any open one; ``stop``:
                                    end the take ``start`` opened (never ``--record``'s)
``/mimesys/mapping/reload``         reload the mapping file now
``/mimesys/state``                  answered to the sender: ``/mimesys/state s`` (JSON: fps,
                                    devices, active expressions, overrides)
==================================  ==============================================================

**Address patterns** (OSC 1.0): ``?`` one character, ``*`` any run of characters,
``[abc]`` ``[a-z]`` ``[!abc]`` one of a set, ``{happy,sad}`` one of the words; none
crosses a ``/``. A pattern acts on every address it matches
(``/mimesys/expression/viseme_* 0`` lets every viseme go, in one batch); one that
matches none is answered with ``/mimesys/error``.

Expression, motion, mute and neutral messages become samples of the ``control`` alias in
the show's store (so the take records them and a replay repeats them exactly);
the others become commands the show runs between frames. An unknown address, a
wrong argument type or count, or an unknown name is counted and answered with
``/mimesys/error s`` (what was wrong), never a crash; malformed datagrams are
counted and dropped (`devices.decoders.oscframe` checks their structure first).
"""

from __future__ import annotations

import ipaddress
import json
import logging
import os
import queue
import re
import socket
import threading

from devices import oscwire
from devices.base import Sample
from devices.registry import URL

from .pipeline import CONTROL

log = logging.getLogger("mimesys.show")

LOOPBACK = ("127.0.0.0/8", "::1")
MAX_TAKES = 20
"""Default for ``?max_takes=``: take files one show's punch-ins may make."""


def parse_allow(text: str, url: str) -> tuple:
    """``?allow=127.0.0.1,10.0.0.0/8`` -> networks (a bare address is a /32 or /128)."""
    nets = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        try:
            nets.append(ipaddress.ip_network(item, strict=False))
        except ValueError:
            raise ValueError(f"--control {url!r}: allow={item!r} is not an address or network "
                             f"(e.g. allow=127.0.0.1,10.0.0.0/8)") from None
    if not nets:
        raise ValueError(f"--control {url!r}: allow= names no address (e.g. allow=127.0.0.1,10.0.0.0/8)")
    return tuple(nets)


PATTERN_CHARS = frozenset("*?[]{}")


def osc_pattern(pattern: str) -> re.Pattern:
    """An OSC 1.0 address pattern as a regular expression matching whole addresses.

    ``?`` one character but ``/``; ``*`` any run of them; ``[abc]``, ``[a-z]``, ``[!a-z]`` one
    character of (not of) the set; ``{foo,bar}`` one of the words. Raises ValueError naming an
    unclosed ``[`` or ``{``."""
    out, i, n = [], 0, len(pattern)
    while i < n:
        c = pattern[i]
        if c == "?":
            out.append("[^/]")
        elif c == "*":
            out.append("[^/]*")
        elif c == "[":
            end = pattern.find("]", i + 1)
            if end < 0:
                raise ValueError(f"unclosed [ in address pattern {pattern!r}")
            body = pattern[i + 1:end]
            neg = body.startswith("!")
            body = body[1:] if neg else body
            parts, j = [], 0
            while j < len(body):
                if j + 2 < len(body) and body[j + 1] == "-":
                    parts.append(f"{re.escape(body[j])}-{re.escape(body[j + 2])}")
                    j += 3
                else:
                    parts.append(re.escape(body[j]))
                    j += 1
            if not parts:
                raise ValueError(f"empty [] in address pattern {pattern!r}")
            out.append(f"[{'^' if neg else ''}{''.join(parts)}{'/' if neg else ''}]")
            i = end
        elif c == "{":
            end = pattern.find("}", i + 1)
            if end < 0:
                raise ValueError(f"unclosed {{ in address pattern {pattern!r}")
            out.append("(?:" + "|".join(re.escape(w) for w in pattern[i + 1:end].split(",")) + ")")
            i = end
        else:
            out.append(re.escape(c))
        i += 1
    return re.compile("".join(out))


def _address(text: str):
    """A socket address as an ip_address (an IPv4-mapped IPv6 sender as its IPv4 address)."""
    ip = ipaddress.ip_address(text.split("%", 1)[0])
    if ip.version == 6 and ip.ipv4_mapped is not None:
        return ip.ipv4_mapped
    return ip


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
        self.allow = tuple(ipaddress.ip_network(n) for n in LOOPBACK)
        self.max_takes = MAX_TAKES
        for key, value in parsed.query:
            if key == "allow":
                self.allow = parse_allow(value, url)
            elif key == "max_takes":
                try:
                    self.max_takes = int(value)
                except ValueError:
                    self.max_takes = 0
                if self.max_takes < 1:
                    raise ValueError(f"--control {url!r}: max_takes={value!r}: expected a whole number >= 1")
            else:
                raise ValueError(f"--control {url!r}: unknown option {key!r} (expected allow=ADDR,NET/BITS "
                                 "or max_takes=N)")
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
        self.refused = 0                       # datagrams from senders outside `allow`, dropped
        self.refused_from: dict[str, int] = {}  # the first few such senders, with their counts
        self._verdicts: dict[str, bool] = {}
        self.warnings: list[str] = []
        family = socket.AF_INET6 if ":" in self.addr[0] else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self.sock.bind(self.addr)
        except OSError as exc:
            self.sock.close()
            raise ValueError(f"--control {url}: cannot listen on {self.addr[0]}:{self.addr[1]}: {exc}") from None
        self.sock.settimeout(0.1)
        self.address = self.sock.getsockname()[:2]  # as bound (port 0: the one the OS gave)
        self.warnings += self._exposure()
        self._init_thread()

    def _exposure(self) -> list[str]:
        """A warning when the port is reachable from beyond this machine."""
        host, port = self.address
        try:
            ip = _address(host)
        except ValueError:
            return []
        if ip.is_loopback:
            return []
        where = "every interface" if ip.is_unspecified else host
        remote = [str(n) for n in self.allow if not (n.network_address.is_loopback and n.broadcast_address.is_loopback)]
        if not remote:
            return [f"control port {self.addr[0]}:{port} listens on {where}, beyond this machine, but takes only "
                    f"loopback senders: add ?allow=ADDRESS or NET/BITS for the director's machine"]
        return [f"control port {self.addr[0]}:{port} listens on {where}, beyond this machine: senders in "
                f"{', '.join(remote)} can drive the show (expressions, overrides, recording)"]

    def allowed(self, host: str) -> bool:
        """Whether a datagram from `host` is taken (the verdicts of the last few hundred senders cached)."""
        verdict = self._verdicts.get(host)
        if verdict is None:
            try:
                ip = _address(host)
                verdict = any(ip in net for net in self.allow if net.version == ip.version)
            except ValueError:
                verdict = False
            if len(self._verdicts) >= 256:
                self._verdicts.clear()
            self._verdicts[host] = verdict
        return verdict

    def counters(self) -> dict:
        """What the server counted (for the show's state and stats)."""
        return {"url": self.url, "received": self.received, "errors": self.errors, "malformed": self.malformed,
                "refused": self.refused, "refused_from": dict(self.refused_from),
                "allow": [str(n) for n in self.allow], "max_takes": self.max_takes}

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
            if not self.allowed(sender[0]):  # dropped unanswered: a stranger learns nothing
                self.refused += 1
                seen = self.refused_from.get(sender[0])
                if seen is not None:
                    self.refused_from[sender[0]] = seen + 1
                elif len(self.refused_from) < 16:  # the first few strangers, each logged once
                    self.refused_from[sender[0]] = 1
                    log.warning("control: datagrams from %s refused (not in allow=%s)", sender[0],
                                ",".join(str(n) for n in self.allow))
                continue
            try:
                messages = [OscMessage(m) for m in split(data)]
            except Exception:  # not OSC: counted, dropped, and the sender is told
                self.malformed += 1
                self.reply(sender, "/mimesys/error", "malformed OSC datagram")
                continue
            for m in messages:
                self.received += 1
                try:
                    problem = self.handle(m.address, list(m.params), sender)
                except Exception as exc:  # whatever a message does, the server goes on
                    problem = f"{m.address}: {type(exc).__name__}: {exc}"
                if problem:
                    self.errors += 1
                    self.reply(sender, "/mimesys/error", problem)

    def addresses(self) -> list[str]:
        """Every address the server answers (what a pattern is matched against)."""
        out = [f"/mimesys/{verb}/{name}" for verb, names in (
            ("expression", self.expressions), ("motion", self.names), ("mute", self.aliases),
            ("calibrate", self.aliases)) for name in sorted(names)]
        return out + ["/mimesys/neutral", "/mimesys/record", "/mimesys/mapping/reload", "/mimesys/state"]

    def handle(self, address: str, params: list, sender) -> str | None:
        """Apply one message (an address or an OSC pattern); returns what was wrong with it, or None."""
        samples: list[Sample] = []
        if PATTERN_CHARS.isdisjoint(address):
            problem = self._apply(address, params, sender, samples)
        else:
            try:
                rx = osc_pattern(address)
            except ValueError as exc:
                return str(exc)
            targets = [a for a in self.addresses() if rx.fullmatch(a)]
            if not targets:
                return f"{address}: the pattern matches no address"
            problems = [p for p in (self._apply(a, params, sender, samples) for a in targets) if p]
            problem = "; ".join(problems[:3]) + (f" (and {len(problems) - 3} more)" if len(problems) > 3 else "") \
                if problems else None
        if samples:  # one batch: a pattern's matches change in the same frame
            stored = self.store.update(CONTROL, samples)
            if self.on_samples is not None:
                self.on_samples(CONTROL, stored)
        return problem

    def _apply(self, address: str, params: list, sender, samples: list) -> str | None:
        parts = address.strip("/").split("/")
        if parts[0] != "mimesys" or len(parts) < 2:
            return f"unknown address {address}: expected /mimesys/..."
        verb, rest = parts[1], "/".join(parts[2:])
        if verb in ("expression", "motion", "mute") or (verb == "neutral" and not rest):
            known = {"expression": self.expressions, "motion": self.names, "mute": self.aliases}.get(verb)
            if known is not None and (not rest or rest not in known):
                return f"{address}: no {verb} {rest!r}"
            if len(params) != 1 or not isinstance(params[0], (int, float)) or isinstance(params[0], str):
                return f"{address}: expected one number, got {params!r}"
            v = float(params[0])
            if v != v or v in (float("inf"), float("-inf")):
                return f"{address}: expected a finite number, got {v}"
            if verb == "expression":
                v = max(v, 0.0)
            elif verb in ("mute", "neutral"):
                v = 1.0 if v else 0.0
            samples.append(Sample(f"{verb}.{rest}" if rest else verb, v, 0))
            return None
        if verb in ("calibrate", "record"):
            if verb == "calibrate" and rest not in self.aliases:
                return f"{address}: no device {rest!r}"
            if len(params) != 1 or params[0] not in ("start", "stop"):
                return f"{address}: expected 'start' or 'stop', got {params!r}"
            self.commands.put((verb, rest, params[0]) if verb == "calibrate" else (verb, params[0], sender))
            return None
        if verb == "mapping" and rest == "reload" and not params:
            self.commands.put(("reload",))
            return None
        if verb == "state" and not rest:
            self.reply(sender, "/mimesys/state", json.dumps(self.state()))
            return None
        return f"unknown address {address}"

    def reply(self, sender, address: str, text: str) -> None:
        """One message back to `sender` (any thread; a failed send is ignored: UDP, best effort)."""
        try:
            self.sock.sendto(oscwire.message(address, text), sender)
        except OSError:
            pass


def reload_refused(running, new) -> str | None:
    """Why a hot reload of `new` over `running` must not happen, or None: a file that would remove every
    entry and every expression (an empty or truncated save) is refused like a parse error."""
    def explicit(m) -> int:
        return sum(not e.auto for e in m.entries) + len(m.expressions)

    if explicit(new) == 0 and explicit(running) > 0:
        return (f"{getattr(new, 'source', '?')}: the file has no [[motion]] entries and no [[expression]]s "
                f"(an empty or truncated save?); the running mapping's {explicit(running)} stay")
    return None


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
