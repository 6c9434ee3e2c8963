"""Motions per second of a motion space (several lines, two-sided elasticity) beside the
paper's one-line material and the dense float64 equations.

    python bench/space.py [--rig frog] [--lines mouth,cheek_l,cheek_r] [--motions 400] [--json]

What is timed, on the same genomes (mutants of one random motion, as a search makes them):
``space_two_sided`` — `MotionSpace.end_offsets` with different e above and below the lines;
``space_one_sided`` — the same space at e_above = e_below (one kernel); ``paper_one_line`` —
`Material.end_offsets` of the first line alone; ``float64_reference`` — `evolution.floor`'s
dense transcription (the obvious way to write it). ``kernel_ms`` is the one-off cost of a
new (side, e, µ) grid cell, paid once per cell and cached. Medians of 5 repeats.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from evolution.distances import line_distances
from evolution.floor import _Reference
from evolution.material import Material, single_threaded_blas
from evolution.space import Genes, space_from_rig
from runtime.rig import load_rig


def space_params(rig):
    from evolution.material import MaterialParams

    return MaterialParams.of(rig.material)


def _batched(fn, items, batch=8):
    def run(_):
        for i in range(0, len(items), batch):
            fn(items[i: i + batch])
    return run


def _rate(fn, items, repeats=5):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        for x in items:
            fn(x)
        times.append(time.perf_counter() - t)
    return len(items) / float(np.median(times))


def synthetic(args) -> int:
    from evolution.bench import synthetic_case
    from evolution.material import MaterialParams
    from evolution.space import GeneBounds, MotionSpace, default_genes

    mesh, line, sym = synthetic_case()
    params = MaterialParams()
    table = default_genes(params)
    if args.elasticity:
        table["elasticity"] = [float(x) for x in args.elasticity.split(",")]
    dist = line_distances(mesh, line)
    space = MotionSpace(mesh, [line], [dist], params, GeneBounds.of_toml(table, params), sym)
    mat = Material(mesh, line, dist, params)
    return report(args, space, mat, "synthetic head")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rig", default="frog")
    p.add_argument("--lines", default="mouth,cheek_l,cheek_r")
    p.add_argument("--motions", type=int, default=200)
    p.add_argument("--elasticity", help="gene bounds LO,HI of e (default: the rig's [genes] or its defaults)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if args.rig == "synthetic":  # the 20k-vertex head and mouth line of `mimesys bench material`
        return synthetic(args)
    rig = load_rig(args.rig)
    names = args.lines.split(",")
    if args.elasticity:
        from evolution.space import default_genes

        table = dict(default_genes(space_params(rig)), elasticity=[float(x) for x in args.elasticity.split(",")])
        space = space_from_rig(rig, names, genes=table)
    else:
        space = space_from_rig(rig, names, genes=True)
    line = space.lines[0]
    params = space.params.__class__(space.params.elasticity, 2.0, 0.5, space.samples)
    mat = Material(rig.mesh, line, line_distances(rig.mesh, line, space.method), params)
    return report(args, space, mat, rig.name)


def report(args, space, mat, name) -> int:
    from evolution.products import matmul

    matmul(np.ones((1, 1)), np.ones((1, 1)))  # load the compiled product kernel: once per process, not per cell
    rng = np.random.default_rng(0)
    eg = space.bounds.e_grid()
    two = Genes(float(eg[len(eg) // 2]), float(eg[len(eg) // 4]), 2.0, 0.5)
    one = Genes(two.elasticity, two.elasticity, 2.0, 0.5)
    base, _ = space.random(rng, "free")
    mutants = [space.mutate(base, 0.6, rng, gene_rate=0.0)[0] for _ in range(args.motions)]
    two_g = [g.with_genes(two) for g in mutants]
    one_g = [g.with_genes(one) for g in mutants]
    t = time.perf_counter()
    space.end_offsets(two_g[0])  # builds the two kernels
    kernel_ms = (time.perf_counter() - t) * 1e3 / 2
    space.end_offsets(one_g[0])
    line_g = [space.line_genome(g, 0) for g in mutants]
    ref = _Reference(space)
    few = two_g[: max(args.motions // 20, 5)]
    with single_threaded_blas():
        out = {
            "rig": name, "lines": [ln.name for ln in space.lines], "vertices": space.mesh.n_vertices,
            "paper_elasticity": mat.params.elasticity, "data_points": int(len(space.points)),
            "support": space.n_support, "kernel_ms": round(kernel_ms, 1),
            "space_two_sided_motions_per_s": round(_rate(space.end_offsets, two_g), 1),
            "space_two_sided_batch8_motions_per_s": round(
                _rate(_batched(space.end_offsets_many, two_g), [0]) * len(two_g), 1),
            "space_one_sided_motions_per_s": round(_rate(space.end_offsets, one_g), 1),
            "paper_one_line_motions_per_s": round(_rate(mat.end_offsets, line_g), 1),
            "paper_one_line_batch8_motions_per_s": round(
                _rate(_batched(lambda gs: mat.offsets_many(gs), line_g), [0]) * len(line_g), 1),
            "paper_one_line_support": mat.n_support,
            "float64_reference_motions_per_s": round(_rate(
                lambda g: ref.end(space.coefficients(g)[:, -1, :], g.genes), few, repeats=3), 2),
        }
    out["two_sided_over_reference"] = round(out["space_two_sided_motions_per_s"] / out["float64_reference_motions_per_s"], 1)
    print(json.dumps(out) if args.json else "\n".join(f"{k:>34}: {v}" for k, v in out.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
