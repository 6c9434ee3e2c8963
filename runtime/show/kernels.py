"""Compiled (numba) forms of the mapping's per-frame work: the expression program and the entry pipeline.

The numpy path of `MappingState` makes ~150 small numpy calls per frame; each
costs a microsecond or two of interpreter overhead, more when the show's
blending and rendering have just pushed the interpreter out of the caches. These
two kernels do the same arithmetic in two calls:

* `run_program` — every node of the compiled expression program in depth order
  (`Program.flat`), the same operations and NaN rules as its numpy steps;
* `run_tail` — per entry: its newest sample time, whether its devices are lost
  or a fresh() switched, then range, filter, deadzone, curve, gain, loss easing
  and clamp; the same formulas in the same order as `MappingState`'s numpy path,
  so both give the same weights (tests hold them together, and both to a
  per-motion Python loop).

Measured side by side (`python -m runtime.show.mapping_bench`): for 500 motions
the compiled path takes about half the numpy path's time with cold caches, and
a fraction of it when warm.

Compiled with ``cache=True`` (once per machine, a few seconds) and
``error_model="numpy"`` (x/0 is inf or NaN, never an exception). `HAVE_NUMBA`
is False where numba cannot be imported; `MappingState` then stays on numpy.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["HAVE_NUMBA", "OPCODES", "run_program", "run_tail", "warm_up"]

OPCODES = {"add": 0, "sub": 1, "mul": 2, "div": 3, "neg": 4, "abs": 5, "min": 6, "max": 7, "clamp": 8, "mix": 9,
           "select": 10, ("euler_unity", "yaw"): 11, ("euler_unity", "pitch"): 12, ("euler_unity", "roll"): 13,
           ("euler_polhemus", "yaw"): 14, ("euler_polhemus", "pitch"): 15, ("euler_polhemus", "roll"): 16}
CURVES = {"linear": 0, "smoothstep": 1, "gamma": 2, "points": 3}
FILTERS = {"none": 0, "ema": 1, "one_euro": 2}
NO_TIME = np.iinfo(np.int64).min

try:  # numba is a core dependency; without it the numpy path does the same work
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - depends on the environment
    HAVE_NUMBA = False


def _asin_deg(v: float) -> float:
    if v != v:
        return v
    return math.asin(min(max(v, -1.0), 1.0)) * (180.0 / math.pi)


def _program(buf, codes, outs, args, nargs):  # pragma: no cover - compiled
    deg = 180.0 / math.pi
    for n in range(codes.shape[0]):
        c = codes[n]
        a = buf[args[n, 0]]
        if c == 4:
            r = -a
        elif c == 5:
            r = abs(a)
        elif c == 6 or c == 7:
            r = a
            for k in range(1, nargs[n]):
                b = buf[args[n, k]]
                if r != r or b != b:
                    r = math.nan
                elif (c == 6 and b < r) or (c == 7 and b > r):
                    r = b
        else:
            b = buf[args[n, 1]]
            if c == 0:
                r = a + b
            elif c == 1:
                r = a - b
            elif c == 2:
                r = a * b
            elif c == 3:
                r = a / b
            elif c == 8:
                hi = buf[args[n, 2]]
                r = math.nan if (a != a or b != b or hi != hi) else min(max(a, b), hi)
            elif c == 9:
                r = a + (b - a) * buf[args[n, 2]]
            elif c == 10:
                r = b if a > 0.5 else buf[args[n, 2]]
            else:
                q2 = buf[args[n, 2]]
                q3 = buf[args[n, 3]]
                if c <= 13:
                    x, y, z, w = a, b, q2, q3
                else:
                    w, x, y, z = a, b, q2, q3
                s = 2.0 / (x * x + y * y + z * z + w * w)
                if c == 11:
                    r = math.atan2(s * (x * z + w * y), 1.0 - s * (x * x + y * y)) * deg
                elif c == 12:
                    r = _asin_deg_c(-s * (y * z - w * x))
                elif c == 13:
                    r = math.atan2(s * (x * y + w * z), 1.0 - s * (x * x + z * z)) * deg
                elif c == 14:
                    r = math.atan2(s * (x * y + w * z), 1.0 - s * (y * y + z * z)) * deg
                elif c == 15:
                    r = _asin_deg_c(-s * (x * z - w * y))
                else:
                    r = math.atan2(s * (y * z + w * x), 1.0 - s * (x * x + y * y)) * deg
        buf[outs[n]] = r


def _tail(x, t_ext, leaf_table, bad_ext, inc, cond, live, live_prev, now, first, has_leaves, prm, kinds, px, py,
          value, dx, t_last, started, fade_from, fade_t0, out, lost_prev, res):  # pragma: no cover - compiled
    """One frame of every entry after its expression: x (E,) raw inputs; t_ext (C+1,) leaf sample
    times and bad_ext (C+1,) non-finite leaf flags, both with a padding slot that leaf_table (E, L)
    points to; inc / cond (E, D): the entry reads / fresh()-tests device d; live, live_prev (D,).
    prm (E, 14): range_lo, range_inv, dead, gain, clamp_lo, clamp_hi, rest, release_ns, gamma, alpha,
    min_cutoff, beta, d_cutoff, hold; kinds (E, 3): curve, filter, last points segment. State
    arrays are updated in place; res (E,) gets the weights. Returns the count of non-finite
    results from finite inputs."""
    bad = 0
    two_pi = 2.0 * math.pi
    n_dev = live.shape[0]
    for i in range(x.shape[0]):
        # the entry's newest sample, its non-finite inputs, its devices
        ts = NO_TIME_C
        leaf_bad = False
        for k in range(leaf_table.shape[1]):
            j = leaf_table[i, k]
            if t_ext[j] > ts:
                ts = t_ext[j]
            leaf_bad = leaf_bad or bad_ext[j]
        any_dev = False
        any_live = False
        flipped = False
        for d in range(n_dev):
            if inc[i, d]:
                any_dev = True
                any_live = any_live or live[d]
            if cond[i, d] and live[d] != live_prev[d]:
                flipped = True
        lost = any_dev and not any_live
        if first:
            lost_prev[i] = lost
        sw = flipped and not lost and not first
        xi = x[i]
        tl = t_last[i]
        if ts > tl or sw or (not has_leaves[i] and not started[i]):
            if not math.isfinite(xi):
                if not leaf_bad:
                    bad += 1
            else:
                u = min(max((xi - prm[i, 0]) * prm[i, 1], 0.0), 1.0)
                t = ts if ts > tl else tl
                fk = kinds[i, 1]
                if sw or not started[i] or tl == NO_TIME_C:
                    value[i] = u
                    dx[i] = 0.0
                elif fk == 1:
                    a = prm[i, 9]
                    value[i] = a * u + (1.0 - a) * value[i]
                elif fk == 2:
                    te = (t - tl) / 1e9
                    prev = value[i]
                    ad = 1.0 / (1.0 + (1.0 / (two_pi * prm[i, 12])) / te)
                    edx = ad * ((u - prev) / te) + (1.0 - ad) * dx[i]
                    a = 1.0 / (1.0 + (1.0 / (two_pi * (prm[i, 10] + prm[i, 11] * abs(edx)))) / te)
                    value[i] = a * u + (1.0 - a) * prev
                    dx[i] = edx
                else:
                    value[i] = u
                t_last[i] = t
                started[i] = True
        y = value[i]
        d = prm[i, 2]
        if d > 0.0:
            y = max(y - d, 0.0) / (1.0 - d) if y == y else y
        ck = kinds[i, 0]
        if ck == 1:
            y = y * y * (3.0 - 2.0 * y)
        elif ck == 2:
            y = y ** prm[i, 8]
        elif ck == 3 and y == y:
            j = -1
            for k in range(px.shape[1]):
                if px[i, k] <= y:
                    j += 1
            j = min(max(j, 0), kinds[i, 2])
            x0 = px[i, j]
            x1 = px[i, j + 1]
            f = min(max((y - x0) / (x1 - x0), 0.0), 1.0)
            y = py[i, j] + f * (py[i, j + 1] - py[i, j])
        w = prm[i, 3] * y
        rest = prm[i, 6]
        if not math.isfinite(w):
            w = rest
        if not first and (lost != lost_prev[i] or sw):
            fade_from[i] = out[i]
            fade_t0[i] = now
        if lost:
            target = fade_from[i] if prm[i, 13] > 0.5 else rest
        else:
            target = w
        rel = prm[i, 7]
        r = target
        if rel > 0.0:
            tau = min(max((now - fade_t0[i]) / rel, 0.0), 1.0)
            if tau < 1.0:
                r = fade_from[i] + (target - fade_from[i]) * (tau * tau * (3.0 - 2.0 * tau))
        r = min(max(r, prm[i, 4]), prm[i, 5])
        if not math.isfinite(r):
            r = rest
        out[i] = r
        lost_prev[i] = lost
        res[i] = r
    return bad


if HAVE_NUMBA:
    NO_TIME_C = NO_TIME
    _jit = numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
    _asin_deg_c = _jit(_asin_deg)
    run_program = _jit(_program)
    run_tail = _jit(_tail)
else:  # pragma: no cover
    run_program = run_tail = None


def warm_up() -> bool:
    """Compile (or load from the disk cache) both kernels on tiny inputs; False without numba."""
    if not HAVE_NUMBA:
        return False
    buf = np.zeros(3)
    run_program(buf, np.zeros(1, np.int64), np.full(1, 2, np.int64), np.zeros((1, 2), np.int64),
                np.full(1, 2, np.int64))
    f1, i1, b1 = np.zeros(1), np.zeros(1, np.int64), np.zeros(1, np.bool_)
    b2 = np.zeros((1, 1), np.bool_)
    run_tail(f1, i1, np.zeros((1, 1), np.int64), b1, b2, b2, b1, b1.copy(), 0, True, b1, np.zeros((1, 14)),
             np.zeros((1, 3), np.int64), np.zeros((1, 2)), np.zeros((1, 2)), f1.copy(), f1.copy(), i1.copy(),
             b1.copy(), f1.copy(), f1.copy(), f1.copy(), b1.copy(), f1.copy())
    return True
