"""The material and Frog-build tests again, as on another CPU: other BLAS kernels, threads, numpy SIMD.

    python tests/cpu_variants.py                      # the CI variants (below), ~2 min each
    python tests/cpu_variants.py --variant prescott-1 --variant haswell-2
    python tests/cpu_variants.py --list
    python tests/cpu_variants.py -- -x -k material   # arguments after -- go to pytest

First the bundled Frog is built (or found in MIMESYS_CACHE, default ``.cache/mimesys``) in this
environment; then each variant runs pytest on TESTS with OpenBLAS on another kernel
(``OPENBLAS_CORETYPE``) and thread count, and optionally numpy's run-time SIMD dispatch off
(``NPY_DISABLE_CPU_FEATURES`` = every target numpy dispatches to). The tests recompute motions,
genomes and the body and compare them bit for bit with the cached build, so a result that
depends on the CPU fails here rather than on a user's machine. Exit status: 0 when every
variant passed, else 1 (each failing variant named).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TESTS = ["tests/evolution", "tests/frog/test_frog_evolved.py", "tests/unit/test_frog.py"]
NO_SIMD = None  # stands for: every SIMD target numpy dispatches to
VARIANTS = {
    "sandybridge-1": {"OPENBLAS_CORETYPE": "SandyBridge", "OPENBLAS_NUM_THREADS": "1"},
    "sandybridge-2-no-simd": {"OPENBLAS_CORETYPE": "SandyBridge", "OPENBLAS_NUM_THREADS": "2",
                              "NPY_DISABLE_CPU_FEATURES": NO_SIMD},
    "prescott-1": {"OPENBLAS_CORETYPE": "Prescott", "OPENBLAS_NUM_THREADS": "1"},
    "prescott-2": {"OPENBLAS_CORETYPE": "Prescott", "OPENBLAS_NUM_THREADS": "2"},
    "haswell-1": {"OPENBLAS_CORETYPE": "Haswell", "OPENBLAS_NUM_THREADS": "1"},
    "haswell-2": {"OPENBLAS_CORETYPE": "Haswell", "OPENBLAS_NUM_THREADS": "2"},
}
CI = ("sandybridge-2-no-simd",)
"""What `./dev test` runs: the one variant that differs from the default in every respect at once
(kernel, thread count, numpy's SIMD). The suite itself already builds the Frog under SandyBridge
(tests/frog/test_frog_cpu.py) and probes the products under other kernels (test_evo_products.py);
a second variant cost CI 2 more minutes of its 30."""


def _dispatch_targets() -> str:
    code = ("try:\n from numpy._core._multiarray_umath import __cpu_dispatch__ as d\n"
            "except ImportError:\n from numpy.core._multiarray_umath import __cpu_dispatch__ as d\nprint(' '.join(d))")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()


def _env(settings: dict) -> dict:
    env = dict(os.environ)
    env.setdefault("MIMESYS_CACHE", str(ROOT / ".cache" / "mimesys"))
    for key, value in settings.items():
        env[key] = _dispatch_targets() if value is NO_SIMD else value
    return env


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = argv[argv.index("--") + 1 :] if "--" in argv else []
    argv = argv[: argv.index("--")] if "--" in argv else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--variant", action="append", choices=sorted(VARIANTS), help=f"default: {', '.join(CI)}")
    p.add_argument("--list", action="store_true", help="print the variants and exit")
    args = p.parse_args(argv)
    if args.list:
        for name, settings in VARIANTS.items():
            print(f"{name:24s} {' '.join(f'{k}={v or repr(_dispatch_targets())}' for k, v in settings.items())}")
        return 0
    base = _env({})
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", "from runtime.rig import bundled_rig; print(bundled_rig('frog'))"],
                       cwd=ROOT, env=base)
    if r.returncode:
        print("cpu_variants: building the bundled Frog failed", file=sys.stderr)
        return 1
    failed = []
    for name in args.variant or CI:
        env = _env(VARIANTS[name])
        shown = " ".join(f"{k}={env[k]!r}" for k in VARIANTS[name])
        print(f"\n=== cpu variant {name}: {shown}", flush=True)
        t = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", *TESTS, *extra], cwd=ROOT, env=env)
        verdict = "passed" if r.returncode == 0 else "FAILED"
        print(f"=== cpu variant {name}: {verdict} in {time.perf_counter() - t:.0f} s", flush=True)
        if r.returncode:
            failed.append(name)
    print(f"\ncpu variants: {len(args.variant or CI) - len(failed)} passed, {len(failed)} failed"
          f"{' (' + ', '.join(failed) + ')' if failed else ''} in {time.perf_counter() - t0:.0f} s")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
