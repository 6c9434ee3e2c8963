"""`mimesys bench gpu`: the blend, latency and studio benchmarks on whatever GL this machine has,
in one command (at most `--budget` seconds, 240 by default), printed as one JSON.

Each benchmark runs as its own ``mimesys bench ... --json`` process (its own context, its own
time limit out of the budget), so one that fails or overruns is reported as such and the
others still run. ``renderer`` is the GL the parts ran on, ``software`` whether that is a CPU
rasteriser (llvmpipe: no GPU was found, or EGL chose Mesa's software device), so a result from a
machine without a usable GPU is never mistaken for one with. Every frame figure in the parts
comes with its floor (`runtime.render.floor`): read them as ratios, whatever the card.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

__all__ = ["PARTS", "run", "register"]

# (name, arguments, share of the budget): quick settings that keep every figure's floor beside it
PARTS = [
    ("blend", ["blend", "--json", "--quick", "--reps", "12"], 0.35),
    ("latency", ["latency", "--json", "--seconds", "10", "--no-ndi"], 0.25),
    ("studio", ["studio", "--json", "--generations", "8", "--ui-seconds", "0"], 0.40),
]


def _renderer() -> tuple[str, bool]:
    from ..gl import is_software, renderer_name
    from ..render import HeadlessContext

    hc = HeadlessContext((64, 64))
    try:
        return renderer_name(hc.ctx), is_software(hc.ctx)
    finally:
        hc.release()


def _part(args: list[str], timeout: float) -> dict:
    t0 = time.monotonic()
    try:
        r = subprocess.run([sys.executable, "-m", "runtime.cli", "bench", *args], capture_output=True, text=True,
                           timeout=max(1.0, timeout))
    except subprocess.TimeoutExpired:
        return {"error": f"did not finish in {timeout:.0f} s", "seconds": round(time.monotonic() - t0, 1)}
    seconds = round(time.monotonic() - t0, 1)
    if r.returncode != 0:
        tail = (r.stderr.strip().splitlines() or ["(no output)"])[-1]
        return {"error": f"exit {r.returncode}: {tail}", "seconds": seconds}
    try:
        return {"result": json.loads(r.stdout), "seconds": seconds}
    except ValueError:
        return {"error": "did not print JSON", "seconds": seconds}


def run(budget: float = 240.0, parts: list[str] | None = None) -> dict:
    t0 = time.monotonic()
    renderer, software = _renderer()
    chosen = [p for p in PARTS if parts is None or p[0] in parts]
    share = sum(s for _, _, s in chosen) or 1.0
    out: dict = {"benchmark": "gpu", "renderer": renderer, "software": software, "budget_s": budget}
    for name, args, part_share in chosen:
        left = budget - (time.monotonic() - t0)
        out[name] = _part(args, min(left, budget * part_share / share + 5)) if left > 5 else {"error": "out of budget"}
    out["seconds"] = round(time.monotonic() - t0, 1)
    return out


def register(bench_sub) -> None:
    p = bench_sub.add_parser("gpu", help="blend, latency and studio benchmarks on this machine's GL, one JSON")
    p.add_argument("--budget", type=float, default=240.0, metavar="S", help="seconds for all of it (default 240)")
    p.add_argument("--only", action="append", choices=[n for n, _, _ in PARTS], help="run only this part (repeatable)")
    p.set_defaults(func=_main)


def _main(args) -> int:
    result = run(args.budget, args.only)
    print(json.dumps(result, indent=2))
    return 0 if all("result" in result[n] for n, _, _ in PARTS if n in result) else 1
