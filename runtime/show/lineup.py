"""Which devices a show runs: the ones the performer names.

A mapping's ``[devices]`` declare its aliases (every alias an entry reads must
be declared there or on the command line). Which of them run:

* ``--input ALIAS=URL`` replaces the mapping's device of that alias, or adds one;
* the mapping's simulated devices (``sim://``) run only when the show was
  started with no ``--input`` at all (the "runs anywhere" case) or with
  ``--sim``: a puppeteer who names one real device never finds a simulated
  performer moving the character next to it;
* ``--drop ALIAS`` removes one (a device of the mapping that is not there today).

An alias that does not run is *absent*: the entries that read only absent
aliases rest at 0, and the show lists them once at the start (never per
frame). The start-up line names every device with its kind: ``real`` (a wire:
serial, network, MIDI, HID, audio), ``sim`` (a simulated performer),
``replay`` (a take or a file played back) or ``loop`` (in-process, for tests);
a network input also says where it listens, as bound (``vmc://0.0.0.0:0 (real,
listening on 0.0.0.0:40123)``: port 0 is the one the OS gave).
"""

from __future__ import annotations

from dataclasses import dataclass, field

SIM_SCHEMES = ("sim",)
REPLAY_SCHEMES = ("replay", "midifile", "audiofile")


def device_kind(url: str) -> str:
    """``real`` | ``sim`` | ``replay`` | ``loop`` for a device URL."""
    scheme = url.split("://", 1)[0].lower() if "://" in url else ""
    if scheme in SIM_SCHEMES:
        return "sim"
    if scheme in REPLAY_SCHEMES:
        return "replay"
    if scheme == "loop":
        return "loop"
    return "real"


def hostport(address) -> str:
    """(host, port) as ``host:port`` (``[::1]:port`` for IPv6)."""
    host, port = address[0], address[1]
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


@dataclass
class Lineup:
    """The devices of one show. devices: alias -> URL (opened); absent: alias -> why it does not run."""

    devices: dict[str, str]
    absent: dict[str, str] = field(default_factory=dict)

    def describe(self, bound: dict | None = None) -> str:
        """``glove=serial://... (real), face=vmc://... (real, listening on 127.0.0.1:40123); not running:
        body (sim://tracker, ...)``. bound: alias -> (host, port) a device's socket is bound to, as bound."""
        bound = bound or {}

        def kind(alias: str, url: str) -> str:
            where = bound.get(alias)
            return device_kind(url) + (f", listening on {hostport(where)}" if where else "")

        running = ", ".join(f"{a}={u} ({kind(a, u)})" for a, u in self.devices.items()) or "none"
        if not self.absent:
            return running
        return running + "; not running: " + ", ".join(f"{a} ({why})" for a, why in self.absent.items())


def lineup(declared: dict[str, str], inputs: dict[str, str], *, sim: bool = False, drop=()) -> Lineup:
    """The show's devices from the mapping's `declared` devices (``[devices]`` with `inputs` merged,
    as `parse_mapping` gives them), the command line's `inputs` (``--input``), ``--sim`` and
    ``--drop`` aliases. Raises ValueError for a ``--drop`` the mapping does not declare or that
    ``--input`` names too."""
    drop = list(drop)
    for alias in drop:
        if alias in inputs:
            raise ValueError(f"--drop {alias} and --input {alias}=... name the same device: keep one")
        if alias not in declared:
            raise ValueError(f"--drop {alias}: the mapping has no device {alias!r} "
                             f"(its devices: {', '.join(declared) or 'none'})")
    devices, absent = {}, {}
    for alias, url in declared.items():
        if alias in drop:
            absent[alias] = f"{url}, --drop"
        elif alias not in inputs and inputs and not sim and device_kind(url) == "sim":
            absent[alias] = f"{url}, simulated: --sim runs it beside --input"
        else:
            devices[alias] = url
    return Lineup(devices, absent)


def resting_entries(mapping, absent) -> list[str]:
    """The motions whose every input device is absent: they rest at 0 (listed once at the start)."""
    gone = set(absent)
    out = []
    for e in mapping.entries:
        aliases = {name.split(".", 1)[0] for name in e.refs}
        if aliases and aliases <= gone:
            out.append(e.name)
    return out
