"""Arithmetic of genomes with the same bits on every CPU: no BLAS, no SIMD-dispatched functions.

A genome's numbers are stored verbatim (the library's JSON, a session's rows), and a recorded
session is replayed by recomputing them, so every float64 step from the seeds to a genome
must round the same way on every machine. Two numpy shortcuts do not:

- ``np.dot``, ``@`` and ``np.linalg.norm`` of a 1-d vector call BLAS (``ddot``, ``dgemv``),
  whose kernel and so summation order depend on the CPU (``OPENBLAS_CORETYPE``); and
  ``np.linalg.svd`` (LAPACK) on top of it.
- numpy's ``exp``, ``log``, ``power``, ``sin``, ``cos`` of float64 have SIMD loops picked at
  run time by the CPU (numpy 2's AVX-512 ``X86_V4`` targets), which round differently from
  the C library in the last bit.

So the operators use these instead: sums of three products written out in a fixed order
(IEEE multiplications and additions are exact-rounded everywhere), and the C library's
functions through `math` (what numpy itself calls on CPUs without those loops, so results
on such CPUs do not change). What is left is the C library itself (glibc picks FMA or
plain variants of exp, log, pow, sin, cos by CPU: a last-bit difference in about 0.07 % of
values between those variants); see docs/evolution.md, "Same numbers on every machine".
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["dot3", "norm3", "exp", "log", "power", "cos", "sin", "smallest_axis", "principal_axes", "fit_sphere"]


def dot3(a, b) -> np.ndarray | float:
    """Σ_c a[..., c]·b[..., c] over the last axis of length 3, added in the order 0, 1, 2."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    out = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]
    return float(out) if out.ndim == 0 else out


def norm3(a) -> np.ndarray | float:
    """Euclidean length over the last axis of length 3 (`dot3` then a correctly rounded sqrt)."""
    d = dot3(a, a)
    return math.sqrt(d) if isinstance(d, float) else np.sqrt(d)


def _each(fn, x) -> np.ndarray | float:
    if np.ndim(x) == 0:
        return fn(float(x))
    arr = np.asarray(x, np.float64)
    return np.array([fn(v) for v in arr.ravel().tolist()], np.float64).reshape(arr.shape)


def exp(x):
    return _each(math.exp, x)


def log(x):
    return _each(math.log, x)


def cos(x):
    return _each(math.cos, x)


def sin(x):
    return _each(math.sin, x)


def power(x, y: float):
    """x**y for a scalar exponent y. An integer y (|y| ≤ 64) by repeated squaring — exact-rounded
    multiplications (and one division for y < 0), fast on big arrays and CPU-independent by
    construction; any other y by the C library's pow, value by value (slower: ~0.15 µs each)."""
    y = float(y)
    arr = np.asarray(x, np.float64)
    if y.is_integer() and abs(y) <= 64:
        e = int(abs(y))
        out = np.ones_like(arr)
        sq = arr
        while e:
            if e & 1:
                out = out * sq
            e >>= 1
            if e:
                sq = sq * sq
        if y < 0:
            with np.errstate(divide="ignore"):
                out = 1.0 / out
    else:
        flat = arr.ravel().tolist()
        out = np.fromiter(map(math.pow, flat, [y] * len(flat)), np.float64, len(flat)).reshape(arr.shape)
    return float(out) if out.ndim == 0 else out


def smallest_axis(points: np.ndarray) -> np.ndarray:
    """(3,) unit normal of the plane that fits `points` (k, 3) best (least squares through their mean):
    the eigenvector of the 3×3 scatter matrix with the smallest eigenvalue, by cyclic Jacobi rotations
    in plain float64 arithmetic (what ``np.linalg.svd(centred)[2][-1]`` gives, without LAPACK). The sign
    is fixed: its largest component is positive."""
    a, v = _scatter_eigen(points)
    i = min(range(3), key=lambda j: (a[j][j], j))
    return _signed([v[0][i], v[1][i], v[2][i]])


def _signed(axis) -> np.ndarray:
    axis = np.array(axis, np.float64)
    big = int(np.argmax(np.abs(axis)))
    return -axis if axis[big] < 0.0 else axis


def _scatter_eigen(points: np.ndarray) -> tuple[list, list]:
    """The 3×3 scatter matrix of `points` about their mean diagonalised by cyclic Jacobi rotations
    in plain float64 arithmetic: (A, V) with the eigenvalues on A's diagonal, eigenvectors V's columns."""
    p = np.asarray(points, np.float64)
    c = p - p.mean(axis=0)
    a = [[math.fsum((c[:, i] * c[:, j]).tolist()) for j in range(3)] for i in range(3)]  # exactly rounded sums
    v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    for _ in range(50):
        off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2]
        if off <= 1e-30 * (a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2]) or off == 0.0:
            break
        for p_, q_ in ((0, 1), (0, 2), (1, 2)):
            if a[p_][q_] == 0.0:
                continue
            theta = (a[q_][q_] - a[p_][p_]) / (2.0 * a[p_][q_])
            t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
            cs = 1.0 / math.sqrt(t * t + 1.0)
            sn = t * cs
            for k in range(3):  # A ← Jᵀ A J, V ← V J
                akp, akq = a[k][p_], a[k][q_]
                a[k][p_], a[k][q_] = cs * akp - sn * akq, sn * akp + cs * akq
            for k in range(3):
                apk, aqk = a[p_][k], a[q_][k]
                a[p_][k], a[q_][k] = cs * apk - sn * aqk, sn * apk + cs * aqk
            for k in range(3):
                vkp, vkq = v[k][p_], v[k][q_]
                v[k][p_], v[k][q_] = cs * vkp - sn * vkq, sn * vkp + cs * vkq
    return a, v


def principal_axes(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sd (3,), axes (3, 3)) of `points` (k, 3): the standard deviations along their principal axes,
    smallest first, and the axes as rows (each with its largest component positive); no LAPACK."""
    a, v = _scatter_eigen(points)
    order = sorted(range(3), key=lambda j: (a[j][j], j))
    n = len(np.asarray(points))
    sd = np.array([math.sqrt(max(a[j][j], 0.0) / max(n, 1)) for j in order])
    return sd, np.stack([_signed([v[0][j], v[1][j], v[2][j]]) for j in order])


def fit_sphere(points: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(centre (3,), radius, RMS distance of the points from the sphere) of the least-squares sphere
    through `points` (k, 3) (|q|² = 2 c·q + d about their mean, normal equations in exactly rounded
    sums, solved by Gaussian elimination in plain float64: the same bits on every CPU)."""
    p = np.asarray(points, np.float64)
    mean = p.mean(axis=0)
    q = p - mean
    rows = [2.0 * q[:, 0], 2.0 * q[:, 1], 2.0 * q[:, 2], np.ones(len(q))]
    rhs = q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2]
    m = [[math.fsum((rows[i] * rows[j]).tolist()) for j in range(4)] + [math.fsum((rows[i] * rhs).tolist())]
         for i in range(4)]
    for col in range(4):
        piv = max(range(col, 4), key=lambda r: (abs(m[r][col]), -r))
        m[col], m[piv] = m[piv], m[col]
        if m[col][col] == 0.0:
            return mean, 0.0, math.inf
        for r in range(col + 1, 4):
            f = m[r][col] / m[col][col]
            m[r] = [m[r][k] - f * m[col][k] for k in range(5)]
    x = [0.0] * 4
    for r in range(3, -1, -1):
        x[r] = (m[r][4] - math.fsum([m[r][k] * x[k] for k in range(r + 1, 4)])) / m[r][r]
    c = np.array(x[:3])
    radius = math.sqrt(max(x[3] + dot3(c, c), 0.0))
    d = norm3(q - c) - radius
    return mean + c, radius, math.sqrt(math.fsum((d * d).tolist()) / max(len(d), 1))
