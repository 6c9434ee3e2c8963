"""Calibration: measure a performer's ranges and write them into the mapping file.

``mimesys calibrate RIG --input glove=URL [--rest 3] [--range 8] [--profile NAME]``
runs two timed phases with a live bar per mapping entry:

1. **rest** — hand relaxed, head straight: each entry's input at rest (median);
2. **range** — open and close the hand fully, turn and nod the head: the
   extremes each entry's input reaches.

It then writes each calibrated entry's ``range`` back into the mapping file
(tomlkit: comments and layout kept byte for byte, only the numbers change),
atomically, keeping the previous file as ``mapping.toml.bak``. With
``--profile NAME`` the ranges go under ``[profiles.NAME]`` (``motion = [lo,
hi]``) instead, and ``perform --profile NAME`` applies them: one mapping,
several performers.

An entry's range keeps its direction (a reversed range stays reversed). A
glove channel's range is the span it reached. A tracker channel's (angles,
quaternion or position components) starts at the **rest pose** and ends at
the extreme reached in the entry's direction: the zero pose is where the
motion rests. During a show, ``/mimesys/calibrate/ALIAS start|stop`` captures
the same way (the span between start and stop) and writes the file, which the
show then reloads.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import MimesysError

TRACKER = re.compile(r"\.(yaw|pitch|roll|q[wxyz]|p[xyz]|[xyz]|az|el)$")
DIGITS = 4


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


class Capture:
    """Collects the raw inputs of some entries frame by frame (NaN and stale frames left out)."""

    def __init__(self, entries: list[int]):
        self.entries = list(entries)
        self.values: list[np.ndarray] = []

    def add(self, inputs: np.ndarray) -> None:
        self.values.append(np.asarray(inputs, np.float64)[self.entries].copy())

    def array(self) -> np.ndarray:
        return np.array(self.values).reshape(-1, len(self.entries))


def ranges(mapping, entries: list[int], rest: np.ndarray | None, span: np.ndarray) -> dict[str, tuple]:
    """{motion name: (lo, hi)} from rest values (F1, n) and range values (F2, n) of `entries`."""
    out = {}
    for j, i in enumerate(entries):
        e = mapping.entries[i]
        vals = span[:, j][np.isfinite(span[:, j])]
        rest_vals = rest[:, j][np.isfinite(rest[:, j])] if rest is not None else np.zeros(0)
        if not len(vals):
            continue
        reversed_ = e.range[1] < e.range[0]
        if is_tracker(e) and len(rest_vals):
            r = float(np.median(rest_vals))
            far = float(vals.min() if reversed_ else vals.max())
            lo, hi = r, far
        else:
            both = np.concatenate([vals, rest_vals])
            lo, hi = float(both.min()), float(both.max())
            if reversed_:
                lo, hi = hi, lo
        if abs(hi - lo) < 1e-6:
            continue  # the input never moved: keep the old range rather than a degenerate one
        out[e.name] = (round(lo, DIGITS), round(hi, DIGITS))
    return out


def write_ranges(path, updates: dict[str, tuple], profile: str | None = None) -> Path:
    """Write ranges into the mapping file atomically; the previous file stays as ``NAME.bak``."""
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
    else:
        for table in doc.get("motion", []):
            name = table.get("name")
            if name in updates:
                _set(table, "range", list(updates[name]))
    tmp = p.with_name(p.name + ".partial")
    tmp.write_text(tomlkit.dumps(doc), encoding="utf-8")
    shutil.copy2(p, p.with_name(p.name + ".bak"))
    os.replace(tmp, p)
    return p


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
    """A copy of `mapping` with the ranges of ``[profiles.NAME]`` over its entries' ranges."""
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
    return dataclasses.replace(mapping, entries=entries)


# -- the command ----------------------------------------------------------------
def run(rig, inputs: dict[str, str], path: str, *, rest_s: float, range_s: float, profile: str | None,
        out=None, fps: float = 60.0) -> dict[str, tuple]:
    """Open the devices, run both phases, write the ranges; returns {motion: (lo, hi)}."""
    from devices import registry
    from devices.base import ChannelStore

    from .mapping import load_mapping

    out = out or sys.stderr
    mapping = load_mapping(path, rig.library.names, aliases=inputs, clamps=[m.clamp for m in rig.library])
    entries = calibratable(mapping, set(inputs))
    if not entries:
        raise MimesysError(f"{path}: no [[motion]] entry reads only {', '.join(sorted(inputs))}: nothing to "
                           "calibrate")
    store = ChannelStore(stamp=True)
    devs = [registry.make(url, alias=a, store=store) for a, url in inputs.items()]
    state = mapping.state()
    tty = out.isatty()
    try:
        for d in devs:
            d.open()
        _wait_live(devs, store)
        rest = _phase("REST: relax the hand, look straight ahead", rest_s, store, state, entries, mapping, out,
                      tty, fps)
        span = _phase("RANGE: open and close the hand fully, turn and nod the head", range_s, store, state,
                      entries, mapping, out, tty, fps)
    finally:
        for d in devs:
            d.close()
    found = ranges(mapping, entries, rest, span)
    if not found:
        raise MimesysError("no input moved during the range phase: nothing written")
    write_ranges(path, found, profile)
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


def _phase(title, seconds, store, state, entries, mapping, out, tty, fps) -> np.ndarray:
    cap = Capture(entries)
    print(f"{title} ({seconds:g} s)", file=out, flush=True)
    t_end = time.monotonic() + seconds
    next_bar = 0.0
    while (now := time.monotonic()) < t_end:
        snap = store.snapshot()
        state.evaluate(snap)
        stale = np.array([any(snap.stale(n) for n in mapping.entries[i].refs) for i in entries])
        vals = state.inputs[entries].copy()
        vals[stale] = np.nan
        cap.values.append(vals)
        if now >= next_bar:
            next_bar = now + (0.1 if tty else 1.0)
            _bars(cap, mapping, entries, t_end - now, out, tty)
        time.sleep(1.0 / fps)
    if tty:
        print(file=out)
    return cap.array()


def _bars(cap: Capture, mapping, entries, left: float, out, tty: bool) -> None:
    a = cap.array()
    lines = []
    for j, i in enumerate(entries):
        col = a[:, j][np.isfinite(a[:, j])]
        if not len(col):
            lines.append(f"  {mapping.entries[i].name:>16}  (no data)")
            continue
        lo, hi, v = col.min(), col.max(), col[-1]
        frac = 0.0 if hi - lo < 1e-12 else (v - lo) / (hi - lo)
        bar = "#" * int(round(frac * 30))
        lines.append(f"  {mapping.entries[i].name:>16} {v:9.4f} [{bar:<30}] {lo:.3f} .. {hi:.3f}")
    text = "\n".join(lines) + f"\n  {left:4.1f} s left"
    if tty:
        out.write("\x1b[H\x1b[J" + text + "\n")
    else:
        out.write(text + "\n")
    out.flush()
