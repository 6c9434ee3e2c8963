"""The perceptual user with and without the surrogate, on the head's sculpted targets.

    python bench/search_users.py [--seeds 4] [--budget 60] [--case smile] [--floor 0.45] [--candidates 16]

Per target case (``evolution.targets.head_cases``, one line, the rig's fixed material):
error_rel of the user's choice at 20 / 36 / 60 individuals (mean over seeds) and the
individuals it needs to come within 1.2× the least-squares floor (``evolution.floor``;
``--floor`` gives it as a number instead, for one case). The harness scores; the user
only sees pictures.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from evolution.perceive import Perceiver
from evolution.perceptual import PerceptualUser, evaluate_run
from evolution.space import space_from_rig
from evolution.surrogate import Surrogate
from evolution.targets import head_cases
from runtime.rig import load_rig


def run_case(case, seeds, budget, candidates, floor_value=None) -> dict:
    rig = load_rig(case.rig)
    space = space_from_rig(rig, case.lines, genes=False)
    if floor_value is None:
        from evolution.floor import floor

        floor_value = floor(space, case.displacement).error
    out = {"case": case.name, "lines": list(case.lines), "floor": floor_value}
    with Perceiver(space) as perceiver:
        views = perceiver.picture(case.displacement)
        for label, make in (("plain", lambda: None), ("surrogate", lambda: Surrogate(candidates))):
            rows, reach, secs = [], [], []
            for seed in seeds:
                t0 = time.perf_counter()
                user = PerceptualUser(space, views, perceiver, np.random.default_rng(seed), surrogate=make())
                errors = evaluate_run(space, case.displacement, user.run(budget))
                secs.append(time.perf_counter() - t0)
                rows.append([errors.at(n) for n in (20, 36, 60) if n <= budget])
                reach.append(errors.reached_at(1.2 * floor_value))
            got = [r for r in reach if r is not None]
            out[label] = {"error_at_20_36_60": np.mean(rows, axis=0).round(3).tolist(),
                          "per_seed_at_60": [round(r[-1], 3) for r in rows],
                          "reached_1.2_floor": f"{len(got)}/{len(seeds)}",
                          "median_individuals_to_1.2_floor": float(np.median(got)) if got else None,
                          "s_per_run": round(float(np.median(secs)), 2)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--budget", type=int, default=60)
    ap.add_argument("--candidates", type=int, default=16)
    ap.add_argument("--case", default=None, help="only cases whose name contains this")
    ap.add_argument("--floor", type=float, default=None, help="the floor as a number (one case)")
    ap.add_argument("--dir", default=None, help="where the head rig is written (default: a temporary directory)")
    args = ap.parse_args()
    directory = Path(args.dir or tempfile.mkdtemp(prefix="mimesys-head-"))
    cases = [c for c in head_cases(directory) if args.case is None or args.case in c.name]
    for case in cases:
        print(json.dumps(run_case(case, range(args.seeds), args.budget, args.candidates, args.floor)), flush=True)


if __name__ == "__main__":
    main()
