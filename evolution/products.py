"""Matrix products with the same bits on every machine: float32 factors, exact float64 sums.

BLAS (OpenBLAS, MKL) picks a kernel per CPU (``OPENBLAS_CORETYPE`` Haswell, SandyBridge,
Prescott, ...) and splits the work by thread count and matrix shape, and each kernel adds
the n products of an element in its own order: float32 ``A @ B`` differs by a few ulps
between machines, thread counts, and a batch of columns against one column at a time. A
library built from such products (the Frog's ``motions.glb``) then differs byte for byte
on another CPU. (float64 BLAS rounded to float32 differs far more rarely, but still where a
sum lands next to a float32 rounding boundary: rare is not never.)

`matmul` fixes the arithmetic instead. Both factors are float32, so each product of two
elements is exact in float64 (24 + 24 significant bits of 53); the products of an element
are added in float64 in index order k = 0, 1, …, n−1 and the sum is rounded once to
float32. Nothing in that depends on the CPU, the thread count or the other columns:

- every output element is computed on its own (a column's result does not depend on which
  columns are computed beside it, so a batch of motions gives the bits of one at a time);
- an FMA or a separate multiply and add give the same result (the product is exact), so
  the compiler may contract (``fastmath={"contract"}``) but never reorder the sum;
- zero factors may be skipped (`block_spans`: where a block of rows has nonzero factors):
  adding an exact ±0 to a sum that starts at +0.0 changes nothing;
- the numpy path (no numba) adds the same products in the same order: the same bits.

It is also more accurate than a float32 BLAS product (one rounding instead of n). The
kernel takes the left factor transposed, ``at`` (n, m), and runs over blocks of `BLOCK`
rows: for each k (four at a time, in order) it adds ``at[k, rows]·b[k, j]`` to a float64
accumulator of the block, vectorised over the rows. On the material's shapes (m ≈ 10⁴
support rows, n ≈ 60 line points) that is as fast as single-threaded float32 OpenBLAS for
one motion of translations (3 columns) and about half its speed for a batch of 8 (24–96).
"""

from __future__ import annotations

import numpy as np

__all__ = ["matmul", "matmul_into", "add_pairs", "row_spans", "block_spans", "BLOCK", "HAVE_NUMBA"]

BLOCK = 64  # rows per accumulator block (64 × 32 float64 = 16 KB: in L1 with the factor rows)
CHUNK = 32  # columns per accumulator block

try:  # numba is a core dependency; without it the numpy loops give the same bits, slower
    import numba

    @numba.njit(cache=True, fastmath={"contract"}, boundscheck=False, nogil=True)
    def _matmul_t(at, blo, bhi, b, out, base, stride, dest):  # pragma: no cover - compiled
        # element (i, j) of at.T @ b goes to out[base[j] + dest[i]·stride[j]]: each caller's layout
        m = at.shape[1]
        d = b.shape[1]
        acc = np.zeros((CHUNK, BLOCK), np.float64)
        for blk in range(blo.shape[0]):
            i0 = blk * BLOCK
            w = min(BLOCK, m - i0)
            for j0 in range(0, d, CHUNK):
                dj = min(CHUNK, d - j0)
                for j in range(dj):
                    for i in range(w):
                        acc[j, i] = 0.0
                k = blo[blk]
                end = bhi[blk]
                while k + 4 <= end:
                    t0 = at[k, i0 : i0 + w]
                    t1 = at[k + 1, i0 : i0 + w]
                    t2 = at[k + 2, i0 : i0 + w]
                    t3 = at[k + 3, i0 : i0 + w]
                    for j in range(dj):
                        x0 = np.float64(b[k, j0 + j])
                        x1 = np.float64(b[k + 1, j0 + j])
                        x2 = np.float64(b[k + 2, j0 + j])
                        x3 = np.float64(b[k + 3, j0 + j])
                        row = acc[j]
                        for i in range(w):  # k, k+1, k+2, k+3: the order of the sum
                            row[i] = (((row[i] + np.float64(t0[i]) * x0) + np.float64(t1[i]) * x1)
                                      + np.float64(t2[i]) * x2) + np.float64(t3[i]) * x3
                    k += 4
                while k < end:
                    t0 = at[k, i0 : i0 + w]
                    for j in range(dj):
                        x0 = np.float64(b[k, j0 + j])
                        row = acc[j]
                        for i in range(w):
                            row[i] += np.float64(t0[i]) * x0
                    k += 1
                for i in range(w):
                    r = dest[i0 + i]
                    for j in range(dj):
                        out[base[j0 + j] + r * stride[j0 + j]] = np.float32(acc[j, i])

    @numba.njit(cache=True, fastmath={"contract"}, boundscheck=False, nogil=True)
    def _add_pairs(out, rows, cols, coef, values):  # pragma: no cover - compiled
        d = values.shape[1]
        for p in range(rows.shape[0]):
            r, c, w = rows[p], cols[p], np.float64(coef[p])
            for j in range(d):
                out[r, j] = np.float32(np.float64(out[r, j]) + w * np.float64(values[c, j]))

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - depends on the environment
    HAVE_NUMBA = False


def row_spans(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) int64 (m,): the nonzero columns of each row of a (m, n) lie in [lo, hi)
    (an all-zero row: the empty span lo = n, hi = 0)."""
    nz = np.asarray(a) != 0
    any_ = nz.any(axis=1)
    n = nz.shape[1]
    lo = np.where(any_, nz.argmax(axis=1), n).astype(np.int64)
    hi = np.where(any_, n - nz[:, ::-1].argmax(axis=1), 0).astype(np.int64)
    return lo, hi


def block_spans(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(blo, hi) per block of `BLOCK` consecutive rows: the union of their row spans."""
    m = len(lo)
    starts = np.arange(0, m, BLOCK)
    if not m:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    blo = np.minimum.reduceat(np.asarray(lo, np.int64), starts)
    bhi = np.maximum.reduceat(np.asarray(hi, np.int64), starts)
    return blo, np.maximum(bhi, blo)


def _use_numba(use_numba: bool | None) -> bool:
    return HAVE_NUMBA if use_numba is None else bool(use_numba and HAVE_NUMBA)


def matmul_into(out: np.ndarray, base: np.ndarray, stride: np.ndarray, dest: np.ndarray, at: np.ndarray,
                b: np.ndarray, blocks: tuple[np.ndarray, np.ndarray] | None = None,
                use_numba: bool | None = None) -> None:
    """``at.T @ b`` for at (n, m) and b (n, d), both rounded to float32 first, summed as the
    module docstring says, written into the flat float32 array `out`: element (i, j) at
    ``base[j] + dest[i]·stride[j]`` (so a batch's column blocks land in their own arrays, rows
    in the caller's order).

    blocks : `block_spans` of at's columns (default: every k for every block)
    """
    at = np.ascontiguousarray(at, dtype=np.float32)
    b = np.ascontiguousarray(b, dtype=np.float32)
    if at.ndim != 2 or b.ndim != 2 or at.shape[0] != b.shape[0]:
        raise ValueError(f"matmul: shapes {at.shape[::-1]} and {b.shape} do not chain")
    n, m = at.shape
    base = np.ascontiguousarray(base, dtype=np.int64)
    stride = np.ascontiguousarray(stride, dtype=np.int64)
    dest = np.ascontiguousarray(dest, dtype=np.int64)
    if not _use_numba(use_numba):
        acc = np.zeros((m, b.shape[1]), np.float64)
        a64, b64 = at.astype(np.float64), b.astype(np.float64)
        for k in range(n):  # the kernel's order; the zero terms it skips change nothing
            acc += a64[k][:, None] * b64[k]
        out[base[None, :] + dest[:, None] * stride[None, :]] = acc.astype(np.float32)
        return
    if blocks is None:
        nb = (m + BLOCK - 1) // BLOCK
        blocks = (np.zeros(nb, np.int64), np.full(nb, n, np.int64))
    if m and b.shape[1]:
        _matmul_t(at, blocks[0], blocks[1], b, out, base, stride, dest)


def matmul(a: np.ndarray, b: np.ndarray, use_numba: bool | None = None) -> np.ndarray:
    """(m, d) float32 ``a @ b`` for a (m, n) and b (n, d), with the same bits on every machine."""
    a = np.asarray(a)
    if a.ndim != 2:
        raise ValueError(f"matmul: a must be 2-d, got shape {a.shape}")
    m, d = a.shape[0], np.shape(b)[1]
    out = np.empty((m, d), np.float32)
    matmul_into(out.reshape(-1), np.arange(d), np.full(d, d), np.arange(m), a.T, b, None, use_numba)
    return out


def add_pairs(out: np.ndarray, rows: np.ndarray, cols: np.ndarray, coef: np.ndarray, values: np.ndarray,
              use_numba: bool | None = None) -> None:
    """out[rows[p]] += coef[p]·values[cols[p]] for p = 0, 1, … in that order, in place: out (m, d)
    float32, coef (P,) and values (n, d) rounded to float32; each product exact in float64, each
    sum rounded to float32 once (so a row's pairs give the same bits on every machine)."""
    coef = np.ascontiguousarray(coef, dtype=np.float32)
    values = np.ascontiguousarray(values, dtype=np.float32)
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    cols = np.ascontiguousarray(cols, dtype=np.int64)
    if not rows.size:
        return
    if _use_numba(use_numba):
        _add_pairs(out, rows, cols, coef, values)
        return
    # numpy: in rounds of at most one pair per row, each row's pairs in their order (the kernel's sums)
    order = np.argsort(rows, kind="stable")
    sorted_rows = rows[order]
    rank = np.empty(len(rows), np.int64)
    rank[order] = np.arange(len(rows)) - np.searchsorted(sorted_rows, sorted_rows, side="left")
    prod = coef.astype(np.float64)[:, None] * values.astype(np.float64)[cols]
    for t in range(int(rank.max()) + 1):
        sel = np.flatnonzero(rank == t)
        r = rows[sel]
        out[r] = (out[r].astype(np.float64) + prod[sel]).astype(np.float32)
