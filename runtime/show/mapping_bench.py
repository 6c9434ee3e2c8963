"""Mapping cost per frame: the compiled evaluator, its numpy path and a per-motion Python loop.

``python -m runtime.show.mapping_bench [--motions 80,500] [--frames N]`` prints JSON:
``{"motions_80": {"vector_us": ..., "numpy_us": ..., "loop_us": ..., ...}, ...}``:
medians of per-frame `evaluate` times (wall clock, and this thread's CPU time) over
the same snapshots, the evaluators run alternately (see `bench`).

The mapping is synthetic but shaped like a real show: ARKit-named motions
auto-driven by a VMC face, glove/face maxima with One Euro filters, head and
hand angles from VMC bone quaternions, MIDI faders mixed in with ``fresh`` and
``mix``, and calibrated differences through gamma and point curves. Every
channel gets a new sample every frame (the worst case: every filter advances).

`LoopState` is the obvious alternative: one closure per expression and a scalar
pipeline per motion, written independently of the array program; its results
match `MappingState` (tests hold the two together).
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from .euler import ANGLES, convention_for
from .expr import Bin, Call, Chan, Neg, Num, channels_of

__all__ = ["synthetic_mapping", "synthetic_snapshots", "LoopState", "bench"]

_GLOVE = ("thumb_near thumb_far thumb_index index_near index_far index_middle middle_near middle_far "
          "middle_ring ring_near ring_far ring_little little_near little_far").split()
_BONES = ("Head Neck Chest Spine Hips LeftHand RightHand LeftLowerArm RightLowerArm LeftUpperArm "
          "RightUpperArm LeftShoulder RightShoulder Jaw").split()


def synthetic_mapping(n: int) -> tuple[str, list[str], list[tuple[float, float]]]:
    """(TOML text, motion names, clamps) of a realistic mapping driving `n` motions."""
    from devices.decoders.osc import ARKIT52

    lines = ['[devices]', 'face = "vmc://127.0.0.1:39539"', 'glove = "serial:///dev/ttyUSB0?protocol=5dt16"',
             'body = "vmc://127.0.0.1:39540"', 'desk = "midi://nanoKONTROL2"', '', '[auto]', 'face = "arkit"', '']
    names: list[str] = []
    n_auto = min(len(ARKIT52), n // 3)
    names += list(ARKIT52[:n_auto])  # auto-driven, no entry
    for i in range(n - n_auto):
        name = f"m{i:03d}"
        names.append(name)
        kind = i % 10
        f, g = ARKIT52[i % 52], _GLOVE[i % len(_GLOVE)]
        bone = _BONES[i % len(_BONES)]
        cc = f"desk.cc.{1 + i % 16}.{i % 120}"
        if kind < 4:
            body = f'input = "max(glove.{g}, face.{f})"\nrange = [0.1, 0.9]\ncurve = "smoothstep"\n' \
                   f'filter = "one_euro:min_cutoff=1.0,beta=0.02"'
        elif kind < 6:
            angle = ANGLES[i % 3]
            body = f'input = "body.{bone}.{angle}"\nrange = [-30, 30]\nfilter = "one_euro:min_cutoff=1.5,beta=0.01"'
        elif kind == 6:
            body = f'input = "fresh(face.{f}, {cc})"\nrange = [0.05, 0.95]\ncurve = "gamma:1.6"\nrelease = 0.5'
        elif kind == 7:
            body = f'input = "mix({cc}, face.{f}, 0.5)"\nfilter = "ema:alpha=0.4"\non_loss = "hold"'
        elif kind == 8:
            body = f'input = "clamp(glove.{g} - face.{f}, 0, 1) * 2"\nrange = [0.9, 0.1]\ndeadzone = 0.05\n' \
                   f'curve = "points:0,0;0.3,0.1;0.7,0.8;1,1"'
        else:
            body = f'input = "face.{f}"\ngain = 1.2\nfilter = "one_euro:min_cutoff=2.0,beta=0.05,d_cutoff=1.0"'
        lines += ["[[motion]]", f'name = "{name}"', body, ""]
    clamps = [(0.0, 1.0 + 0.5 * (i % 2)) for i in range(n)]
    return "\n".join(lines), names, clamps


def synthetic_snapshots(frames: int, seed: int = 0, fps: float = 60.0) -> list:
    """`frames` snapshots of a store where every channel of the synthetic devices gets a new sample per frame."""
    from devices.base import ChannelStore, Sample
    from devices.decoders.osc import ARKIT52

    rng = np.random.default_rng(seed)
    now = [0]
    store = ChannelStore(clock=lambda: now[0])
    for a in ("face", "glove", "body", "desk"):
        store.set_stale_after(a, 0.5)
    out = []
    for k in range(frames):
        t = int(k * 1e9 / fps)
        jitter = lambda: t - int(rng.integers(0, 4_000_000))  # noqa: E731 - arrival before the frame
        store.update("face", [Sample(s, float(rng.random()), jitter()) for s in ARKIT52])
        store.update("glove", [Sample(s, float(rng.random()), jitter()) for s in _GLOVE])
        samples = []
        for b in _BONES:
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
            samples += [Sample(f"{b}.{c}", float(v), jitter()) for c, v in zip(("qx", "qy", "qz", "qw"), q)]
        store.update("body", samples)
        store.update("desk", [Sample(f"cc.0.{c}", float(rng.random()), jitter()) for c in range(16)])
        now[0] = t
        out.append(store.snapshot())
    return out


# -- the per-motion alternative ---------------------------------------------------

def _euler(conv: str, angle: str, q: dict) -> float:
    if conv == "unity":
        x, y, z, w = q["qx"], q["qy"], q["qz"], q["qw"]
    else:
        w, x, y, z = q["qw"], q["qx"], q["qy"], q["qz"]
    n = x * x + y * y + z * z + w * w
    s = 2.0 / n if n else math.inf
    if not math.isfinite(s):  # a zero (or denormal) quaternion has no orientation
        return math.nan
    if conv == "unity":
        if angle == "yaw":
            return math.degrees(math.atan2(s * (x * z + w * y), 1 - s * (x * x + y * y)))
        if angle == "pitch":
            return math.degrees(math.asin(max(-1.0, min(1.0, -s * (y * z - w * x)))))
        return math.degrees(math.atan2(s * (x * y + w * z), 1 - s * (x * x + z * z)))
    if angle == "yaw":
        return math.degrees(math.atan2(s * (x * y + w * z), 1 - s * (y * y + z * z)))
    if angle == "pitch":
        return math.degrees(math.asin(max(-1.0, min(1.0, -s * (x * z - w * y)))))
    return math.degrees(math.atan2(s * (y * z + w * x), 1 - s * (x * x + y * y)))


def _value(v) -> float:
    if isinstance(v, tuple):
        return float(v[0]) if v else math.nan
    return float(v)


def _closure(node, devices: dict):
    """A Python closure f(values, live, seen) of one expression tree; `seen` collects host_ns of reads."""
    from devices.decoders.osc import ARKIT_NAMES

    if isinstance(node, Num):
        v = node.value
        return lambda values, live, seen: v
    if isinstance(node, Chan):
        name = node.name
        parts = name.split(".")
        alt = ARKIT_NAMES.get(parts[-1])
        alt = ".".join(parts[:-1] + [alt]) if alt and alt != parts[-1] else None
        comp = {"x": 0, "y": 1, "z": 2, "w": 3}.get(parts[-1], int(parts[-1]) if parts[-1].isdigit() else None)
        parent = ".".join(parts[:-1]) if len(parts) >= 3 and comp is not None else None

        def read(values, seen, nm=name):
            e = values.get(nm)
            if e is None and nm == name:
                if alt is not None:
                    e = values.get(alt)
                if e is None and parent is not None:
                    p = values.get(parent)
                    if p is not None and isinstance(p.value, tuple):
                        seen.append(p.host_ns)
                        return float(p.value[comp]) if comp < len(p.value) else math.nan
            if e is None:
                return None
            seen.append(e.host_ns)
            return _value(e.value)

        if parts[-1] in ANGLES and len(parts) >= 2:
            base, angle = ".".join(parts[:-1]), parts[-1]
            conv = convention_for(devices.get(parts[0]), base)

            def derived(values, live, seen):
                raw = read(values, seen)
                q = {c: read(values, seen, f"{base}.{c}") for c in ("qx", "qy", "qz", "qw")}
                flock = read(values, seen, f"{base}.{'az' if angle == 'yaw' else 'el'}") \
                    if conv == "polhemus" and angle != "roll" else None
                if raw is not None:
                    return raw
                if all(v is None for v in q.values()):  # no quaternion: the Flock angle, else 0
                    return 0.0 if flock is None else flock
                return _euler(conv, angle, {c: 0.0 if v is None else v for c, v in q.items()})
            return derived

        def chan(values, live, seen):
            v = read(values, seen)
            return 0.0 if v is None else v
        return chan
    if isinstance(node, Neg):
        f = _closure(node.x, devices)
        return lambda values, live, seen: -f(values, live, seen)
    if isinstance(node, Bin):
        a, b = _closure(node.a, devices), _closure(node.b, devices)
        op = node.op

        def binop(values, live, seen):
            x, y = a(values, live, seen), b(values, live, seen)
            if op == "+":
                return x + y
            if op == "-":
                return x - y
            if op == "*":
                return x * y
            if y == 0:
                return math.nan if x == 0 or x != x else math.copysign(math.inf, x) * math.copysign(1, y)
            return x / y
        return binop
    fs = [_closure(a, devices) for a in node.args]
    fn = node.fn
    if fn == "fresh":
        aliases = sorted({c.name.split(".", 1)[0] for c in channels_of(node.args[0])})

        def fresh(values, live, seen):
            a, b = fs[0](values, live, seen), fs[1](values, live, seen)
            return a if all(live[x] for x in aliases) else b
        return fresh

    def call(values, live, seen):
        xs = [f(values, live, seen) for f in fs]
        if any(x != x for x in xs) and fn != "mix":
            return math.nan
        if fn == "min":
            return min(xs)
        if fn == "max":
            return max(xs)
        if fn == "abs":
            return abs(xs[0])
        if fn == "clamp":
            return min(max(xs[0], xs[1]), xs[2])
        return xs[0] + (xs[1] - xs[0]) * xs[2]  # mix
    return call


class LoopState:
    """Per-motion Python evaluation of a Mapping: same results as MappingState, one motion at a time."""

    def __init__(self, mapping) -> None:
        self.m = mapping
        self.fns = [_closure(e.tree, mapping.devices) for e in mapping.entries]
        self.devs = [sorted({c.name.split(".", 1)[0] for c in channels_of(e.tree)}) for e in mapping.entries]
        self.conds = [self._conds(e.tree) for e in mapping.entries]
        self.aliases = sorted({a for d in self.devs for a in d})
        self.reset()

    @staticmethod
    def _conds(tree) -> list[str]:
        out: set[str] = set()
        stack = [tree]
        while stack:
            n = stack.pop()
            if isinstance(n, Call):
                if n.fn == "fresh":
                    out |= {c.name.split(".", 1)[0] for c in channels_of(n.args[0])}
                stack += n.args
            elif isinstance(n, Neg):
                stack.append(n.x)
            elif isinstance(n, Bin):
                stack += [n.a, n.b]
        return sorted(out)

    def reset(self) -> None:
        self.st = [dict(x=math.nan, dx=0.0, t=None, out=_rest(e), ff=_rest(e), t0=-math.inf, lost=None, live=None)
                   for e in self.m.entries]

    def evaluate(self, snap) -> np.ndarray:
        out = np.zeros(len(self.m.motion_names))
        live = {a: not snap.stale(a) for a in self.aliases}
        now = snap.taken_ns
        values = snap.values
        for e, f, devs, conds, s in zip(self.m.entries, self.fns, self.devs, self.conds, self.st):
            seen: list[int] = []
            x = f(values, live, seen)
            lost = bool(devs) and not any(live[a] for a in devs)
            cl = tuple(live[a] for a in conds)
            first = s["lost"] is None
            switched = not first and not lost and cl != s["live"]
            if not first and (lost != s["lost"] or switched):
                s["ff"], s["t0"] = s["out"], now
            s["lost"], s["live"] = lost, cl
            lo, hi = e.range
            u = min(max((x - lo) / (hi - lo), 0.0), 1.0) if math.isfinite(x) else math.nan
            t_new = max(seen) if seen else None
            upd = switched or (t_new is not None and (s["t"] is None or t_new > s["t"])) or \
                (not devs and not seen and s["t"] is None and s["x"] != s["x"])
            if upd and math.isfinite(u):
                self._filter(e.filter, s, u, t_new, switched)
            y = s["x"]
            if e.deadzone > 0:
                y = max(y - e.deadzone, 0.0) / (1.0 - e.deadzone)
            w = e.gain * _curve(e.curve, y)
            rest = _rest(e)
            if not math.isfinite(w):
                w = rest
            if lost:
                target = s["ff"] if e.on_loss == "hold" else rest
            else:
                target = w
            tau = 1.0 if e.release <= 0 else min(max((now - s["t0"]) / (e.release * 1e9), 0.0), 1.0)
            v = target if tau >= 1.0 else s["ff"] + (target - s["ff"]) * (tau * tau * (3 - 2 * tau))
            v = min(max(v, e.clamp[0]), e.clamp[1])
            s["out"] = v
            out[e.motion] = v
        return out

    @staticmethod
    def _filter(flt, s: dict, u: float, t_new, restart: bool) -> None:
        if restart or s["x"] != s["x"] or s["t"] is None:
            s["x"], s["dx"] = u, 0.0
        elif flt.kind == "ema":
            s["x"] = flt.alpha * u + (1 - flt.alpha) * s["x"]
        elif flt.kind == "one_euro":
            te = (t_new - s["t"]) / 1e9
            alpha = lambda fc: 1.0 / (1.0 + 1.0 / (2 * math.pi * fc) / te)  # noqa: E731
            dx = (u - s["x"]) / te
            s["dx"] = alpha(flt.d_cutoff) * dx + (1 - alpha(flt.d_cutoff)) * s["dx"]
            a = alpha(flt.min_cutoff + flt.beta * abs(s["dx"]))
            s["x"] = a * u + (1 - a) * s["x"]
        else:
            s["x"] = u
        if t_new is not None:
            s["t"] = t_new if s["t"] is None else max(t_new, s["t"])


def _rest(e) -> float:
    return min(max(0.0, e.clamp[0]), e.clamp[1])


def _curve(c, u: float) -> float:
    if c.kind == "smoothstep":
        return u * u * (3 - 2 * u)
    if c.kind == "gamma":
        return u ** c.gamma
    if c.kind == "points":
        pts = c.points
        if u != u:
            return u
        if u <= pts[0][0]:
            return pts[0][1]
        for (x0, y0), (x1, y1) in zip(pts, pts[1:]):
            if u <= x1:
                return y0 + (u - x0) / (x1 - x0) * (y1 - y0)
        return pts[-1][1]
    return u


# -- the benchmark ----------------------------------------------------------------

def bench(n_motions: int, frames: int = 240, seed: int = 0, loop: bool = True) -> dict:
    """Median µs per evaluate on the synthetic show of n motions, the evaluators run alternately frame by frame.

    vector_us : `MappingState` as a show gets it (compiled kernels where numba imports);
    numpy_us : its numpy path; loop_us : the per-motion Python loop (`loop=False` skips
    both alternatives). ``*_cpu_us`` are this thread's CPU time (other processes' load left out).
    """
    from .mapping import parse_mapping

    text, names, clamps = synthetic_mapping(n_motions)
    m = parse_mapping(text, names, source=f"<synthetic {n_motions}>", clamps=clamps)
    snaps = synthetic_snapshots(frames, seed)
    runs = {"vector": m.state()}
    if loop:
        runs.update(numpy=m.state(use_numba=False), loop=LoopState(m))
    wall, cpu = time.perf_counter_ns, time.thread_time_ns
    times: dict[str, list] = {k: [] for k in runs}
    cpus: dict[str, list] = {k: [] for k in runs}
    for k, snap in enumerate(snaps):
        for name, st in runs.items():
            t0, c0 = wall(), cpu()
            st.evaluate(snap)
            t1, c1 = wall(), cpu()
            if k >= 10:  # warm-up frames start filters and fill caches
                times[name].append(t1 - t0)
                cpus[name].append(c1 - c0)
    med = lambda xs: float(np.median(xs)) / 1e3  # noqa: E731 - ns -> µs
    out = {"motions": n_motions, "entries": len(m.entries), "channels": len(m.channels),
           "compiled": bool(runs["vector"]._numba)}
    for name in runs:
        out[f"{name}_us"] = med(times[name])
        out[f"{name}_cpu_us"] = med(cpus[name])
    if loop:
        out["loop_over_vector"] = out["loop_us"] / out["vector_us"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--motions", default="80,500")
    ap.add_argument("--frames", type=int, default=240)
    a = ap.parse_args(argv)
    res = {f"motions_{n}": bench(int(n), a.frames) for n in a.motions.split(",")}
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
