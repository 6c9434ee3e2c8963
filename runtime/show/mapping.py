"""Mapping files: device channels -> Basic Motion weights, compiled once, evaluated per frame.

A mapping file (TOML; docs/show.md and the README describe it)::

    [devices]                       # alias = URL; the CLI's --input ALIAS=URL overrides or adds
    glove = "serial:///dev/ttyUSB0?protocol=5dt"
    face  = "vmc://127.0.0.1:39539"

    [auto]                          # alias = "arkit" | "off"   (see "ARKit by default")
    face = "arkit"

    [[motion]]
    name     = "jaw_open"                          # a motion of the library (required)
    input    = "max(glove.thumb, face.jawOpen)"    # expression (required), `runtime.show.expr`
    range    = [0.15, 0.85]                        # input -> 0..1; reversed = inverted; default [0, 1]
    filter   = "one_euro:min_cutoff=1.0,beta=0.02" # none | ema:alpha=A | one_euro:...; default none
    deadzone = 0.05                                # fraction of the range; default 0
    curve    = "smoothstep"                        # linear | smoothstep | gamma:G | points:...; default linear
    gain     = 1.0                                 # default 1
    clamp    = [0.0, 1.2]                          # default: the motion's own clamp, else [0, 1]
    release  = 0.3                                 # seconds to ease to rest (or back) on loss; default 0.3
    on_loss  = "release"                           # "release" | "hold"
    takeover = "soft"                              # a director's hand-back: "soft" | "ease"; default by input

``[[expression]]`` and ``[profiles.*]`` are kept raw (`Mapping.expressions`,
`Mapping.profiles`) for show control. ``[calibration.ALIAS]`` ``channel = [lo, hi]``
(`Mapping.calibration`; `mimesys calibrate` writes it) lays a performer's span
of a channel onto 0..1 before any expression reads it (`runtime.show.channelcal`).

**Pipeline** of one entry, in this order:

    input -> range -> filter -> deadzone -> curve -> gain -> (loss easing) -> clamp

* range: u = (x − lo) / (hi − lo), clipped to [0, 1]. It comes first so that
  ranges are calibrated on the raw input (what `mimesys calibrate` observes),
  and everything after it works in unit-free 0..1 terms: the same One Euro β
  suits a glove (0..1) and a tracker (degrees).
* filter before deadzone and curve: the smoother sees the calibrated signal
  before any nonlinearity, so sensor noise is not amplified by a steep curve
  (gamma < 1 near 0) or turned into chatter at the deadzone threshold; and a
  convex filter keeps u in [0, 1], the curves' domain.
* deadzone d: 0 up to d, then (u − d)/(1 − d) (no jump, still reaches 1).
* gain scales the curve's output; clamp is last, so the weight is always in
  the motion's clamp range.

**Time.** The frame time is ``snap.taken_ns``. An entry's filter advances only
when one of the channels it reads has a sample newer than at its last update,
with Te from the samples' ``host_ns`` (the newest among its channels); otherwise
it holds. Nothing depends on the wall clock, so a replay on a virtual clock with
the same samples and frame times gives identical weights.

**Loss.** When every device an entry reads is stale or lost, its weight eases
to rest (0, inside the clamp) over ``release`` seconds (smoothstep in time), or
holds (``on_loss = "hold"``); when a device returns the weight eases back to the
live value over the same time. A ``fresh(a, b)`` that switches branch eases the
same way (and restarts the filter at the new branch's value). An entry that has
never had a usable sample rests. Values of stale channels inside a live entry
are the last ones received: wrap them in ``fresh(x, 0)`` to drop them.

**Angles.** ``BASE.yaw``, ``BASE.pitch``, ``BASE.roll`` (degrees) derive from the
quaternion channels ``BASE.qx qy qz qw``: Unity's order for VMC bones, the
trackers' azimuth/elevation/roll for FASTRAK and Flock stations
(`runtime.show.euler`). A device that sends the angle itself is read as sent:
``BASE.yaw`` reads a channel of that name or one spelt ``BASEYaw``, so
``face.head.yaw`` reads the Live Link Face app's ``headYaw`` and
``face.leftEye.pitch`` its ``leftEyePitch`` (radians, as the app sends them).
An angle of a base that has sent nothing reads 0, like any missing channel; once it has sent
any quaternion component the others read 0 until they come (a sender of changed channels only may
send ``qy`` alone), and four zeros have no orientation (non-finite: held).
Tuple-valued channels expose ``.x .y .z .w`` and ``.0 .1 ...``.

**Non-finite values** (NaN/inf samples, 1/0) are counted in
`MappingState.nonfinite` and never reach a weight: the entry holds its last
value.

**Evaluation.** Every expression compiles once into one array program over all
entries (`runtime.show.program`); a frame gathers the referenced channels, runs
the program and the pipeline above for every entry in two compiled kernels
(`runtime.show.kernels`, numba), or in numpy calls where numba is missing.
Both paths give the same weights.

**ARKit by default.** A library motion whose name is an ARKit blend-shape name in
any spelling the decoders accept (``jawOpen``, ``JawOpen``, ``mouthSmile_L``,
``mouthSmileLeft``, ``EyeBlink_L``) is driven, with no entry, by the camelCase
channel of every alias that auto-drives (``face.jawOpen``; several aliases: the
largest live one). ``[auto]`` names the aliases (``"arkit"`` or ``"off"``;
unlisted aliases are off). Without ``[auto]``, every alias whose device can send
face shapes auto-drives: ``vmc``, ``livelink``, ``osc``, ``replay`` and
``sim://face`` URLs. Explicit entries win.
"""

from __future__ import annotations

import difflib
import math
import operator
import os
import re
from dataclasses import dataclass, field
from typing import Iterable, Mapping as MappingT, Sequence

import numpy as np

from ..errors import MimesysError
from .curves import Curve, CurveBank, SpecError, deadzone, parse_curve
from .euler import ANGLES, convention_for
from .expr import Call, Chan, ExprError, Num, channels_of, parse_expr
from . import kernels
from .filters import Filter, FilterBank, parse_filter
from .program import Program
from .tomlpos import Positions

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["MappingError", "MotionEntry", "Mapping", "MappingState", "load_mapping", "parse_mapping",
           "bench_mapping", "arkit_motion_name"]

MOTION_KEYS = ("name", "input", "range", "curve", "deadzone", "gain", "filter", "clamp", "release", "on_loss",
               "takeover")
TAKEOVERS = ("soft", "ease")
TOP_KEYS = ("devices", "auto", "motion", "expression", "profiles", "calibration")
AUTO_MODES = ("arkit", "off")
FACE_SCHEMES = ("vmc", "livelink", "osc", "replay")
_ALIAS = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
MISSING_NS = np.iinfo(np.int64).min
"""host_ns of a channel that has no sample (older than any real sample)."""


class MappingError(MimesysError):
    """A mapping file that cannot be used. str: one ``FILE:LINE:COL: what is wrong (expected)`` per problem.

    problems : [(line, col, message)] (line None where no position applies); source : the file.
    """

    def __init__(self, source: str, problems: Sequence[tuple[int | None, int | None, str]]) -> None:
        self.source = str(source)
        self.problems = list(problems)
        self.line, self.col, self.message = self.problems[0]
        super().__init__("\n".join(self._where(l, c) + m for l, c, m in self.problems))

    def _where(self, line, col) -> str:
        return f"{self.source}: " if line is None else f"{self.source}:{line}:{col}: "


@dataclass
class MotionEntry:
    """One compiled-to-be mapping entry (explicit, or auto from ARKit names)."""

    name: str
    motion: int                        # index in library order
    input: str                         # the expression text
    tree: object                       # its parse tree
    range: tuple[float, float] = (0.0, 1.0)
    curve: Curve = Curve("linear")
    deadzone: float = 0.0
    gain: float = 1.0
    filter: Filter = Filter("none")
    clamp: tuple[float, float] = (0.0, 1.0)
    release: float = 0.3
    on_loss: str = "release"
    takeover: str | None = None        # "soft" | "ease"; None: by the input's kind (runtime.show.pipeline)
    auto: bool = False
    where: str = ""                    # "FILE:LINE:COL" of the entry, or "FILE: [auto] ..."
    refs: dict = field(default_factory=dict)  # channel name -> "FILE:LINE:COL" of its first use


def arkit_motion_name(name: str) -> str | None:
    """The ARKit camelCase shape a motion name spells (``mouthSmile_L`` -> ``mouthSmileLeft``), or None."""
    from devices.decoders.osc import ARKIT_NAMES

    return ARKIT_NAMES.get(name)


def _scheme(url: str) -> str:
    return url.split("://", 1)[0].lower() if "://" in url else ""


def _face_capable(url: str) -> bool:
    s = _scheme(url)
    return s in FACE_SCHEMES or (s == "sim" and url.split("://", 1)[1].startswith("face"))


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _near(word: str, choices: Iterable[str], n: int = 3) -> str:
    hits = difflib.get_close_matches(word, list(choices), n=n, cutoff=0.5)
    return ", ".join(hits)


class _Parse:
    """One parse of one file: positions, collected problems, and the checks of each part."""

    def __init__(self, text: str, source: str) -> None:
        self.text, self.source = text, source
        self.problems: list[tuple[int | None, int | None, str]] = []
        self.warnings: list[str] = []
        self.pos = Positions(text)

    def at(self, offset: int) -> tuple[int, int]:
        return self.pos.linecol(offset)

    def error(self, offset: int, message: str) -> None:
        self.problems.append((*self.at(offset), message))

    def where(self, offset: int) -> str:
        line, col = self.at(offset)
        return f"{self.source}:{line}:{col}"


def _toml(text: str, source: str) -> dict:
    from ..limits import check_nesting

    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)$", msg)
        if m:
            line, col = int(m.group(1)), int(m.group(2))
            msg = msg[:m.start()].rstrip()
        else:
            msg = re.sub(r"\s*\(at end of document\)$", "", msg)
            line = text.count("\n") + 1
            col = len(text) - (text.rfind("\n") + 1) + 1
        raise MappingError(source, [(line, col, f"{msg} (expected valid TOML)")]) from None
    except RecursionError:
        raise MappingError(source, [(1, 1, "TOML nested too deeply")]) from None
    try:
        check_nesting(raw, "the TOML")
    except MimesysError as exc:
        raise MappingError(source, [(1, 1, str(exc))]) from None
    return raw


def parse_mapping(text: str, motion_names: Sequence[str], *, source: str = "<string>",
                  aliases: MappingT[str, str] | None = None,
                  clamps: Sequence[tuple[float, float]] | None = None) -> "Mapping":
    """Parse and compile a mapping from TOML `text`; raise MappingError naming every problem's place.

    motion_names : the library's motion names in library order; clamps : each
    motion's (lo, hi) clamp in the same order (default [0, 1]); aliases : alias ->
    URL from the command line, overriding or adding to ``[devices]``.
    """
    if clamps is not None and len(clamps) != len(motion_names):
        raise ValueError(f"clamps has {len(clamps)} ranges for {len(motion_names)} motions")
    source = str(source)
    raw = _toml(text, source)
    p = _Parse(text, source)
    names = list(motion_names)
    index = {n: i for i, n in enumerate(names)}

    for key in raw:
        if key not in TOP_KEYS:
            line, col = p.at(p.pos.key("", None, key) if ("", None, key) in p.pos.keys else p.pos.table(key))
            near = _near(key, TOP_KEYS, 1)
            p.warnings.append(f"{source}:{line}:{col}: unknown table [{key}] ignored"
                              + (f" (did you mean [{near}]?)" if near else f" (known: {', '.join(TOP_KEYS)})"))

    devices = _devices(p, raw.get("devices", {}), aliases)
    auto = _auto(p, raw, devices)
    entries = _entries(p, raw.get("motion", []), names, index, devices, clamps)
    expressions = raw.get("expression", [])
    if not isinstance(expressions, list):
        p.error(p.pos.key("", None, "expression"), "expression must be an array of tables [[expression]]")
        expressions = []
    profiles = raw.get("profiles", {})
    if not isinstance(profiles, dict):
        p.error(p.pos.key("", None, "profiles"), "profiles must be a table [profiles.NAME]")
        profiles = {}
    calibration = _calibration(p, raw.get("calibration", {}), devices)
    if p.problems:
        raise MappingError(source, p.problems)

    explicit = {e.name for e in entries}
    auto_aliases = [a for a, mode in auto.items() if mode == "arkit"]
    for i, n in enumerate(names):
        shape = arkit_motion_name(n)
        if shape is None or n in explicit or not auto_aliases:
            continue
        chans = [Chan(f"{a}.{shape}", 0) for a in auto_aliases]
        tree = chans[0] if len(chans) == 1 else Call("max", tuple(Call("fresh", (c, Num(0.0, 0)), 0) for c in chans), 0)
        text_in = chans[0].name if len(chans) == 1 else "max(" + ", ".join(f"fresh({c.name}, 0)" for c in chans) + ")"
        where = f"{source}: [auto] {', '.join(auto_aliases)} -> {n}"
        entries.append(MotionEntry(n, i, text_in, tree, clamp=_default_clamp(clamps, i), auto=True, where=where,
                                   refs={c.name: where for c in chans}))
    entries.sort(key=lambda e: e.motion)
    return Mapping(source=source, text=text, devices=devices, auto=auto, motion_names=names, entries=entries,
                   expressions=list(expressions), profiles=dict(profiles), warnings=p.warnings,
                   calibration=calibration)


def load_mapping(path, motion_names: Sequence[str], *, aliases: MappingT[str, str] | None = None,
                 clamps: Sequence[tuple[float, float]] | None = None) -> "Mapping":
    """Read and parse a mapping file (see `parse_mapping`)."""
    source = os.fspath(path)
    return parse_mapping(read_mapping_text(source), motion_names, source=source, aliases=aliases, clamps=clamps)


def read_mapping_text(path) -> str:
    """A mapping file's text; MappingError naming it when it cannot be read or is not UTF-8."""
    source = os.fspath(path)
    try:
        with open(source, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise MappingError(source, [(None, None, f"cannot read the mapping: {exc.strerror or exc}")]) from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise MappingError(source, [(line, 1, "not UTF-8 text (expected a TOML file)")]) from None


def _default_clamp(clamps, i: int) -> tuple[float, float]:
    return (0.0, 1.0) if clamps is None else (float(clamps[i][0]), float(clamps[i][1]))


def _devices(p: _Parse, table, aliases) -> dict[str, str]:
    out: dict[str, str] = {}
    if not isinstance(table, dict):
        p.error(p.pos.key("", None, "devices"), "devices must be a table: [devices] alias = \"URL\"")
        table = {}
    for alias, url in table.items():
        if not _ALIAS.match(alias) or alias.startswith("__"):
            p.error(p.pos.key("devices", None, alias),
                    f"device alias {alias!r} must be a name (letters, digits, '_'; not starting with '__')")
        elif not isinstance(url, str) or not url:
            p.error(p.pos.value("devices", None, alias), f"device {alias}: expected a URL string like \"vmc://127.0.0.1:39539\"")
        else:
            out[alias] = url
    for alias, url in (aliases or {}).items():
        if not _ALIAS.match(alias) or alias.startswith("__") or not isinstance(url, str) or not url:
            raise MappingError("--input", [(None, None, f"{alias}={url}: expected ALIAS=URL with ALIAS a name "
                                                        "(letters, digits, '_')")])
        out[alias] = url
    return out


def _auto(p: _Parse, raw: dict, devices: dict[str, str]) -> dict[str, str]:
    if "auto" not in raw:
        return {a: "arkit" if _face_capable(u) else "off" for a, u in devices.items()}
    table = raw["auto"]
    if not isinstance(table, dict):
        p.error(p.pos.key("", None, "auto"), "auto must be a table: [auto] alias = \"arkit\" | \"off\"")
        return {}
    out = {a: "off" for a in devices}
    for alias, mode in table.items():
        if alias not in devices:
            near = _near(alias, devices, 1)
            p.error(p.pos.key("auto", None, alias), f"[auto] names unknown device {alias!r}"
                    + (f" (did you mean {near}?)" if near else f" (devices: {', '.join(devices) or 'none'})"))
        elif mode not in AUTO_MODES:
            p.error(p.pos.value("auto", None, alias), f"[auto] {alias} = {mode!r} (expected \"arkit\" or \"off\")")
        else:
            out[alias] = mode
    return out


def _calibration(p: _Parse, table, devices: dict[str, str]) -> dict:
    from .channelcal import parse_table

    def problem(alias, channel, message):
        if alias is None:
            p.error(p.pos.key("", None, "calibration"), message)
        elif channel is None:
            p.error(p.pos.table(f"calibration.{alias}") or p.pos.key("calibration", None, alias), message)
        else:
            p.error(p.pos.value(f"calibration.{alias}", None, channel), message)

    out = parse_table(table, problem)
    for alias in out:
        if alias not in devices:
            line, col = p.at(p.pos.table(f"calibration.{alias}"))
            p.warnings.append(f"{p.source}:{line}:{col}: [calibration.{alias}] names no device of the mapping "
                              f"(devices: {', '.join(devices) or 'none'}): not used")
    return out


def _entries(p: _Parse, motions, names, index, devices, clamps) -> list[MotionEntry]:
    if not isinstance(motions, list):
        p.error(p.pos.key("", None, "motion"), "motion must be an array of tables: [[motion]]")
        return []
    out: list[MotionEntry] = []
    seen: dict[str, str] = {}
    for k, m in enumerate(motions):
        head = p.pos.table("motion", k)
        if not isinstance(m, dict):
            p.error(head, "each [[motion]] must be a table with name and input")
            continue
        e = _entry(p, k, m, names, index, devices, clamps)
        if e is None:
            continue
        if e.name in seen:
            p.error(p.pos.value("motion", k, "name"), f"motion {e.name!r} is mapped twice (first at {seen[e.name]})")
            continue
        seen[e.name] = e.where
        out.append(e)
    return out


def _entry(p: _Parse, k: int, m: dict, names, index, devices, clamps) -> MotionEntry | None:
    pos = p.pos
    n_problems = len(p.problems)
    val = lambda key: pos.value("motion", k, key)  # noqa: E731 - offset of a key's value
    for key in m:
        if key not in MOTION_KEYS:
            near = _near(key, MOTION_KEYS, 1)
            p.error(pos.key("motion", k, key), f"unknown key {key!r} in [[motion]]"
                    + (f" (did you mean {near}?)" if near else f" (expected {', '.join(MOTION_KEYS)})"))
    name = m.get("name")
    if name is None:
        p.error(pos.table("motion", k), "[[motion]] needs name = \"MOTION\" (a motion of the library)")
    elif not isinstance(name, str):
        p.error(val("name"), f"name must be a string, got {type(name).__name__}")
        name = None
    elif name not in index:
        near = _near(name, names)
        p.error(val("name"), f"unknown motion {name!r}" + (f" (nearest: {near})" if near else
                ("" if names else " (the library has no motions)")))
    tree, text = None, None
    kw_refs: dict[str, str] = {}
    if "input" not in m:
        p.error(pos.table("motion", k), "[[motion]] needs input = \"EXPRESSION\" (e.g. \"glove.thumb\")")
    elif _is_number(m["input"]):
        text = repr(float(m["input"]))
        tree = Num(float(m["input"]), 0)
    elif not isinstance(m["input"], str):
        p.error(val("input"), f"input must be an expression string, got {type(m['input']).__name__}")
    else:
        text = m["input"]
        try:
            tree = parse_expr(text)
        except ExprError as exc:
            p.error(pos.string_char(val("input"), exc.offset, text), exc.message)
        if tree is not None and not channels_of(tree):
            folded = Program(lambda alias, base: "unity")
            value = folded._const_val.get(folded.compile(tree).slot)
            if value is not None and not math.isfinite(value):
                p.error(val("input"), f"input {text!r} is always {value} (a division by zero?); expected a finite value")
        if tree is not None:
            for c in channels_of(tree):
                alias = c.name.split(".", 1)[0]
                kw_refs.setdefault(c.name, p.where(pos.string_char(val("input"), c.pos, text)))
                if alias not in devices:
                    near = _near(alias, devices, 1)
                    p.error(pos.string_char(val("input"), c.pos, text),
                            f"unknown device {alias!r} in {c.name!r} (" + (f"did you mean {near!r}? " if near else
                            f"devices: {', '.join(devices) or 'none'}; ") + f"add it under [devices] or pass "
                            f"--input {alias}=URL)")
    kw: dict = {}
    kw["range"] = _pair(p, m, k, "range", distinct=True)
    kw["clamp"] = _pair(p, m, k, "clamp", ordered=True)
    for key in ("deadzone", "gain", "release"):
        if key in m:
            v = m[key]
            if not _is_number(v):
                p.error(val(key), f"{key} must be a finite number, got {v!r}")
            elif key == "deadzone" and not 0 <= v < 1:
                p.error(val(key), f"deadzone must be in [0, 1) (a fraction of the range), got {v!r}")
            elif key == "release" and v < 0:
                p.error(val(key), f"release must be >= 0 seconds, got {v!r}")
            else:
                kw[key] = float(v)
    for key, parse in (("curve", parse_curve), ("filter", parse_filter)):
        if key in m:
            try:
                kw[key] = parse(m[key])
            except SpecError as exc:
                spec = m[key] if isinstance(m[key], str) else None
                p.error(pos.string_char(val(key), exc.offset, spec) if spec else val(key), exc.message)
    if "on_loss" in m:
        if m["on_loss"] not in ("release", "hold"):
            p.error(val("on_loss"), f"on_loss = {m['on_loss']!r} (expected \"release\" or \"hold\")")
        else:
            kw["on_loss"] = m["on_loss"]
    if "takeover" in m:
        if m["takeover"] not in TAKEOVERS:
            p.error(val("takeover"), f"takeover = {m['takeover']!r} (expected \"soft\" or \"ease\")")
        else:
            kw["takeover"] = m["takeover"]
    if len(p.problems) > n_problems:
        return None
    i = index[name]
    if kw["clamp"] is None:
        kw["clamp"] = _default_clamp(clamps, i)
    if kw["range"] is None:
        kw["range"] = (0.0, 1.0)
    return MotionEntry(name, i, text, tree, **kw, where=p.where(pos.table("motion", k)), refs=kw_refs)


def _pair(p: _Parse, m: dict, k: int, key: str, distinct: bool = False, ordered: bool = False):
    if key not in m:
        return None
    v = m[key]
    at = p.pos.value("motion", k, key)
    if not (isinstance(v, list) and len(v) == 2 and all(_is_number(x) for x in v)):
        p.error(at, f"{key} must be [lo, hi], two finite numbers, got {v!r}")
        return None
    lo, hi = float(v[0]), float(v[1])
    if distinct and lo == hi:
        p.error(at, f"{key} = [{lo:g}, {hi:g}] is empty (expected lo != hi; reversed inverts)")
        return None
    if ordered and lo > hi:
        p.error(at, f"{key} = [{lo:g}, {hi:g}] (expected lo <= hi)")
        return None
    return lo, hi


@dataclass
class Mapping:
    """A parsed, compiled mapping. `state()` gives a fresh evaluator; the Mapping itself is immutable."""

    source: str
    text: str
    devices: dict[str, str]
    auto: dict[str, str]
    motion_names: list[str]
    entries: list[MotionEntry]
    expressions: list[dict] = field(default_factory=list)
    profiles: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    calibration: dict = field(default_factory=dict)  # alias -> {channel: (lo, hi)}, runtime.show.channelcal

    def __post_init__(self) -> None:
        self._compiled = _Compiled(self)
        self._document = None

    @property
    def channels(self) -> set[str]:
        """Every channel name the entries reference, as written ("glove.thumb", "body.Head.yaw")."""
        return set(self._compiled.refs)

    def state(self, use_numba: bool | None = None) -> "MappingState":
        """A fresh evaluator (see MappingState; use_numba picks the compiled or the numpy path)."""
        return MappingState(self, use_numba)

    def document(self):
        """The file as a tomlkit document (edits round-trip with comments and layout kept)."""
        if self._document is None:
            import tomlkit

            self._document = tomlkit.parse(self.text)
        return self._document


class _Compiled:
    """Arrays shared by every state of one mapping: the program and the per-entry constants."""

    def __init__(self, m: Mapping) -> None:
        def convention(alias: str, base: str) -> str:
            return convention_for(m.devices.get(alias), base)

        from .channelcal import apply as calibrated

        prog = Program(convention)
        codes = [prog.compile(calibrated(e.tree, m.calibration)) for e in m.entries]
        prog.finish()
        self.program = prog
        self.entries = m.entries
        E = len(m.entries)
        self.n_motions = len(m.motion_names)
        self.motion = np.array([e.motion for e in m.entries], dtype=np.intp)
        self.roots = np.array([c.slot for c in codes], dtype=np.intp)
        self.refs: dict[str, str] = {}
        for e in m.entries:
            for name, where in e.refs.items():
                self.refs.setdefault(name, where)
        # gather
        self.leaf_names = [lf.name for lf in prog.leaves]
        self.leaf_slots = np.array(prog.leaf_slots, dtype=np.intp)
        self.fallback = [(lf.alt, lf.parent, lf.comp) for lf in prog.leaves]
        self.fallback_idx = [i for i, lf in enumerate(prog.leaves) if lf.alt or lf.parent]
        self.leaf_defaults = [_LOOK_AGAIN if lf.alt or lf.parent else _MISSING for lf in prog.leaves]
        self.pres_slots = np.array([s for s, _ in prog.presence], dtype=np.intp)
        self.pres_leaf = np.array([i for _, i in prog.presence], dtype=np.intp)
        assert not any(prog.leaves[i].parent for i in self.pres_leaf)
        self.const_slots = np.array([s for s, _ in prog.consts], dtype=np.intp)
        self.const_vals = np.array([v for _, v in prog.consts], dtype=np.float64)
        # per entry: its leaves and devices
        leaves = [sorted(c.leaves) for c in codes]
        self.has_leaves = np.array([bool(lv) for lv in leaves], dtype=bool)
        self.all_have_leaves = bool(self.has_leaves.all()) and E > 0
        self.no_entries = np.zeros(E, dtype=bool)
        width = max([len(lv) for lv in leaves] + [1])
        pad = len(prog.leaves)  # index of an extra slot that always holds MISSING_NS
        self.leaf_table = np.array([lv + [pad] * (width - len(lv)) for lv in leaves], dtype=np.intp).reshape(E, width)
        self.aliases = sorted({a for c in codes for a in c.aliases} | {a for _, a in prog.live})
        col = {a: j for j, a in enumerate(self.aliases)}
        D = len(self.aliases)
        self.inc = np.zeros((E, D), dtype=bool)      # entry reads device
        self.cond = np.zeros((E, D), dtype=bool)     # entry's fresh() tests device
        for r, c in enumerate(codes):
            for a in c.aliases:
                self.inc[r, col[a]] = True
            for a in c.fresh:
                self.cond[r, col[a]] = True
        self.has_dev = self.inc.any(axis=1)
        self.any_fresh = bool(self.cond.any())
        self.live_slots = np.array([s for s, _ in prog.live], dtype=np.intp)
        self.live_cols = np.array([col[a] for _, a in prog.live], dtype=np.intp)
        # pipeline constants
        lo = np.array([e.range[0] for e in m.entries], dtype=np.float64)
        hi = np.array([e.range[1] for e in m.entries], dtype=np.float64)
        self.range_lo, self.range_inv = lo, 1.0 / (hi - lo) if E else np.zeros(0)
        self.dead = np.array([e.deadzone for e in m.entries], dtype=np.float64)
        self.any_dead = bool((self.dead > 0).any())
        self.gain = np.array([e.gain for e in m.entries], dtype=np.float64)
        self.curves = CurveBank([e.curve for e in m.entries])
        self.filters = [e.filter for e in m.entries]
        self.clamp_lo = np.array([e.clamp[0] for e in m.entries], dtype=np.float64)
        self.clamp_hi = np.array([e.clamp[1] for e in m.entries], dtype=np.float64)
        self.rest = np.clip(0.0, self.clamp_lo, self.clamp_hi)
        self.release_ns = np.array([e.release * 1e9 for e in m.entries], dtype=np.float64)
        self.hold = np.array([e.on_loss == "hold" for e in m.entries], dtype=bool)
        self.driven = np.zeros(self.n_motions, dtype=bool)
        self.driven[self.motion] = True
        # the same constants packed for the compiled pipeline (runtime.show.kernels.run_tail)
        fl = self.filters
        cv = [e.curve for e in m.entries]
        self.prm = np.column_stack([
            lo, self.range_inv, self.dead, self.gain, self.clamp_lo, self.clamp_hi, self.rest, self.release_ns,
            [c.gamma for c in cv], [f.alpha for f in fl], [f.min_cutoff for f in fl], [f.beta for f in fl],
            [f.d_cutoff for f in fl], self.hold.astype(np.float64)]).reshape(E, 14).astype(np.float64)
        width = max([len(c.points) for c in cv] + [2])
        self.px, self.py = np.zeros((E, width)), np.zeros((E, width))
        for i, c in enumerate(cv):
            if c.points:
                p = np.asarray(c.points, dtype=np.float64)
                self.px[i, :len(p)], self.py[i, :len(p)] = p[:, 0], p[:, 1]
                self.px[i, len(p):], self.py[i, len(p):] = p[-1, 0], p[-1, 1]
        self.kinds = np.array([[kernels.CURVES[c.kind], kernels.FILTERS[f.kind], max(len(c.points) - 2, 0)]
                               for c, f in zip(cv, fl)], dtype=np.int64).reshape(E, 3)


_MISSING = (0.0, int(MISSING_NS), 0)
_LOOK_AGAIN = (0.0, int(MISSING_NS), -1)  # a distinct object: "absent, but try another spelling"
_first = operator.itemgetter(0)
_second = operator.itemgetter(1)


def _scalar(v) -> float:
    if isinstance(v, tuple):
        return float(v[0]) if v and isinstance(v[0], (int, float)) else math.nan
    return float(v) if isinstance(v, (int, float)) else math.nan


class MappingState:
    """The evaluator of one mapping: filter state, loss easing, counters. One per show (or replay).

    driven : (K,) bool, motions with an entry; channels : the channel names referenced;
    nonfinite : non-finite samples and results seen; inputs : (E,) float64, each entry's
    raw input (its expression's value before `range`, entry order of `Mapping.entries`)
    at the last `evaluate` (NaN before the first, or where non-finite).
    """

    def __init__(self, mapping: Mapping, use_numba: bool | None = None) -> None:
        """use_numba : the compiled kernels (default: where numba imports), else the numpy path."""
        self.mapping = mapping
        self._c = mapping._compiled
        self._numba = kernels.HAVE_NUMBA if use_numba is None else bool(use_numba and kernels.HAVE_NUMBA)
        if self._numba:
            kernels.warm_up()  # compile (or load) now, not on the show's first frame
        self.driven = self._c.driven.copy()
        self.channels = mapping.channels
        self.reset()

    def reset(self) -> None:
        """Forget every filter, easing and counter (as a fresh state)."""
        c = self._c
        E = len(c.entries)
        self.nonfinite = 0
        self.inputs = np.full(E, np.nan)
        self._buf = np.zeros(c.program.n_slots)
        self._buf[c.const_slots] = c.const_vals
        self._bank = FilterBank(c.filters)
        self._leaf_t = np.full(len(c.leaf_names), MISSING_NS, dtype=np.int64)
        self._t_ext = np.full(len(c.leaf_names) + 1, MISSING_NS, dtype=np.int64)
        self._bad_ext = np.zeros(len(c.leaf_names) + 1, dtype=bool)
        self._first = True
        self._lost = np.zeros(E, dtype=bool)
        self._live = np.zeros(len(c.aliases), dtype=bool)
        self._fade_from = c.rest.copy()
        self._fade_t0 = np.full(E, -np.inf)
        self._fade_end = -np.inf  # no easing in progress at or after this time (ns)
        self._out = c.rest.copy()

    def carry(self, old: "MappingState") -> list[str]:
        """Take over `old`'s state (the mapping before a hot reload), entry by entry by motion name,
        so a reload never resets the show: an entry whose input, range, filter kind and devices are
        unchanged keeps its filter (x̂, ê, last sample time); every entry of the same name keeps
        its loss easing (lost, fading, last output). Returns the names whose filter restarts."""
        o, c = old._c, self._c
        index = {e.name: i for i, e in enumerate(o.entries)}
        mine = np.array([index.get(e.name, -1) for e in c.entries], dtype=np.intp)
        same = mine >= 0
        src, dst = mine[same], np.flatnonzero(same)
        self.nonfinite = old.nonfinite
        self._first = old._first
        for name in ("_lost", "_fade_from", "_fade_t0", "_out"):
            getattr(self, name)[dst] = getattr(old, name)[src]
        self._fade_end = float(np.max(self._fade_t0 + c.release_ns)) if len(c.entries) else -np.inf
        was = {a: bool(v) for a, v in zip(o.aliases, old._live)}
        self._live = np.array([was.get(a, False) for a in c.aliases], dtype=bool)
        leaf_t = dict(zip(o.leaf_names, old._leaf_t))
        self._leaf_t = np.array([leaf_t.get(n, MISSING_NS) for n in c.leaf_names], dtype=np.int64)
        self._t_ext[:-1] = self._leaf_t

        def key(m, e):
            urls = sorted((a, m.mapping.devices.get(a)) for a in {r.split(".", 1)[0] for r in e.refs})
            return e.input, e.range, e.filter.kind, urls

        keep = [(i, j) for i, j in zip(src, dst) if key(old, o.entries[i]) == key(self, c.entries[j])]
        if keep:
            i, j = map(np.array, zip(*keep))
            new, was_bank = self._bank, old._bank
            for name in ("value", "dx", "t_last", "started"):
                getattr(new, name)[j] = getattr(was_bank, name)[i]
        kept = {c.entries[j].name for _, j in keep}
        return [e.name for e in c.entries if e.name not in kept]

    # -- per frame -------------------------------------------------------------
    def _gather(self, values: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C,) values, (C,) int64 sample times, (P,) presence flags of the leaves in `values`."""
        c = self._c
        # dict.get with a per-leaf default in C: leaves without another spelling get _MISSING at once,
        # the few with one get a marker and are looked up again
        ents = list(map(values.get, c.leaf_names, c.leaf_defaults))
        for i in c.fallback_idx:
            if ents[i] is _LOOK_AGAIN:
                ents[i] = self._fallback(i, values)
        try:
            vals = np.fromiter(map(_first, ents), np.float64, len(ents))
        except (TypeError, ValueError):  # a tuple-valued channel read whole, or a stray non-number
            vals = np.array([_scalar(e[0]) for e in ents], dtype=np.float64)
        t = np.fromiter(map(_second, ents), np.int64, len(ents))
        # presence leaves are raw angle names (their other spelling already looked up) and quaternion parts
        return vals, t, (t[c.pres_leaf] != MISSING_NS).astype(np.float64)

    def _fallback(self, i: int, values: dict):
        alt, parent, comp = self._c.fallback[i]
        if alt is not None:
            e = values.get(alt)
            if e is not None:
                return e
        if parent is not None:
            e = values.get(parent)
            if e is not None and isinstance(e[0], tuple):
                v = e[0][comp] if comp < len(e[0]) else math.nan
                return (v, e[1], e[2])
        return _MISSING

    def evaluate(self, snap) -> np.ndarray:
        """(K,) float64 weights in library order for snapshot `snap` at frame time ``snap.taken_ns``."""
        c = self._c
        out = np.zeros(c.n_motions)
        if not len(c.entries):
            return out
        now = snap.taken_ns
        buf = self._buf
        with np.errstate(all="ignore"):
            bad_leaf = None
            if c.leaf_names:
                vals, t, present = self._gather(snap.values)
                buf[c.leaf_slots] = vals
                if len(c.pres_slots):
                    buf[c.pres_slots] = present
                if not np.isfinite(vals).all():
                    bad_leaf = ~np.isfinite(vals)
                    self.nonfinite += int((bad_leaf & (t > self._leaf_t)).sum())  # new samples only
                    self._leaf_t = np.maximum(self._leaf_t, t)
                else:
                    self._leaf_t = t
                self._t_ext[:-1] = t
            live = np.array([not snap.stale(a) for a in c.aliases], dtype=bool)
            if len(c.live_slots):
                buf[c.live_slots] = live[c.live_cols]
            if self._numba:
                kernels.run_program(buf, *c.program.flat)
                x = buf[c.roots]
                self.inputs = x  # (E,) raw input values of the entries this frame (calibration reads them)
                if bad_leaf is not None:
                    self._bad_ext[:-1] = bad_leaf
                res = np.empty(len(c.entries))
                b = self._bank
                self.nonfinite += kernels.run_tail(
                    x, self._t_ext, c.leaf_table, self._bad_ext, c.inc, c.cond, live,
                    live if self._first else self._live, now, self._first, c.has_leaves, c.prm, c.kinds, c.px,
                    c.py, b.value, b.dx, b.t_last, b.started, self._fade_from, self._fade_t0, self._out, self._lost,
                    res)
                if bad_leaf is not None:
                    self._bad_ext[:] = False
            else:
                c.program.run(buf)
                x = buf[c.roots]
                self.inputs = x
                res = self._tail(x, live, now, bad_leaf)
        self._live = live
        self._first = False
        out[c.motion] = res
        return out

    def _entry_any(self, leaf_flags: np.ndarray) -> np.ndarray:
        """(E,) True where any leaf of the entry has its flag set."""
        ext = np.zeros(len(leaf_flags) + 1, dtype=bool)
        ext[:-1] = leaf_flags
        return ext[self._c.leaf_table].any(axis=1)

    def _tail(self, x, live, now: int, bad_leaf) -> np.ndarray:
        """The numpy path of range → filter → deadzone → curve → gain → loss easing → clamp; (E,) weights."""
        c = self._c
        E = len(c.entries)
        t_entry = self._t_ext[c.leaf_table].max(axis=1)  # newest sample per entry (padding: MISSING_NS)
        leaf_bad = c.no_entries if bad_leaf is None else self._entry_any(bad_leaf)
        # which devices are there: lost entries, and fresh() switches
        lost = c.has_dev & ~(c.inc & live).any(axis=1) if len(c.aliases) else np.zeros(E, dtype=bool)
        if self._first:
            self._lost, self._live = lost, live
        switched = (c.cond & (live != self._live)).any(axis=1) & ~lost if c.any_fresh else c.no_entries
        u = np.minimum(np.maximum((x - c.range_lo) * c.range_inv, 0.0), 1.0)
        trans = (lost != self._lost) | switched

        # filters advance on new samples (and restart on a fresh() switch)
        bank = self._bank
        upd = (t_entry > bank.t_last) | switched
        if not c.all_have_leaves:
            upd |= ~c.has_leaves & ~bank.started
        if upd.any():
            ok = np.isfinite(x)  # not u: the range's clip would turn inf into 1
            bad = upd & ~ok
            if bad.any():
                self.nonfinite += int((bad & ~leaf_bad).sum())  # 1/0 from finite inputs; bad samples counted
                upd &= ok
            bank.update(upd, u, np.maximum(t_entry, bank.t_last), switched)
        y = bank.value
        if c.any_dead:
            y = deadzone(y, c.dead)
        w = c.gain * c.curves.apply(y)
        w = np.where(np.isfinite(w), w, c.rest)  # never started: rest

        # loss easing: smoothstep in time from the weight at the last change to the target
        if trans.any() and not self._first:
            self._fade_from[trans] = self._out[trans]
            self._fade_t0[trans] = now
            self._fade_end = max(self._fade_end, float((now + c.release_ns[trans]).max()))
        target = np.where(lost, np.where(c.hold, self._fade_from, c.rest), w) if lost.any() else w
        if now < self._fade_end:
            tau = np.ones(len(c.entries))
            np.divide(now - self._fade_t0, c.release_ns, out=tau, where=c.release_ns > 0)
            tau = np.minimum(np.maximum(tau, 0.0), 1.0)
            eased = self._fade_from + (target - self._fade_from) * (tau * tau * (3.0 - 2.0 * tau))
            res = np.where(tau >= 1.0, target, eased)
        else:
            res = target
        res = np.minimum(np.maximum(res, c.clamp_lo), c.clamp_hi)
        if not np.isfinite(res).all():
            res = np.where(np.isfinite(res), res, c.rest)
        self._out = res
        self._lost = lost
        return res

    def missing_channels(self, known: Iterable[str], skip: Iterable[str] = ()) -> list[str]:
        """A warning per referenced channel that `known` (channels seen) lacks, with the nearest known names
        (none for the aliases in `skip`: devices the show did not run, listed at its start)."""
        known = set(known)
        skip = set(skip)
        out = []
        silent: dict[str, list[str]] = {}  # aliases that sent nothing at all: one line each
        heard = {k.split(".", 1)[0] for k in known}
        for name, where in sorted(self._c.refs.items()):
            alias = name.split(".", 1)[0]
            if alias in skip or _satisfied(name, known, self.mapping.devices):
                continue
            if alias not in heard:
                silent.setdefault(alias, []).append(name)
                continue
            same = [k for k in known if k.split(".", 1)[0] == alias]
            near = _near(name, same or known)
            out.append(f"{where}: channel {name!r} never seen" + (f" (nearest: {near})" if near else
                       f" (device {alias!r} sent {len(same)} channels)"))
        for alias, names in silent.items():
            out.append(f"{self._c.refs[names[0]]}: nothing from {alias!r}: the {len(names)} channels the mapping "
                       f"reads from it never seen ({', '.join(names[:3])}{', ...' if len(names) > 3 else ''})")
        return out


def _satisfied(name: str, known: set, devices: dict) -> bool:
    from devices.decoders.osc import ARKIT_NAMES

    if name in known:
        return True
    parts = name.split(".")
    alt = ARKIT_NAMES.get(parts[-1])
    if alt and ".".join(parts[:-1] + [alt]) in known:
        return True
    if len(parts) >= 3 and ".".join(parts[:-1]) in known:
        return True  # a component of a tuple-valued channel
    if parts[-1] in ANGLES and len(parts) >= 2:
        base = ".".join(parts[:-1])
        if len(parts) >= 3 and ".".join(parts[:-2] + [parts[-2] + parts[-1].capitalize()]) in known:
            return True  # Live Link's spelling: head.yaw is headYaw
        if all(f"{base}.{q}" in known for q in ("qx", "qy", "qz", "qw")):
            return True
        flock = {"yaw": "az", "pitch": "el"}.get(parts[-1])
        if flock and f"{base}.{flock}" in known:
            return True
    return False


def bench_mapping(n_motions: int) -> float:
    """Median µs per `MappingState.evaluate` for a realistic mapping of `n_motions` motions."""
    from .mapping_bench import bench

    return bench(n_motions, loop=False)["vector_us"]
