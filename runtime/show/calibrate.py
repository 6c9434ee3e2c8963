"""Calibration: measure a performer's ranges and write them into the mapping file.

``mimesys calibrate RIG --input glove=URL [--rest 3] [--range 8] [--profile NAME]``
runs two timed phases with a live bar per calibrated item:

1. **rest** — hand relaxed, head straight: each item at rest (median);
2. **range** — open and close the hand fully, turn and nod the head: the
   extremes each item reaches.

What is calibrated, for the named devices (`plan`):

* an **entry** that reads only those devices gets a new ``range`` (as it
  always did). A glove entry's range is the span its input reached. A tracker
  entry's (angles, quaternion or position components) starts at the **rest
  pose** and ends at the extreme reached in the entry's direction: the zero
  pose is where the motion rests. An entry's range keeps its direction (a
  reversed range stays reversed);
* a **channel** of those devices read by an entry that combines devices
  (``max(glove.thumb, face.jawOpen)``) or by an ``[auto]`` ARKit entry gets
  its span, ``[calibration.ALIAS] channel = [lo, hi]``, which the mapping lays
  onto 0..1 before any expression reads the channel
  (`runtime.show.channelcal`): that entry's one ``range`` serves several
  performers' inputs, so a performer's span belongs to their channel, not to
  the entry. Only channels that are 0..1 by design (fingers, blend shapes)
  are calibrated so; an angle or a position read with other devices cannot
  be, and is listed. Entries of the first kind that read such a channel are
  measured through its new span.

Warnings (the file is still written): a captured rest outside the span the
range phase reached (the performer moved between the phases, or never came
back to rest); a tracker range whose direction would flip (a rest that moved
past the far end) is reported and that entry keeps its old range.

Everything is written with tomlkit (comments and layout kept byte for byte,
only the numbers change), atomically, keeping the previous file as
``mapping.toml.bak``. With ``--profile NAME`` entry ranges go under
``[profiles.NAME]`` (``motion = [lo, hi]``) and channel spans under
``[profiles.NAME.calibration.ALIAS]``, and ``perform --profile NAME`` lays
both over the mapping: one mapping, several performers. During a show,
``/mimesys/calibrate/ALIAS start|stop`` captures the same way (the span
between start and stop, no rest phase) and writes the file, which the show
then reloads.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import MimesysError
from . import channelcal

TRACKER = re.compile(r"\.(yaw|pitch|roll|q[wxyz]|p[xyz]|[xyz]|az|el)$")
DIGITS = 4
REST_SLACK = 0.05
"""How far (a fraction of the span) a rest may lie outside the range phase's span before it is warned about."""


def calibratable(mapping, aliases: set[str]) -> list[int]:
    """Indices of the explicit entries that read only channels of `aliases` (and read some)."""
    out = []
    for i, e in enumerate(mapping.entries):
        used = {name.split(".", 1)[0] for name in e.refs}
        if not e.auto and used and used <= aliases:
            out.append(i)
    return out


def is_tracker(entry) -> bool:
    return any(TRACKER.search(name) for name in entry.refs)


@dataclass
class Plan:
    """What calibrating some devices measures: entries (their range) and channels (their span)."""

    entries: list[int] = field(default_factory=list)   # entry indices, mapping order
    channels: list[str] = field(default_factory=list)  # "alias.channel", canonical spelling
    skipped: list[str] = field(default_factory=list)   # one line per part that cannot be calibrated

    def __bool__(self) -> bool:
        return bool(self.entries or self.channels)


def plan(mapping, aliases: set[str]) -> Plan:
    """The entries and channels of `aliases` a calibration measures (see the module docstring)."""
    out = Plan(entries=calibratable(mapping, aliases))
    channels, skipped = set(), {}
    for i, e in enumerate(mapping.entries):
        if i in out.entries:
            continue
        for name in e.refs:
            alias, _, channel = name.partition(".")
            if alias not in aliases or not channel:
                continue
            if TRACKER.search(name):
                skipped.setdefault(name, e.name)
            else:
                channels.add(f"{alias}.{channelcal.canonical(channel)}")
    out.channels = sorted(channels)
    out.skipped = [f"{name} (an angle or a position) is read with other devices in {motion}: not calibrated, "
                   "its entry's range stays" for name, motion in sorted(skipped.items())]
    return out


class Capture:
    """The snapshots of a calibration phase (kept whole: a snapshot shares the store's persistent map, so
    holding one costs what changed, not a copy of every channel)."""

    def __init__(self, aliases):
        self.aliases = set(aliases)
        self.snapshots: list = []

    def add(self, snap) -> None:
        self.snapshots.append(dataclasses.replace(snap, arrivals=()))


def channel_values(snapshots, name: str) -> np.ndarray:
    """(F,) raw values of channel `name` ("face.jawOpen") per snapshot; NaN where absent, stale or no number."""
    from devices.decoders.osc import ARKIT_NAMES

    alias, _, channel = name.partition(".")
    spellings = [name] + [f"{alias}.{k}" for k, v in ARKIT_NAMES.items() if v == channel and k != channel]
    out = np.full(len(snapshots), np.nan)
    for f, snap in enumerate(snapshots):
        if snap.stale(name):
            continue
        for n in spellings:
            e = snap.values.get(n)
            if e is not None:
                if isinstance(e.value, (int, float)) and np.isfinite(e.value):
                    out[f] = float(e.value)
                break
    return out


def entry_inputs(mapping, entries: list[int], snapshots) -> np.ndarray:
    """(F, n) raw inputs (before `range`) of `entries` per snapshot; NaN where a channel they read is stale."""
    state = mapping.state(use_numba=False)
    out = np.full((len(snapshots), len(entries)), np.nan)
    for f, snap in enumerate(snapshots):
        state.evaluate(snap)
        for j, i in enumerate(entries):
            if not any(snap.stale(n) for n in mapping.entries[i].refs):
                out[f, j] = state.inputs[i]
    return out


def _outside(rest_vals: np.ndarray, vals: np.ndarray) -> float | None:
    """The rest's median where it lies outside the span of `vals` by more than `REST_SLACK` of it, else None."""
    if not len(rest_vals) or not len(vals):
        return None
    r, lo, hi = float(np.median(rest_vals)), float(vals.min()), float(vals.max())
    slack = REST_SLACK * (hi - lo) + 1e-9
    return r if r < lo - slack or r > hi + slack else None


def ranges(mapping, entries: list[int], rest: np.ndarray | None, span: np.ndarray,
           warnings: list[str] | None = None) -> dict[str, tuple]:
    """{motion name: (lo, hi)} from rest values (F1, n) and range values (F2, n) of `entries`.

    warnings : where given, gets a line per rest outside the range phase's span and per tracker range
    whose direction would flip (that entry is left out: its old range stays)."""
    warnings = warnings if warnings is not None else []
    out = {}
    for j, i in enumerate(entries):
        e = mapping.entries[i]
        vals = span[:, j][np.isfinite(span[:, j])]
        rest_vals = rest[:, j][np.isfinite(rest[:, j])] if rest is not None else np.zeros(0)
        if not len(vals):
            continue
        reversed_ = e.range[1] < e.range[0]
        r = _outside(rest_vals, vals)
        if r is not None:
            warnings.append(f"{e.name}: the rest ({r:.4g}) is outside what the range phase reached "
                            f"({vals.min():.4g} .. {vals.max():.4g}): did the performer move between the phases?")
        if is_tracker(e) and len(rest_vals):
            r = float(np.median(rest_vals))
            far = float(vals.min() if reversed_ else vals.max())
            lo, hi = r, far
            if abs(hi - lo) >= 1e-6 and (hi < lo) != reversed_:
                warnings.append(f"{e.name}: the range from the rest pose ({lo:.4g}) to the far end ({hi:.4g}) runs "
                                f"the other way than [{e.range[0]:g}, {e.range[1]:g}]: the rest moved past the far "
                                "end; not written, the old range stays")
                continue
        else:
            both = np.concatenate([vals, rest_vals])
            lo, hi = float(both.min()), float(both.max())
            if reversed_:
                lo, hi = hi, lo
        if abs(hi - lo) < 1e-6:
            continue  # the input never moved: keep the old range rather than a degenerate one
        out[e.name] = (round(lo, DIGITS), round(hi, DIGITS))
    return out


@dataclass
class Result:
    """What a calibration found: entry ranges, channel spans ({alias: {channel: (lo, hi)}}), warnings."""

    ranges: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    skipped: list = field(default_factory=list)

    def __bool__(self) -> bool:
        return bool(self.ranges or self.channels)

    def __len__(self) -> int:
        return len(self.ranges) + sum(len(c) for c in self.channels.values())

    def lines(self) -> list[str]:
        """One line per value found: ``motion: [lo, hi]``, ``glove.thumb: [lo, hi] (channel)``."""
        out = [f"{name}: [{lo}, {hi}]" for name, (lo, hi) in self.ranges.items()]
        for alias, chans in self.channels.items():
            out += [f"{alias}.{ch}: [{lo}, {hi}] (channel span)" for ch, (lo, hi) in chans.items()]
        return out


def analyse(mapping, aliases: set[str], rest: list, span: list, the_plan: Plan | None = None) -> Result:
    """Channel spans and entry ranges of `aliases` from the snapshots of the rest phase (may be empty) and
    of the range phase."""
    pl = the_plan or plan(mapping, aliases)
    res = Result(skipped=list(pl.skipped))
    for name in pl.channels:
        vals, rest_vals = channel_values(span, name), channel_values(rest, name)
        vals, rest_vals = vals[np.isfinite(vals)], rest_vals[np.isfinite(rest_vals)]
        if not len(vals):
            continue
        r = _outside(rest_vals, vals)
        if r is not None:
            res.warnings.append(f"{name}: the rest ({r:.4g}) is outside what the range phase reached "
                                f"({vals.min():.4g} .. {vals.max():.4g}): did the performer move between the phases?")
        both = np.concatenate([vals, rest_vals])
        lo, hi = round(float(both.min()), DIGITS), round(float(both.max()), DIGITS)
        if hi - lo < 1e-6:
            continue  # never moved: the old span (or none) stays
        alias, _, channel = name.partition(".")
        res.channels.setdefault(alias, {})[channel] = (lo, hi)
    if pl.entries:
        # entries are measured through the channels' new spans, as the show will read them
        measured = dataclasses.replace(mapping, calibration=channelcal.merged(mapping.calibration, res.channels))
        rest_in = entry_inputs(measured, pl.entries, rest) if rest else None
        res.ranges = ranges(measured, pl.entries, rest_in, entry_inputs(measured, pl.entries, span), res.warnings)
    return res


def write_calibration(path, updates: dict[str, tuple], channels: dict | None = None,
                      profile: str | None = None) -> Path:
    """Write entry ranges and channel spans into the mapping file atomically; the previous file stays as
    ``NAME.bak``. profile: under ``[profiles.NAME]`` (and ``[profiles.NAME.calibration.ALIAS]``)."""
    import tomlkit

    p = Path(path)
    text = p.read_text(encoding="utf-8")
    doc = tomlkit.parse(text)
    if profile:
        profiles = doc.get("profiles")
        if profiles is None:
            profiles = tomlkit.table(is_super_table=True)
            doc["profiles"] = profiles
        table = profiles.get(profile)
        if table is None:
            table = tomlkit.table()
            profiles[profile] = table
        for name, (lo, hi) in updates.items():
            _set(table, name, [lo, hi])
        root = table
    else:
        for table in doc.get("motion", []):
            name = table.get("name")
            if name in updates:
                _set(table, "range", list(updates[name]))
        root = doc
    if channels:
        cal = root.get("calibration")
        if cal is None:
            cal = tomlkit.table(is_super_table=True)
            root["calibration"] = cal
        for alias, chans in channels.items():
            t = cal.get(alias)
            new = t is None
            if new:
                t = tomlkit.table()
                cal[alias] = t
            for ch, (lo, hi) in chans.items():
                _set(t, ch, [lo, hi])
            if new:
                t.add(tomlkit.nl())
    tmp = p.with_name(p.name + ".partial")
    tmp.write_text(tomlkit.dumps(doc), encoding="utf-8")
    shutil.copy2(p, p.with_name(p.name + ".bak"))
    os.replace(tmp, p)
    return p


def write_ranges(path, updates: dict[str, tuple], profile: str | None = None) -> Path:
    """Write entry ranges only (see `write_calibration`)."""
    return write_calibration(path, updates, None, profile)


def _set(table, key: str, value: list) -> None:
    """Replace a value keeping its comment and spacing (tomlkit trivia)."""
    import tomlkit

    new = tomlkit.array(value)
    old = table.get(key)
    if old is not None and hasattr(old, "trivia"):
        for attr in ("indent", "comment_ws", "comment", "trail"):
            setattr(new.trivia, attr, getattr(old.trivia, attr))
    table[key] = new


def apply_profile(mapping, profile: str):
    """A copy of `mapping` with ``[profiles.NAME]`` over it: entry ranges (``motion = [lo, hi]``) and
    channel spans (``[profiles.NAME.calibration.ALIAS]``, over the mapping's own ``[calibration]``)."""
    table = (mapping.profiles or {}).get(profile)
    if table is None:
        known = ", ".join(sorted(mapping.profiles or {})) or "none"
        raise MimesysError(f"{mapping.source}: no profile {profile!r} (profiles: {known})")
    entries = []
    for e in mapping.entries:
        r = table.get(e.name)
        if r is not None:
            if (not isinstance(r, list) or len(r) != 2 or not all(isinstance(v, (int, float)) for v in r)
                    or r[0] == r[1]):
                raise MimesysError(f"{mapping.source}: [profiles.{profile}] {e.name} = {r!r}: expected [lo, hi]")
            e = dataclasses.replace(e, range=(float(r[0]), float(r[1])))
        entries.append(e)
    calibration = mapping.calibration
    if "calibration" in table:
        problems = []
        spans = channelcal.parse_table(table["calibration"], lambda a, c, m: problems.append(m),
                                       where=f"profiles.{profile}.calibration")
        if problems:
            raise MimesysError(f"{mapping.source}: {problems[0]}")
        calibration = channelcal.merged(calibration, spans)
    return dataclasses.replace(mapping, entries=entries, calibration=calibration)


# -- the command ----------------------------------------------------------------
def run(rig, inputs: dict[str, str], path: str, *, rest_s: float, range_s: float, profile: str | None,
        out=None, fps: float = 60.0) -> Result:
    """Open the devices, run both phases, write what was found (see the module docstring)."""
    from devices import registry
    from devices.base import ChannelStore

    from .mapping import load_mapping

    out = out or sys.stderr
    mapping = load_mapping(path, rig.library.names, aliases=inputs, clamps=[m.clamp for m in rig.library])
    if profile and profile in (mapping.profiles or {}):
        mapping = apply_profile(mapping, profile)  # measured through what the profile already holds
    aliases = set(inputs)
    pl = plan(mapping, aliases)
    if not pl:
        raise MimesysError(f"{path}: no [[motion]] entry reads {', '.join(sorted(inputs))}: nothing to calibrate"
                           + (f" ({'; '.join(pl.skipped)})" if pl.skipped else ""))
    for line in pl.skipped:
        print(f"calibrate: {line}", file=out)
    store = ChannelStore(stamp=True)
    devs = [registry.make(url, alias=a, store=store) for a, url in inputs.items()]
    tty = out.isatty()
    try:
        for d in devs:
            d.open()
        _wait_live(devs, store)
        rest = _phase("REST: relax the hand, look straight ahead", rest_s, store, mapping, pl, out, tty, fps)
        span = _phase("RANGE: open and close the hand fully, turn and nod the head", range_s, store, mapping, pl,
                      out, tty, fps)
    finally:
        for d in devs:
            d.close()
    found = analyse(mapping, aliases, rest, span, pl)
    for line in found.warnings:
        print(f"calibrate: warning: {line}", file=out)
    if not found:
        raise MimesysError("no input moved during the range phase: nothing written")
    write_calibration(path, found.ranges, found.channels, profile)
    return found


def _wait_live(devs, store, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if all(d.counters.samples > 0 for d in devs):
            return
        time.sleep(0.05)
    silent = [f"{d.alias} ({d.url}: {d.state.value}{', ' + d.last_error if d.last_error else ''})"
              for d in devs if d.counters.samples == 0]
    raise MimesysError(f"no data from {', '.join(silent)} within {timeout:.0f} s")


class _Bars:
    """Each calibrated item's latest value and the span it reached so far, drawn a few times a second."""

    def __init__(self, mapping, pl: Plan):
        self.mapping, self.plan = mapping, pl
        self.state = mapping.state(use_numba=False)
        self.labels = [mapping.entries[i].name for i in pl.entries] + list(pl.channels)
        n = len(self.labels)
        self.last, self.lo, self.hi = np.full(n, np.nan), np.full(n, np.inf), np.full(n, -np.inf)

    def add(self, snap) -> None:
        vals = np.full(len(self.labels), np.nan)
        if self.plan.entries:
            self.state.evaluate(snap)
            for j, i in enumerate(self.plan.entries):
                if not any(snap.stale(n) for n in self.mapping.entries[i].refs):
                    vals[j] = self.state.inputs[i]
        k = len(self.plan.entries)
        for j, name in enumerate(self.plan.channels):
            vals[k + j] = channel_values([snap], name)[0]
        ok = np.isfinite(vals)
        self.last[ok] = vals[ok]
        self.lo[ok] = np.minimum(self.lo[ok], vals[ok])
        self.hi[ok] = np.maximum(self.hi[ok], vals[ok])

    def text(self, left: float) -> str:
        lines = []
        for label, v, lo, hi in zip(self.labels, self.last, self.lo, self.hi):
            if not np.isfinite(v):
                lines.append(f"  {label:>22}  (no data)")
                continue
            frac = 0.0 if hi - lo < 1e-12 else (v - lo) / (hi - lo)
            lines.append(f"  {label:>22} {v:9.4f} [{'#' * int(round(frac * 30)):<30}] {lo:.3f} .. {hi:.3f}")
        return "\n".join(lines) + f"\n  {left:4.1f} s left"


def _phase(title, seconds, store, mapping, pl: Plan, out, tty, fps) -> list:
    """The snapshots of one timed phase (the calibrated devices' channels), with live bars."""
    cap = Capture({name.partition(".")[0] for name in pl.channels}
                  | {n.partition(".")[0] for i in pl.entries for n in mapping.entries[i].refs})
    bars = _Bars(mapping, pl)
    print(f"{title} ({seconds:g} s)", file=out, flush=True)
    t_end = time.monotonic() + seconds
    next_bar = 0.0
    while (now := time.monotonic()) < t_end:
        snap = store.snapshot()
        cap.add(snap)
        bars.add(snap)
        if now >= next_bar:
            next_bar = now + (0.1 if tty else 1.0)
            text = bars.text(t_end - now)
            out.write(("\x1b[H\x1b[J" if tty else "") + text + "\n")
            out.flush()
        time.sleep(1.0 / fps)
    if tty:
        print(file=out)
    return cap.snapshots
