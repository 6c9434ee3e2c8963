"""What bound pieces (``[[attach]]``, `evolution.attach`) cost per motion, on the multi-piece head.

    python bench/attach.py [--detail 1 2] [--motions 200] [--json]

For each head (``detail`` 1: about 7k vertices; 2: about 21k, a production head's size) it
times, on the same blinks and jaw openings (mutants of one hand-made genome, as a search makes
them): ``material_ms`` — the material function's samples of the motion (`MotionSpace.offsets`);
``pieces_ms`` — adding its bound pieces (`Pieces.apply`: rigid fits, collisions, surface
placement) on top; ``bind_ms`` — binding the pieces once per rig load (the mesh read before;
tracing the lines ``to`` names included). It also reports what
the blink does: ``lid_clearance_min`` (the nearest any skin vertex comes to the eyeball's
surface at 9 weights, mesh units; negative: it cuts the ball) with and without the pieces'
collision step, and ``lash_gap_error_max`` (the largest change of a lash vertex's distance to
its bound skin point over the S + 1 sample weights, relative to d_max). Medians of 5 repeats.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evolution.attach import pieces_from_rig  # noqa: E402
from evolution.genome import MainPath  # noqa: E402
from evolution.material import single_threaded_blas  # noqa: E402
from evolution.multipiece import head_geometry, make_multipiece_head  # noqa: E402
from evolution.space import space_from_rig  # noqa: E402
from runtime.rig import load_rig  # noqa: E402


def _median_ms(fn, items, repeats=5) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        for x in items:
            fn(x)
        times.append((time.perf_counter() - t) / len(items))
    return round(1e3 * float(np.median(times)), 4)


def _genomes(space, paths, n, seed=3):
    g = space.rest().with_paths(paths)
    out, rng = [g], np.random.default_rng(seed)
    while len(out) < n:
        out.append(space.mutate(out[-1 if len(out) % 4 else 0], 0.7, rng)[0])
    return out


def _clearance(rig, space, genome, centre, radius, pieces: bool) -> float:
    rest = rig.mesh.vertices.astype(np.float64)
    skin = rig.skin_mask
    offsets = space.offsets(genome)
    idx = space.support
    if pieces:
        idx, offsets, _ = space.pieces.apply(space.support, offsets, space.points)
    worst = np.inf
    S = offsets.shape[0]
    for w in np.linspace(0, 1, 9):
        j, f = min(int(w * S), S - 1), w * S - min(int(w * S), S - 1)
        a = offsets[j - 1].astype(np.float64) if j > 0 else 0.0
        pos = rest.copy()
        pos[idx] += a + f * (offsets[j].astype(np.float64) - a)
        worst = min(worst, float((np.linalg.norm(pos[skin] - centre, axis=1) - radius).min()))
    return worst


def bench(detail: float, motions: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        rig = load_rig(make_multipiece_head(Path(tmp) / "head", detail=detail))
        geo = head_geometry(detail)
        rig.mesh, rig.parts  # the mesh file read (once per rig), not the binding
        t = time.perf_counter()
        pieces_from_rig(rig)
        bind_ms = 1e3 * (time.perf_counter() - t)
        c, r = geo.eyes["l"]
        lid = space_from_rig(rig, ["lid_upper_l"], genes=False)
        blink = [MainPath("rigid", (0, 0, 0), (a, 0, 0), c) for a in (0.0, 0.75, 0.0)]
        jaw = space_from_rig(rig, ["jaw"], genes=False)
        hinge = [MainPath("rigid", (0, 0, 0), (0.2, 0, 0), (0.0, -0.05, 0.0))] * jaw.k
        out = {"detail": detail, "vertices": rig.mesh.n_vertices, "bind_ms": round(bind_ms, 1)}
        with single_threaded_blas():
            for name, space, paths in (("blink", lid, blink), ("jaw", jaw, hinge)):
                genomes = _genomes(space, paths, motions)
                offsets = [space.offsets(g) for g in genomes]
                out[f"{name}_support"] = int(space.n_support)
                out[f"{name}_motion_support"] = int(len(space.motion_support))
                out[f"{name}_material_ms"] = _median_ms(space.offsets, genomes)
                pairs = list(offsets)
                out[f"{name}_pieces_ms"] = _median_ms(lambda o: space.pieces.apply(space.support, o, space.points),
                                                      pairs)
            g = lid.rest().with_paths(blink)
            out["lid_clearance_min"] = round(_clearance(rig, lid, g, c, r, True), 6)
            out["lid_clearance_min_material_only"] = round(_clearance(rig, lid, g, c, r, False), 6)
            out["lid_clearance_min_mutants"] = round(min(_clearance(rig, lid, x, c, r, True)
                                                         for x in _genomes(lid, blink, 8)), 6)
            out["lash_gap_error_max"] = _lash_error(rig, lid, g)
        return out


def _lash_error(rig, space, genome) -> float:
    (b,) = space.pieces.surface
    m = space.motion(genome, "blink")
    rest = np.linalg.norm(b.local, axis=1)
    worst = 0.0
    for j in range(m.segments + 1):
        pos = rig.mesh.vertices.astype(np.float64)
        pos[m.indices] += m.evaluate(j / m.segments)
        q = np.einsum("pk,pkc->pc", b.bary, pos[b.triangles])
        worst = max(worst, float(np.abs(np.linalg.norm(pos[b.vertices] - q, axis=1) - rest).max()))
    return float(f"{worst / rig.mesh.d_max:.3g}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="bench/attach.py")
    p.add_argument("--detail", type=float, nargs="+", default=[1.0, 2.0])
    p.add_argument("--motions", type=int, default=100)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    results = [bench(d, args.motions) for d in args.detail]
    if args.json:
        print(json.dumps(results))
    else:
        for r in results:
            print(json.dumps(r, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
