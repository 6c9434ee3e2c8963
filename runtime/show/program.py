"""Compile every entry's expression tree into one array program over all entries.

A frame gathers the referenced channels into a float64 buffer (one slot per
channel), then runs a fixed list of *steps*; each step applies one operation to
every node of one depth at once (``buf[out] = op(buf[args])``), so the cost of
a frame grows with the number of distinct (depth, operation) pairs, not with the
number of motions. Identical sub-expressions share one slot (hash-consing) and
constant sub-expressions are folded at compile time.

Channel references resolve to leaves here:

* ``ALIAS.NAME`` reads that channel; if it is absent, an ARKit spelling
  (``face.mouthSmile_L``) falls back to the camelCase name the decoders store,
  and ``ALIAS.VEC.x|y|z|w|0|1...`` falls back to a component of a tuple-valued
  channel ``ALIAS.VEC``. A tuple read whole gives its first component.
* ``BASE.yaw|pitch|roll`` reads the channel of that name where a device sends
  one, or the channel spelt ``BASEYaw`` (``face.head.yaw`` reads Live Link's
  ``face.headYaw``, ``face.leftEye.pitch`` its ``face.leftEyePitch``: values as
  the device sends them, radians for the Live Link Face app), else derives the
  angle (degrees) from ``BASE.qx qy qz qw`` in the device's convention
  (`runtime.show.euler`); Polhemus-style stations without a quaternion fall back
  to ``BASE.az`` / ``BASE.el`` (Flock angle records). An angle of a base that has
  sent none of these reads 0, like any channel that never came (a quaternion of
  four zeros that was sent is still NaN, and counted).
* ``fresh(a, b)`` becomes ``select(all devices of a live, a, b)`` over one
  live-flag slot per device alias.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .euler import ANGLES, euler_polhemus, euler_unity
from .expr import Bin, Call, Chan, Neg, Node, Num, channels_of

__all__ = ["Leaf", "EntryCode", "Program"]

_COMPONENTS = {"x": 0, "y": 1, "z": 2, "w": 3}


@dataclass(frozen=True)
class Leaf:
    """One gathered channel: its name, where to look when it is absent, and its device alias."""

    name: str
    alias: str
    alt: str | None = None          # another spelling (ARKit camelCase)
    parent: str | None = None       # a tuple-valued channel this may be a component of
    comp: int = 0


@dataclass
class EntryCode:
    """What one compiled expression reads: its result slot, leaves, devices, fresh() devices."""

    slot: int
    leaves: set = field(default_factory=set)      # leaf indices
    aliases: set = field(default_factory=set)     # every device it reads
    fresh: set = field(default_factory=set)       # devices whose liveness a fresh() tests


def _select(v, key):
    return np.where(v[0] > 0.5, v[1], v[2])


_OPS: dict[str, Callable] = {
    # op: f(rows, key) on rows = (arity, m) argument values
    "add": lambda v, k: v[0] + v[1],
    "sub": lambda v, k: v[0] - v[1],
    "mul": lambda v, k: v[0] * v[1],
    "div": lambda v, k: v[0] / v[1],
    "neg": lambda v, k: -v[0],
    "abs": lambda v, k: np.abs(v[0]),
    "min": lambda v, k: np.min(v, axis=0),
    "max": lambda v, k: np.max(v, axis=0),
    "clamp": lambda v, k: np.minimum(np.maximum(v[0], v[1]), v[2]),
    "mix": lambda v, k: v[0] + (v[1] - v[0]) * v[2],
    "select": _select,
    "euler_unity": lambda v, k: euler_unity(k[1], v[0], v[1], v[2], v[3]),
    "euler_polhemus": lambda v, k: euler_polhemus(k[1], v[0], v[1], v[2], v[3]),
}


_BINOPS = {"+": "add", "-": "sub", "*": "mul", "/": "div"}


class Program:
    """Leaves, constants and operation steps of every entry of one mapping.

    conventions : alias -> Euler convention resolver, called as f(alias, base) -> "unity"|"polhemus".
    """

    def __init__(self, convention: Callable[[str, str], str]) -> None:
        self.convention = convention
        self.leaves: list[Leaf] = []
        self._leaf_index: dict[str, int] = {}
        self.leaf_slots: list[int] = []
        self.presence: list[tuple[int, int]] = []   # (slot, leaf index): 1.0 where the leaf's own name is present
        self._presence: dict[int, int] = {}
        self.live: list[tuple[int, str]] = []        # (slot, alias): 1.0 while the device is live
        self._live: dict[str, int] = {}
        self.consts: list[tuple[int, float]] = []
        self._const: dict[str, int] = {}
        self._nodes: dict[tuple, int] = {}
        self._level: list[int] = []
        self._is_const: list[bool] = []
        self._const_val: dict[int, float] = {}
        self._groups: dict[tuple, list] = {}
        self.steps: list[tuple] = []
        self.n_slots = 0

    # -- slots ---------------------------------------------------------------
    def _slot(self, level: int, const: float | None = None) -> int:
        s = self.n_slots
        self.n_slots += 1
        self._level.append(level)
        self._is_const.append(const is not None)
        if const is not None:
            self._const_val[s] = const
        return s

    def const(self, value: float) -> int:
        key = repr(float(value))  # repr tells -0.0 from 0.0 and keeps NaN as one key
        s = self._const.get(key)
        if s is None:
            s = self._const[key] = self._slot(0, float(value))
            self.consts.append((s, float(value)))
        return s

    def leaf(self, name: str) -> tuple[int, int]:
        """(slot, leaf index) of channel `name`."""
        i = self._leaf_index.get(name)
        if i is None:
            from devices.decoders.osc import ARKIT_NAMES  # the spellings the decoders accept

            parts = name.split(".")
            last = parts[-1]
            alt = ARKIT_NAMES.get(last)
            alt = ".".join(parts[:-1] + [alt]) if alt and alt != last else None
            if alt is None and len(parts) >= 3 and last in ANGLES:  # head.yaw -> headYaw (Live Link's spelling)
                alt = ".".join(parts[:-2] + [parts[-2] + last.capitalize()])
            parent, comp = None, 0
            if len(parts) >= 3 and (last in _COMPONENTS or last.isdigit()):
                parent, comp = ".".join(parts[:-1]), _COMPONENTS.get(last, int(last) if last.isdigit() else 0)
            i = len(self.leaves)
            self.leaves.append(Leaf(name, parts[0], alt, parent, comp))
            self._leaf_index[name] = i
            self.leaf_slots.append(self._slot(0))
        return self.leaf_slots[i], i

    def _present(self, leaf_index: int) -> int:
        s = self._presence.get(leaf_index)
        if s is None:
            s = self._presence[leaf_index] = self._slot(0)
            self.presence.append((s, leaf_index))
        return s

    def _live_slot(self, alias: str) -> int:
        s = self._live.get(alias)
        if s is None:
            s = self._live[alias] = self._slot(0)
            self.live.append((s, alias))
        return s

    def node(self, key: tuple, args: list[int]) -> int:
        """The slot of op `key` over argument slots `args` (shared if it exists, folded if constant)."""
        full = (key, tuple(args))
        s = self._nodes.get(full)
        if s is not None:
            return s
        if all(self._is_const[a] for a in args):
            rows = np.array([[self._const_val[a]] for a in args])
            with np.errstate(all="ignore"):
                s = self.const(float(_OPS[key[0]](rows, key)[0]))
        else:
            level = 1 + max(self._level[a] for a in args)
            s = self._slot(level)
            self._groups.setdefault((level, key, len(args)), []).append((s, args))
        self._nodes[full] = s
        return s

    # -- compile -------------------------------------------------------------
    def compile(self, tree: Node) -> EntryCode:
        code = EntryCode(slot=-1)
        code.slot = self._compile(tree, code)
        return code

    def _compile(self, n: Node, code: EntryCode) -> int:
        if isinstance(n, Num):
            return self.const(n.value)
        if isinstance(n, Chan):
            return self._channel(n.name, code)
        if isinstance(n, Neg):
            return self.node(("neg",), [self._compile(n.x, code)])
        if isinstance(n, Bin):
            return self.node((_BINOPS[n.op],), [self._compile(n.a, code), self._compile(n.b, code)])
        assert isinstance(n, Call)
        if n.fn == "fresh":
            a = self._compile(n.args[0], code)
            b = self._compile(n.args[1], code)
            devices = sorted({c.name.split(".", 1)[0] for c in channels_of(n.args[0])})
            if not devices:
                return a  # a constant is always "live"
            code.fresh.update(devices)
            lives = [self._live_slot(d) for d in devices]
            cond = lives[0] if len(lives) == 1 else self.node(("min",), lives)
            return self.node(("select",), [cond, a, b])
        args = [self._compile(a, code) for a in n.args]
        if n.fn in ("min", "max") and len(args) == 1:
            return args[0]
        return self.node((n.fn,), args)

    def _channel(self, name: str, code: EntryCode) -> int:
        parts = name.split(".")
        code.aliases.add(parts[0])
        slot, i = self.leaf(name)
        code.leaves.add(i)
        if parts[-1] not in ANGLES or len(parts) < 2:
            return slot
        angle, base = parts[-1], ".".join(parts[:-1])
        if self.convention(parts[0], base) == "unity":
            q = [self.leaf(f"{base}.{c}") for c in ("qx", "qy", "qz", "qw")]
            derived = self.node(("euler_unity", angle), [s for s, _ in q])
            fallback = self.const(0.0)
        else:
            q = [self.leaf(f"{base}.{c}") for c in ("qw", "qx", "qy", "qz")]
            derived = self.node(("euler_polhemus", angle), [s for s, _ in q])
            fallback = self.const(0.0)
            if angle != "roll":  # Flock angle records: az / el are the station's own yaw / pitch
                fallback, alt_i = self.leaf(f"{base}.{'az' if angle == 'yaw' else 'el'}")
                code.leaves.add(alt_i)
        # no quaternion at all: the Flock angle, else 0 (a missing channel reads 0). A quaternion is
        # there once any component is (the others read 0, as missing channels do: a sender of changed
        # channels only may send qy alone); one of four zeros has no orientation (NaN: held)
        there = self.node(("max",), [self._present(j) for _, j in q])
        derived = self.node(("select",), [there, derived, fallback])
        code.leaves.update(j for _, j in q)
        return self.node(("select",), [self._present(i), slot, derived])

    def finish(self) -> None:
        """Order the steps by depth (after the last compile); also the flat node list for the compiled kernel.

        flat : (codes (N,), outs (N,), args (N, W), nargs (N,)) int64, nodes in depth order,
        codes from `runtime.show.kernels.OPCODES`.
        """
        from .kernels import OPCODES

        self.steps = []
        codes, outs, args_flat = [], [], []
        for (level, key, arity), items in sorted(self._groups.items(), key=lambda kv: (kv[0][0], repr(kv[0][1]))):
            out = np.array([s for s, _ in items], dtype=np.intp)
            args = np.array([a for _, a in items], dtype=np.intp).T.copy()  # (arity, m)
            self.steps.append((_OPS[key[0]], key, out, args))
            code = OPCODES[key if key[0].startswith("euler") else key[0]]
            for s, a in items:
                codes.append(code)
                outs.append(s)
                args_flat.append(list(a))
        width = max([len(a) for a in args_flat] + [4])
        table = np.zeros((len(codes), width), dtype=np.int64)
        for n, a in enumerate(args_flat):
            table[n, :len(a)] = a
        self.flat = (np.array(codes, dtype=np.int64), np.array(outs, dtype=np.int64), table,
                     np.array([len(a) for a in args_flat], dtype=np.int64))

    def run(self, buf: np.ndarray) -> None:
        """Evaluate every step in place on `buf` (n_slots,) whose leaf/live/const slots are filled."""
        for fn, key, out, args in self.steps:
            buf[out] = fn(buf[args], key)
