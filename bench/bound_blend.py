"""What placing bound pieces per frame (`runtime.bound`) costs the blend, on the multi-piece head.

    python bench/bound_blend.py [--detail 1 2] [--motions 12] [--reps 40] [--json]

For each head (``detail`` 1: about 7k vertices; 2: about 21k) it exports a library of blinks and
jaw openings (mutants of one hand-made genome) from a session, as the studio does, and times it
with `mimesys bench blend`'s rig case (`runtime.bench.blend.bench_case`): ``cpu_ms`` and
``gpu_ms`` place the lashes on the blended skin and the teeth and eyeballs rigidly each frame,
``cpu_baked_ms`` and ``gpu_baked_ms`` blend the same library's samples linearly (no placement),
with all motions active and 15 % active. It also reports, over nine weights of the first motion,
``lash_gap_error`` (largest change of a lash vertex's distance to its bound skin point, relative
to d_max) and ``rigid_error`` (largest change of a distance within a rigid piece, relative to
d_max), placed and baked. Medians.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evolution.genome import MainPath  # noqa: E402
from evolution.multipiece import head_geometry, make_multipiece_head  # noqa: E402
from evolution.session import NewIndividual, Session  # noqa: E402
from evolution.space import space_from_rig  # noqa: E402
from runtime.blend.cpu import CpuBlend  # noqa: E402
from runtime.blend.packed import MotionPack  # noqa: E402
from runtime.library import read_library  # noqa: E402
from runtime.rig import load_rig  # noqa: E402


def _library(tmp: Path, detail: float, n: int):
    rig = load_rig(make_multipiece_head(tmp / "head", detail=detail))
    geo = head_geometry(detail)
    space = space_from_rig(rig, ["lid_upper_l", "jaw"], genes=False)
    lid, mid = space.lines[0].main_vertices, space.lines[0].main_vertices[1]
    c = geo.eyes["l"][0]
    paths = [MainPath("rigid", (0, 0, 0), (0.75 if v == mid else 0.0, 0, 0), c) if v in lid else
             MainPath("rigid", (0, 0, 0), (0.2, 0, 0), (0.0, -0.05, 0.0)) for v in space.slots]
    genomes, rng = [space.rest().with_paths(paths)], np.random.default_rng(3)
    while len(genomes) < n:
        genomes.append(space.mutate(genomes[0], 0.5, rng)[0])
    with Session(tmp / "session") as session:
        ids = session.add([NewIndividual(g, "hand", {}) for g in genomes])
        for k, ident in enumerate(ids):
            session.save(f"m{k:02d}", ident)
        session.export(tmp / "lib.glb", space)
    return rig, geo, read_library(tmp / "lib.glb")


def _errors(rig, geo, lib) -> dict:
    """Over nine weights of the first motion: the lashes' gap drift and the rigid pieces' distortion."""
    rest, d_max = rig.mesh.vertices.astype(np.float64), rig.mesh.d_max
    bound = lib.bound
    tri, beta = bound.triangles, bound.bary
    gap0 = np.linalg.norm(rest[bound.vertices] - np.einsum("pk,pkj->pj", beta, rest[tri]), axis=1)
    pair = lambda y: np.linalg.norm(y[:, None] - y[None], axis=2)  # noqa: E731
    out = {}
    for label, b in (("placed", bound), ("baked", None)):
        lib.bound = b
        blend = CpuBlend(MotionPack.from_library(lib, rig.mesh.vertices, rig.mesh.faces, rig.mesh.normals))
        gap = rigid = 0.0
        for w in [k / 8 for k in range(9)]:
            wv = np.zeros(len(lib))
            wv[0] = w
            x = blend.blend(wv)[:, :3].astype(np.float64)
            g = np.linalg.norm(x[bound.vertices] - np.einsum("pk,pkj->pj", beta, x[tri]), axis=1)
            gap = max(gap, float(np.abs(g - gap0).max()) / d_max)
            for part in ("teeth_lower", "teeth_upper", "eyeball_l", "eyeball_r"):
                p = geo.parts[part]
                rigid = max(rigid, float(np.abs(pair(x[p]) - pair(rest[p])).max()) / d_max)
        out[f"lash_gap_error_{label}"] = gap
        out[f"rigid_error_{label}"] = rigid
    lib.bound = bound
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--detail", type=float, nargs="+", default=[1.0, 2.0])
    ap.add_argument("--motions", type=int, default=12)
    ap.add_argument("--reps", type=int, default=40)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from runtime.bench.blend import bench_case
    from runtime.render import HeadlessContext

    hc = HeadlessContext((1280, 720))
    cases = []
    keys = ("vertices", "motions", "active", "bound_vertices", "rigid_vertices", "cpu_ms", "cpu_baked_ms", "gpu_ms",
            "gpu_baked_ms", "cpu_kernel", "gpu_kernel")
    with tempfile.TemporaryDirectory() as tmp:
        for detail in args.detail:
            rig, geo, lib = _library(Path(tmp) / f"d{detail:g}", detail, args.motions)
            errors = _errors(rig, geo, lib)
            for active in (1.0, 0.15):
                r = bench_case(f"multipiece head detail {detail:g}", rig.mesh, lib, active, hc, reps=args.reps,
                               with_dense=False)
                case = {"name": r["name"], **{k: r.get(k) for k in keys}, **errors}
                case["cpu_placed_vs_baked"] = round(r["cpu_ms"] / r["cpu_baked_ms"], 3)
                if r.get("gpu_ms") and r.get("gpu_baked_ms"):
                    case["gpu_placed_vs_baked"] = round(r["gpu_ms"] / r["gpu_baked_ms"], 3)
                cases.append(case)
    result = {"benchmark": "bound_blend", "renderer": str(hc.ctx.info.get("GL_RENDERER")), "cases": cases}
    print(json.dumps(result, indent=2 if args.json else None))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
