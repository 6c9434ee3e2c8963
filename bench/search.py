"""Search quality on realistic targets: the genome's floor and what the users reach.

    python bench/search.py [--seeds 2] [--budget 60] [--cases head] [--case smile] [--json]

For each target case (``evolution.targets``: sculpted smiles, brow raises, lid closes,
mouth opens on the synthetic head and the Frog, and the real blend shapes) and two
search spaces — the paper's (its first line, the rig's fixed material) and ours (its
several lines, material genes, two-sided elasticity) — it prints the least-squares
floor (``evolution.floor``) and the error_rel the perceptual user (with its surrogate)
and the oracle reach after 20 / 36 / 60 individuals (mean over seeds), and the
individuals each needs to come within 1.2× the floor. One JSON object per line.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from evolution.floor import floor
from evolution.perceive import Perceiver
from evolution.search import run_search
from evolution.space import space_from_rig
from evolution.targets import frog_cases, head_cases, real_cases
from runtime.rig import load_rig


def measure(case, lines, genes, seeds, budget) -> dict:
    rig = load_rig(case.rig)
    space = space_from_rig(rig, list(lines), genes=genes)
    t = time.perf_counter()
    fl = floor(space, case.displacement)
    floor_s = time.perf_counter() - t
    row = {"case": case.name, "kind": case.kind, "lines": list(lines), "genes": bool(genes), "k": space.k,
           "floor_lsq": round(fl.error, 4), "floor_s": round(floor_s, 1)}
    reached = []
    with Perceiver(space) as screen:
        for user in ("perceptual", "oracle"):
            runs = [run_search(space, case.displacement, user, budget, s, perceiver=screen) for s in range(seeds)]
            reached += [r.result.genome for r in runs if r.result.best is not None]
            row[user] = {str(n): round(float(np.mean([r.at(n) for r in runs])), 4) for n in (20, 36, 60)}
            row[user + "_runs"] = runs
    # the floor is never above what a user reached (least squares is local)
    fl2 = floor(space, case.displacement, genomes=reached) if reached else fl
    row["floor"] = round(fl2.error, 4)
    for user in ("perceptual", "oracle"):
        runs = row.pop(user + "_runs")
        hits = [r.errors.reached_at(1.2 * fl2.error) for r in runs]
        ok = [h for h in hits if h is not None]
        row[user]["within_1.2_floor"] = f"{len(ok)}/{len(hits)}"
        row[user]["individuals_to_1.2_floor"] = float(np.median(ok)) if ok else None
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--budget", type=int, default=60)
    p.add_argument("--cases", default="head", help="head, frog, real or all (comma-separated)")
    p.add_argument("--case", help="only cases whose name contains this")
    args = p.parse_args(argv)
    kinds = {"head", "frog", "real"} if args.cases == "all" else set(args.cases.split(","))
    work = Path(tempfile.gettempdir()) / "mimesys-bench-search"
    cases = []
    if "head" in kinds:
        cases += head_cases(work)
    if "frog" in kinds:
        cases += frog_cases()
    if "real" in kinds:
        cases += real_cases(directory=work)
    for case in cases:
        if args.case and args.case not in case.name:
            continue
        for lines, genes in ((case.lines, False), (case.lines_multi, True)):
            print(json.dumps(measure(case, lines, genes, args.seeds, args.budget)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
