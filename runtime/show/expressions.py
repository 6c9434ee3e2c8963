"""Expressions: named weight sets (the paper's "Basic Expressions") fired by triggers, with envelopes.

    [[expression]]
    name     = "happy"
    weights  = { smile_l = 0.9, smile_r = 0.9, brow_raise_l = 0.35 }
    trigger  = "desk.note.1.36"       # a channel (MIDI notes: velocity scales it), "glove.index > 0.7",
                                      # "key:h" (the show window), or "control" (OSC only)
    kind     = "momentary"            # momentary | latch | timed | oneshot
    attack   = 0.15                   # seconds
    hold     = 0.0                    # seconds (timed: how long it holds)
    release  = 0.4                    # seconds
    mode     = "add"                  # add | max | override
    group    = "mouth"                # one member of a group at a time
    default  = false                  # the group's resting member: full while no other member is up
    blink    = "blend"                # what it does to the live blink / gaze / mouth motions:
    gaze     = "none"                 #   none | blend (scaled by 1 - level) | block (off while it is up)
    mouth    = "none"
    hysteresis = 0.05                 # for threshold triggers: released below threshold - hysteresis
    follow   = false                  # a channel trigger: the amplitude is the channel's value every
                                      # frame while it is above 0 (a voice's viseme weights), not at the press

**Envelope** (exact functions of time, sampled at frame time t). A press at
t_on with the level at L0 rises linearly: ``L = L0 + (1 − L0)·min(1, (t − t_on)/A)``;
a release at t_off from level L1 falls: ``L = L1·max(0, 1 − (t − t_off)/R)``.
``momentary`` releases when the trigger is let go; ``latch`` toggles on each
press; ``timed`` releases at ``t_on + A + hold`` whatever the trigger does;
``oneshot`` releases as soon as the attack ends. The output is ``amp · L`` with
``amp`` the press's strength (a MIDI note's velocity, a control message's
value, else 1).

**Applying**, in file order, over the mapped weights w: ``add``: w += a·v;
``max``: w = max(w, a·v); ``override``: w = (1 − a)·w + a·v, for the motions
the expression names (a = amp·L, v its weight). Before that, the live blink,
gaze and mouth motions are scaled by every active expression's flags (VRM 1.0's
override flags), so a "happy" squint does not fight a live blink (a group's
``default`` member is the rest of the group and never mutes live input). Motion
classes go by name: blink (``blink``, ``eyeBlink``), gaze (``look``,
``eyeLook``), mouth (``jaw``, ``mouth``, ``lip``, ``tongue``, ``viseme``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from .mapping import MappingError

KINDS = ("momentary", "latch", "timed", "oneshot")
MODES = ("add", "max", "override")
FLAGS = ("none", "blend", "block")
CLASSES = {
    "blink": re.compile(r"blink", re.I),
    "gaze": re.compile(r"look", re.I),
    "mouth": re.compile(r"jaw|mouth|lip|tongue|viseme", re.I),
}
_THRESHOLD = re.compile(r"^\s*([A-Za-z_][\w.]*)\s*(>=|<=|>|<)\s*(-?[\d.]+(?:e-?\d+)?)\s*$")
_CHANNEL = re.compile(r"^[A-Za-z_][\w.\-]*\.[\w.\-]+$")
KEYS = ("name", "weights", "trigger", "kind", "attack", "hold", "release", "mode", "group", "default", "follow",
        "blink", "gaze", "mouth", "hysteresis")


def motion_classes(names: list[str]) -> dict[str, np.ndarray]:
    """{"blink"|"gaze"|"mouth": (K,) bool} motions of each override class, by name."""
    return {c: np.array([bool(rx.search(n)) for n in names]) for c, rx in CLASSES.items()}


@dataclass
class Trigger:
    kind: str                  # "channel" | "threshold" | "key" | "control"
    channel: str = ""
    op: str = ">"
    threshold: float = 0.0
    hysteresis: float = 0.05
    key: str = ""
    velocity: bool = False     # a MIDI note: its value at the press is the amplitude

    def held(self, value: float, was_held: bool) -> bool:
        if self.kind == "channel":
            return value > 0.0
        up = self.op in (">", ">=")
        thr = self.threshold if not was_held else self.threshold - (self.hysteresis if up else -self.hysteresis)
        return value > thr if self.op == ">" else value >= thr if self.op == ">=" else \
            value < thr if self.op == "<" else value <= thr


def parse_trigger(text: str, hysteresis: float) -> Trigger:
    t = text.strip()
    if t == "control":
        return Trigger("control")
    if t.startswith("key:") and len(t) > 4:
        return Trigger("key", key=t[4:].lower())
    m = _THRESHOLD.match(t)
    if m:
        return Trigger("threshold", channel=m.group(1), op=m.group(2), threshold=float(m.group(3)),
                       hysteresis=hysteresis)
    if _CHANNEL.match(t):
        return Trigger("channel", channel=t, velocity=".note." in t)
    raise ValueError(f"trigger {text!r}: expected a channel (desk.note.1.36), a threshold "
                     f"(glove.index > 0.7), key:NAME or control")


@dataclass
class Expression:
    name: str
    motions: np.ndarray        # (n,) int motion indices
    values: np.ndarray         # (n,) float64 weights
    trigger: Trigger
    kind: str = "momentary"
    attack: float = 0.15
    hold: float = 0.0
    release: float = 0.4
    mode: str = "add"
    group: str = ""
    default: bool = False
    follow: bool = False       # amplitude = the trigger channel's value, every frame while held
    flags: dict = field(default_factory=dict)  # class -> "blend" | "block"


def parse_expressions(mapping) -> list[Expression]:
    """The mapping's ``[[expression]]`` tables, checked; errors name FILE:LINE:COL."""
    from .tomlpos import Positions

    names = list(mapping.motion_names)
    index = {n: k for k, n in enumerate(names)}
    pos = Positions(mapping.text or "")
    problems, out = [], []

    def err(k, key, msg):
        off = pos.value("expression", k, key) if key else pos.table("expression", k)
        line, col = pos.linecol(off)
        problems.append((line, col, msg))

    seen = set()
    for k, raw in enumerate(mapping.expressions):
        if not isinstance(raw, dict):
            err(k, None, "[[expression]] must be a table")
            continue
        for key in raw:
            if key not in KEYS:
                err(k, key, f"unknown key {key!r} in [[expression]]: expected one of {', '.join(KEYS)}")
        name = raw.get("name")
        if not isinstance(name, str) or not name:
            err(k, "name" if "name" in raw else None, "an [[expression]] needs a name")
            continue
        if name in seen:
            err(k, "name", f"expression {name!r} is defined twice")
        seen.add(name)
        weights = raw.get("weights", {})
        if not isinstance(weights, dict) or not weights:
            err(k, "weights" if "weights" in raw else None, f"expression {name!r} needs weights = {{ motion = w, ... }}")
            continue
        bad = [m for m in weights if m not in index]
        for m in bad:
            import difflib

            near = ", ".join(difflib.get_close_matches(m, names, 3, 0.5))
            err(k, "weights", f"expression {name!r}: unknown motion {m!r}" + (f" (did you mean {near}?)" if near else ""))
        vals = {m: v for m, v in weights.items() if m in index}
        if any(not isinstance(v, (int, float)) or isinstance(v, bool) or not np.isfinite(v) for v in vals.values()):
            err(k, "weights", f"expression {name!r}: weights must be finite numbers")
            continue
        trig = None
        try:
            hyst = float(raw.get("hysteresis", 0.05))
            trig = parse_trigger(str(raw.get("trigger", "control")), hyst)
        except (TypeError, ValueError) as exc:
            err(k, "trigger", str(exc))
        e = Expression(name, np.array([index[m] for m in vals], np.int64), np.array(list(vals.values()), np.float64),
                       trig)
        for key, allowed in (("kind", KINDS), ("mode", MODES)):
            v = raw.get(key, getattr(e, key))
            if v not in allowed:
                err(k, key, f"{key} = {v!r}: expected one of {', '.join(allowed)}")
            else:
                setattr(e, key, v)
        for key in ("attack", "hold", "release"):
            v = raw.get(key, getattr(e, key))
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not 0 <= v < 3600:
                err(k, key, f"{key} = {v!r}: expected seconds >= 0")
            else:
                setattr(e, key, float(v))
        e.group = str(raw.get("group", ""))
        e.default = bool(raw.get("default", False))
        e.follow = bool(raw.get("follow", False))
        if e.follow and trig is not None and trig.kind != "channel":
            err(k, "follow", f"expression {name!r}: follow = true needs a channel trigger (mic.viseme_aa)")
        for c in CLASSES:
            v = raw.get(c, "none")
            if v not in FLAGS:
                err(k, c, f"{c} = {v!r}: expected one of {', '.join(FLAGS)}")
            elif v != "none":
                e.flags[c] = v
        if trig is not None:
            out.append(e)
    if problems:
        raise MappingError(mapping.source, problems)
    return out


class Envelope:
    """The level of one expression over time: exact piecewise-linear attack and release."""

    def __init__(self, attack: float, release: float):
        self.attack, self.release = attack, release
        self.t_on = self.t_off = None   # seconds
        self.l_on = 0.0                  # level when the current attack began
        self.l_off = 0.0                 # level when the current release began

    def level(self, t: float) -> float:
        if self.t_on is None:
            return 0.0
        if self.t_off is not None and t >= self.t_off:
            if self.release <= 0:
                return 0.0
            return self.l_off * max(0.0, 1.0 - (t - self.t_off) / self.release)
        return self._rise(t)

    def _rise(self, t: float) -> float:
        if self.attack <= 0:
            return 1.0
        return self.l_on + (1.0 - self.l_on) * min(1.0, max(0.0, (t - self.t_on) / self.attack))

    def press(self, t: float) -> None:
        self.l_on = self.level(t)
        self.t_on, self.t_off = t, None

    def let_go(self, t: float) -> None:
        if self.t_on is None or (self.t_off is not None and self.t_off <= t):
            return
        self.l_off = self._rise(t)
        self.t_off = t

    @property
    def up(self) -> bool:
        """Pressed and not (yet) released."""
        return self.t_on is not None and self.t_off is None

    def schedule_release(self, at: float) -> None:
        """Release at a known future time (timed, oneshot): the level there is the attack's."""
        self.l_off = self._rise(at)
        self.t_off = at


class ExpressionLayer:
    """Fires, envelopes and applies a mapping's expressions, frame by frame, from the snapshot.

    Every trigger is a channel in the snapshot: device channels, ``control.expression.NAME``
    (director messages) and ``window.key.NAME`` (the show window's keys), so a recorded take
    replays its expressions exactly. Each expression has two sources: its own trigger, and the
    director's cue ``control.expression.NAME`` (whatever the trigger is; for ``trigger =
    "control"`` the two are one). Either one's press fires it (a cue at strength f, f > 0); a
    momentary expression is let go when neither holds it; a new strength while a cue holds it
    sets the amplitude.
    """

    def __init__(self, expressions: list[Expression], names: list[str]):
        self.exprs = expressions
        self.env = [Envelope(e.attack, e.release) for e in expressions]
        self.amp = np.ones(len(expressions))
        self.held = [False] * len(expressions)     # by the expression's own trigger
        self.cued = [False] * len(expressions)     # by the director's cue
        self.cue_seq = [-1] * len(expressions)
        self.classes = motion_classes(names)
        self.channel = [self._channel(e) for e in expressions]
        self.cue = [None if e.trigger.kind == "control" else f"control.expression.{e.name}" for e in expressions]
        self.levels = np.zeros(len(expressions))
        groups: dict[str, list[int]] = {}
        for i, e in enumerate(expressions):
            if e.group:
                groups.setdefault(e.group, []).append(i)
        self.groups = groups
        self.default_of = {g: next((i for i in m if expressions[i].default), None) for g, m in groups.items()}

    @staticmethod
    def _channel(e: Expression) -> str:
        t = e.trigger
        if t.kind == "control":
            return f"control.expression.{e.name}"
        if t.kind == "key":
            return f"window.key.{t.key}"
        return t.channel

    def press(self, i: int, amp: float, t: float) -> None:
        e, env = self.exprs[i], self.env[i]
        if e.kind == "latch" and env.up:
            env.let_go(t)
            return
        self.amp[i] = amp
        env.press(t)
        if e.kind == "timed":
            env.schedule_release(t + e.attack + e.hold)
        elif e.kind == "oneshot":
            env.schedule_release(t + e.attack)
        if e.group:
            for j in self.groups[e.group]:
                if j != i and not self.exprs[j].default:
                    self.env[j].let_go(t)

    def let_go(self, i: int, t: float) -> None:
        if self.exprs[i].kind == "momentary":
            self.env[i].let_go(t)

    def carry(self, old: "ExpressionLayer") -> None:
        """Go on from `old` (before a mapping reload), by expression name: envelopes (latched, timed,
        releasing), amplitudes, what holds each one. A changed trigger starts unheld."""
        index = {e.name: i for i, e in enumerate(old.exprs)}
        for i, e in enumerate(self.exprs):
            j = index.get(e.name)
            if j is None:
                continue
            env, was = self.env[i], old.env[j]
            env.t_on, env.t_off, env.l_on, env.l_off = was.t_on, was.t_off, was.l_on, was.l_off
            self.amp[i], self.levels[i] = old.amp[j], old.levels[j]
            self.cued[i], self.cue_seq[i] = old.cued[j], old.cue_seq[j]
            if old.channel[j] == self.channel[i] and old.exprs[j].trigger == e.trigger:
                self.held[i] = old.held[j]

    @staticmethod
    def _value(snap, ch: str, stale_counts: bool) -> tuple[float, object]:
        entry = snap.values.get(ch)
        v = 0.0
        if entry is not None and not (stale_counts and snap.stale(ch)):
            v = float(entry.value) if isinstance(entry.value, (int, float)) else 0.0
        return (v if np.isfinite(v) else 0.0), entry

    def _triggers(self, snap, t: float) -> None:
        for i, e in enumerate(self.exprs):
            ch = self.channel[i]
            trig = e.trigger
            v, entry = self._value(snap, ch, trig.kind in ("channel", "threshold"))
            held = trig.held(v, self.held[i]) if trig.kind == "threshold" else v > 0.0
            # the envelope starts when the sample arrived, not at the frame: exact at any frame rate
            at = min(t, entry.host_ns / 1e9) if entry is not None else t
            if held and not self.held[i]:
                amp = v if (trig.velocity or trig.kind == "control") else 1.0
                if not self.cued[i]:
                    self.press(i, min(max(amp, 0.0), 4.0), at)
            elif not held and self.held[i] and not self.cued[i]:
                self.let_go(i, t if entry is None or snap.stale(ch) else at)
            elif held and trig.kind == "control" and entry.seq != self.cue_seq[i]:
                self.amp[i] = min(max(v, 0.0), 4.0)  # the director's new strength
            if held and e.follow and not self.cued[i]:
                self.amp[i] = min(max(v, 0.0), 4.0)  # follows the channel (a voice's viseme weight)
            if trig.kind == "control" and entry is not None:
                self.cue_seq[i] = entry.seq
            self.held[i] = held
            if self.cue[i] is not None:
                self._cue(i, snap, t)

    def _cue(self, i: int, snap, t: float) -> None:
        """The director's cue of an expression with a trigger of its own."""
        v, entry = self._value(snap, self.cue[i], False)
        cued = v > 0.0
        at = min(t, entry.host_ns / 1e9) if entry is not None else t
        if cued and not self.cued[i]:
            if not self.held[i]:
                self.press(i, min(max(v, 0.0), 4.0), at)
            else:
                self.amp[i] = min(max(v, 0.0), 4.0)
        elif cued and entry.seq != self.cue_seq[i]:
            self.amp[i] = min(max(v, 0.0), 4.0)
        elif not cued and self.cued[i] and not self.held[i]:
            self.let_go(i, at)
        self.cued[i] = cued
        if entry is not None:
            self.cue_seq[i] = entry.seq

    def __call__(self, snap, w: np.ndarray, t: float) -> None:
        if not self.exprs:
            return
        self._triggers(snap, t)
        lv = np.array([env.level(t) for env in self.env]) * self.amp
        for g, d in self.default_of.items():
            if d is not None:
                others = [j for j in self.groups[g] if j != d]
                lv[d] = 1.0 - min(1.0, max((lv[j] for j in others), default=0.0))
        self.levels = lv
        for c, mask in self.classes.items():
            factor = 1.0
            for e, level in zip(self.exprs, lv):
                if e.default:  # a group's resting member is the absence of the others: it never mutes live input
                    continue
                flag = e.flags.get(c)
                if flag == "block" and level > 0:
                    factor = 0.0
                elif flag == "blend":
                    factor *= max(0.0, 1.0 - level)
            if factor != 1.0:
                w[mask] *= factor
        for e, level in zip(self.exprs, lv):
            if level <= 0:
                continue
            m, v = e.motions, e.values * level
            if e.mode == "add":
                w[m] += v
            elif e.mode == "max":
                w[m] = np.maximum(w[m], v)
            else:
                a = min(level, 1.0)
                w[m] = (1.0 - a) * w[m] + a * e.values

    def active(self) -> dict[str, float]:
        """The expressions that are up, by level; a group's default member is its rest, never listed."""
        return {e.name: round(float(lv), 4) for e, lv in zip(self.exprs, self.levels) if lv > 0 and not e.default}
