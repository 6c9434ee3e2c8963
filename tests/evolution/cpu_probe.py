"""What the material function and the operators compute on one small case, as one SHA-256.

Run by `test_evo_products.py` (and `tests/cpu_variants.py`) in subprocesses under other BLAS
kernels, thread counts and numpy SIMD levels: the digest must not change. It covers the
heat and space distances, every operator (every shape prior, on an open and a closed line,
so the twist's plane fit too), the material's batch product, its saturated-pair correction,
its steep columns and its dense path, one motion at a time, and a two-sided motion space.

    python tests/evolution/cpu_probe.py        # prints the digest
"""

from __future__ import annotations

import hashlib
import json
import os
import sys

import numpy as np

CPU_VARIANTS = {  # name: environment; each gives the BLAS or numpy another code path
    "sandybridge-1": {"OPENBLAS_CORETYPE": "SandyBridge", "OPENBLAS_NUM_THREADS": "1"},
    "prescott-2": {"OPENBLAS_CORETYPE": "Prescott", "OPENBLAS_NUM_THREADS": "2"},
    "haswell-2-no-simd": {"OPENBLAS_CORETYPE": "Haswell", "OPENBLAS_NUM_THREADS": "2",
                          "NPY_DISABLE_CPU_FEATURES": None},
}


def numpy_dispatch_features() -> str:
    """Every SIMD target numpy dispatches to at run time (NPY_DISABLE_CPU_FEATURES turns them all off)."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_dispatch__
    return " ".join(__cpu_dispatch__)


def variant_env(name: str) -> dict:
    """os.environ with the variant's settings (the cache dir and the rest kept)."""
    env = dict(os.environ)
    for key, value in CPU_VARIANTS[name].items():
        env[key] = numpy_dispatch_features() if value is None else value
    return env


def digest() -> str:
    from evolution.distances import line_distances
    from evolution.lines import trace_line
    from evolution.material import Material, MaterialParams
    from evolution.operators import LineFrame, mate, mutate, random_genome
    from evolution.space import Genes, GeneBounds, MotionSpace, default_genes
    from evolution.synthetic import head, nearest_vertex

    h = hashlib.sha256()

    def put(x):
        if isinstance(x, np.ndarray):
            h.update(np.ascontiguousarray(x).tobytes())
        else:
            h.update(json.dumps(x, sort_keys=True).encode())

    mesh = head(16)
    sym = {"axis": "x", "center": 0.0}
    mouth = trace_line(mesh, "mouth", [nearest_vertex(mesh, p) for p in [(-0.5, -0.3, 0.6), (0.0, -0.35, 0.85),
                                                                          (0.5, -0.3, 0.6)]])
    ring = trace_line(mesh, "ring", [nearest_vertex(mesh, p) for p in [(0.3, 0.3, 0.8), (0.45, 0.45, 0.7),
                                                                        (0.6, 0.3, 0.6), (0.45, 0.15, 0.75)]],
                      closed=True)
    for line in (mouth, ring):
        dist = line_distances(mesh, line, "heat", disk_cache=False)
        put(dist.surface)
        put(dist.space)
        frame = LineFrame.of(mesh, line, 4, sym)
        rng = np.random.default_rng(7)
        shapes = ("mirror", "free", "lift", "bulge", "pull", "twist")
        genomes = [random_genome(frame, rng, shape)[0] for shape in shapes]
        genomes += [mutate(genomes[i], q, frame, rng, link=link)[0]
                    for i, q, link in ((1, 0.4, None), (5, 0.6, "linked"), (0, 0.5, "mirrored"))]
        genomes += [mate([genomes[1], genomes[5]], frame, rng)[0], mate(genomes[:3], frame, rng, weights="shared")[0]]
        put([g.to_json() for g in genomes])
        for params in (MaterialParams(), MaterialParams(elasticity=0.15, mu=4.0, inner=2.5), MaterialParams(inner=40.0)):
            mat = Material(mesh, line, dist, params)
            for out in mat.offsets_many(genomes):  # the batch: the same bits as one at a time (tested apart)
                put(out)
            put(mat.end_offsets(genomes[-1]))
    dist = line_distances(mesh, mouth, "heat", disk_cache=False)
    table = dict(default_genes(MaterialParams()), elasticity=[0.1, 0.4])
    space = MotionSpace(mesh, [mouth], [dist], MaterialParams(), GeneBounds.of_toml(table, MaterialParams()), sym)
    rng = np.random.default_rng(3)
    base, _ = space.random(rng, "free")
    kids = [space.mutate(base, 0.5, rng)[0] for _ in range(4)] + [space.mate([base, base], rng)[0]]
    eg = space.bounds.e_grid()
    kids.append(base.with_genes(Genes(float(eg[-1]), float(eg[0]), 2.0, 0.5)))
    put([g.to_json() for g in kids])
    for out in space.end_offsets_many(kids):
        put(out)
    return h.hexdigest()


if __name__ == "__main__":
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
    print(digest())
