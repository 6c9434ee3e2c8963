"""The material's arithmetic gives the same bits on every machine (evolution.products, evolution.libm).

The cross-CPU test runs `cpu_probe.py` — distances, every operator, the material's batch,
correction, steep and dense paths, a two-sided motion space — in subprocesses under other
OpenBLAS kernels and thread counts and with numpy's SIMD dispatch off, and compares one
digest of everything they computed with this process's.
"""

from __future__ import annotations

import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from evolution import libm
from evolution.products import add_pairs, block_spans, matmul, matmul_into, row_spans

ROOT = Path(__file__).resolve().parents[2]
PROBE = Path(__file__).with_name("cpu_probe.py")


def _factors(rng, m=203, n=37, d=11, zeros=0.4):
    a = rng.standard_normal((m, n)).astype(np.float32)
    a[rng.random((m, n)) < zeros] = 0.0
    b = (rng.standard_normal((n, d)) * 10.0 ** rng.uniform(-3, 3, (n, d))).astype(np.float32)
    return a, b


def test_product_is_the_float64_sum_in_index_order_rounded_once(rng):
    """Catches a kernel that sums in another order or rounds on the way: every element equals the
    float64 sum of its exact products taken k = 0, 1, … and rounded to float32 once."""
    a, b = _factors(rng, m=21, n=9, d=5)
    out = matmul(a, b)
    for i in range(a.shape[0]):
        for j in range(b.shape[1]):
            acc = 0.0
            for k in range(a.shape[1]):
                exact = Fraction(float(a[i, k])) * Fraction(float(b[k, j]))
                assert float(exact) == float(a[i, k]) * float(b[k, j])  # exact in float64
                acc += float(a[i, k]) * float(b[k, j])
            assert out[i, j] == np.float32(acc), (i, j)


def test_product_bits_do_not_depend_on_batch_spans_order_or_numba(rng):
    """Catches a result that depends on which columns are computed together (a batch against one
    motion at a time), on skipping the zero factors, on the output layout, or on numba."""
    a, b = _factors(rng)
    whole = matmul(a, b)
    assert np.array_equal(whole, np.concatenate([matmul(a, b[:, j : j + 1]) for j in range(b.shape[1])], axis=1))
    assert np.array_equal(whole, matmul(a, b, use_numba=False))
    # rows in another order, spans per block of rows, columns scattered into a transposed layout
    perm = rng.permutation(a.shape[0])
    lo, hi = row_spans(a[perm])
    out = np.full(whole.size, np.nan, np.float32)
    m, d = whole.shape
    matmul_into(out, np.arange(d) * m, np.ones(d, np.int64), perm, a[perm].T, b, block_spans(lo, hi))
    assert np.array_equal(out.reshape(d, m).T, whole)
    assert np.abs(whole - a.astype(np.float64) @ b.astype(np.float64)).max() <= 1e-6 * np.abs(b).max() * a.shape[1]


def test_pairs_add_in_their_order_with_numba_or_without(rng):
    """Catches a correction whose sums depend on numba or on the order pairs meet in a row."""
    out = rng.standard_normal((30, 4)).astype(np.float32)
    rows = rng.integers(0, 30, 200)
    cols = rng.integers(0, 9, 200)
    coef = rng.standard_normal(200).astype(np.float32)
    values = rng.standard_normal((9, 4)).astype(np.float32)
    x, y = out.copy(), out.copy()
    add_pairs(x, rows, cols, coef, values)
    add_pairs(y, rows, cols, coef, values, use_numba=False)
    assert np.array_equal(x, y)
    z = out.copy()
    for r, c, w in zip(rows, cols, coef):
        z[r] = (z[r].astype(np.float64) + np.float64(w) * values[c].astype(np.float64)).astype(np.float32)
    assert np.array_equal(x, z)


def test_libm_matches_the_c_library_and_fixed_order_sums(rng):
    """Catches the operators' arithmetic going back to numpy's SIMD loops or BLAS: values equal
    Python's math (the C library) and sums written out in order."""
    import math

    x = rng.uniform(0.01, 3.0, 50)
    assert [float(v) for v in libm.exp(x)] == [math.exp(v) for v in x]
    assert [float(v) for v in libm.cos(x)] == [math.cos(v) for v in x]
    assert [float(v) for v in libm.power(x, 1.5)] == [math.pow(v, 1.5) for v in x]
    assert np.array_equal(libm.power(x, -2.0), 1.0 / (x * x))
    assert np.array_equal(libm.power(x, 4.0), (x * x) * (x * x))
    u, v = rng.standard_normal((7, 3)), rng.standard_normal(3)
    assert np.array_equal(libm.dot3(u, v), u[:, 0] * v[0] + u[:, 1] * v[1] + u[:, 2] * v[2])
    pts = rng.standard_normal((6, 3)) * [1.0, 2.0, 0.05] + 1.0
    axis = libm.smallest_axis(pts)
    ref = np.linalg.svd(pts - pts.mean(axis=0))[2][-1]
    assert abs(abs(float(axis @ ref)) - 1.0) < 1e-12 and abs(np.linalg.norm(axis) - 1.0) < 1e-15


def test_material_batch_equals_one_at_a_time_with_numba_or_without(head_mesh, mouth, mouth_distances, mouth_frame, rng,
                                                                   monkeypatch):
    """Catches motions whose bits depend on the batch they were made in (BLAS blocks a wider
    product differently) or on numba — on the fast, the steep and the dense paths."""
    import evolution.products as products
    from evolution.material import Material, MaterialParams
    from evolution.operators import mutate, random_genome

    genomes = [random_genome(mouth_frame, rng)[0] for _ in range(10)]
    genomes += [mutate(genomes[0], 0.5, mouth_frame, rng)[0] for _ in range(3)]
    for params in (MaterialParams(), MaterialParams(inner=2.5), MaterialParams(inner=40.0)):
        mat = Material(head_mesh, mouth, mouth_distances, params)
        batch = mat.offsets_many(genomes)
        assert all(np.array_equal(x, mat.offsets(g)) for x, g in zip(batch, genomes))
        monkeypatch.setattr(products, "HAVE_NUMBA", False)
        assert all(np.array_equal(x, y) for x, y in zip(batch, mat.offsets_many(genomes)))
        monkeypatch.setattr(products, "HAVE_NUMBA", True)


@pytest.mark.slow
def test_same_digest_under_other_blas_kernels_threads_and_numpy_simd():
    """Catches any step of distances → operators → material that rounds by CPU: the probe's digest
    under OpenBLAS SandyBridge (1 thread), Prescott (2 threads) and Haswell with numpy's SIMD
    dispatch off equals this process's (a float32 BLAS product fails here: 77 of 77 Frog motions
    differed under SandyBridge)."""
    sys.path.insert(0, str(PROBE.parent))
    try:
        import cpu_probe
    finally:
        sys.path.pop(0)
    here = cpu_probe.digest()
    procs = {name: subprocess.Popen([sys.executable, str(PROBE)], env=cpu_probe.variant_env(name), cwd=ROOT,
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for name in cpu_probe.CPU_VARIANTS}
    for name, p in procs.items():
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, f"{name}: {err}"
        assert out.strip().splitlines()[-1] == here, f"{name} computed other bits"
