"""The least-squares floor of a search space: the best error_rel any genome of its form reaches.

A search can only be as good as the genome lets it be. The floor of a space for a target
is min over genomes of ‖motion(1) − target‖ / ‖target‖, the motion at weight 1 over all
vertices. Reported beside what a user reached, it separates the genome's limit (the
floor) from the search's (the gap above it).

**Form.** Translation paths (one end vector per slot) and the space's free material genes.
Rigid paths are left out: they add 6 numbers per slot that least squares mostly spends on
the pivot, and the targets we measure (smiles, brows, lids) are not turns. So the floor is
over translation genomes — an upper bound of the floor over all genomes.

**Method.** `reference` is an independent float64 transcription of eq. (6)–(8) over the
space's data points, with continuous genes and both radii (no precomputed kernels, no
float32, no grid). scipy's bounded trust-region least squares minimises the residual from
the target's own displacement at the main points (the motion is exact there, so that is
the natural start), from a few starts of the genes; then the genes are snapped to the
space's grid (what a genome can hold) and the paths and inner re-fitted with e and µ fixed.
The reported floor is that snapped optimum, evaluated by the space's own (float32) material.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import EvolutionError
from .genome import MainPath
from .space import Genes, MotionGenome, MotionSpace

__all__ = ["FloorResult", "floor", "reference", "error_rel"]


@dataclass
class FloorResult:
    error: float  # the floor: error_rel of the best genome found (genes on the grid)
    genome: MotionGenome
    continuous: float  # the optimum before snapping the genes to the grid
    evaluations: int

    def to_json(self) -> dict:
        return {"floor": self.error, "floor_continuous": self.continuous, "evaluations": self.evaluations,
                "genes": None if self.genome.genes is None else self.genome.genes.to_json()}


def error_rel(space: MotionSpace, genome, target: np.ndarray) -> float:
    """‖space.dense(genome) − target‖ / ‖target‖ over all vertices (float64)."""
    target = np.asarray(target, np.float64)
    norm = float(np.linalg.norm(target))
    if not norm > 0:
        raise EvolutionError("the target does not move any vertex (zero displacement)")
    return float(np.linalg.norm(space.dense(genome) - target) / norm)


class _Reference:
    """Dense float64 eq. (6)–(8) over the space's support rows, genes continuous."""

    def __init__(self, space: MotionSpace):
        self.space = space
        rows = space.support
        d = space._distances
        self.r = d.space[:, rows].T.astype(np.float64)  # (m, n)
        self.d = d.surface[:, rows].T.astype(np.float64)
        self.above = None if space._above is None else space._above[:, rows].T
        self.zero = self.d <= 0.0
        self.at_data = self.zero.any(axis=1)
        self._w_cache: dict = {}

    def weights(self, mu: float) -> np.ndarray:
        w = self._w_cache.get(mu)
        if w is None:
            with np.errstate(divide="ignore"):
                sigma = np.where(np.isfinite(self.d), self.d ** -mu, 0.0)
            sigma[self.at_data] = self.zero[self.at_data]
            total = sigma.sum(axis=1, keepdims=True)
            w = np.divide(sigma, total, out=np.zeros_like(sigma), where=total > 0)
            if len(self._w_cache) >= 2:  # µ is continuous while fitting: keep the last one or two (m × n each)
                self._w_cache.pop(next(iter(self._w_cache)))
            self._w_cache[mu] = w
        return w

    def end(self, values: np.ndarray, genes: Genes) -> np.ndarray:
        """(m, 3) float64 f(1) over the support for data-point ends `values` (n, 3)."""
        sp = self.space
        R_up, R_dn = genes.elasticity * sp.d_max, genes.elasticity_below * sp.d_max
        R = np.full(self.r.shape, R_up) if self.above is None else np.where(self.above, R_up, R_dn)
        a = np.minimum(genes.inner * np.linalg.norm(values, axis=1)[None, :], R * (1.0 - 1e-6))
        t = np.clip(1.0 - (self.r - a) / (R - a), 0.0, 1.0)
        lam = np.where(self.r <= a, 1.0, t ** genes.mu)
        return (self.weights(genes.mu) * lam) @ values


def reference(space: MotionSpace, genome: MotionGenome) -> np.ndarray:
    """(V, 3) float64 motion at weight 1 by the dense float64 transcription (continuous genes)."""
    ref = _Reference(space)
    genome = space.check(genome)
    genes = genome.genes or space.genes_of(genome)
    out = np.zeros((space.mesh.n_vertices, 3))
    out[space.support] = ref.end(space.coefficients(genome)[:, -1, :], genes)
    return out


def floor(space: MotionSpace, target: np.ndarray, *, starts: int = 3, max_nfev: int = 200,
          genomes=()) -> FloorResult:
    """The least-squares floor of `space` for `target` (V, 3) (see the module docstring).

    genomes: more starts (e.g. what the users reached). Least squares is local, so on hard
    targets a search can find a better genome than the optimiser's own starts; each given
    genome is also a start (its main points' ends and genes), and the floor is never above
    the error of any given genome — it is the best genome found, by either.
    """
    from scipy.optimize import least_squares

    target = np.asarray(target, np.float64)
    if target.shape != (space.mesh.n_vertices, 3):
        raise EvolutionError(f"target must have shape ({space.mesh.n_vertices}, 3), got {target.shape}")
    norm = float(np.linalg.norm(target))
    if not norm > 0:
        raise EvolutionError("the target does not move any vertex (zero displacement)")
    ref = _Reference(space)
    t_sup = target[space.support]
    outside = max(norm**2 - float(np.sum(t_sup**2)), 0.0)
    k = space.k
    g = space.n_genes
    names = tuple(ln.name for ln in space.lines)
    count = [0]

    def genome_of(x, genes):
        paths = tuple(MainPath("translation", t) for t in x[: 3 * k].reshape(k, 3) * space.d_max)
        return MotionGenome(names, paths, space.samples, genes)

    def resid(x, fixed=None):
        count[0] += 1
        genes = fixed(x) if fixed else (space._genes_from_unit(x[3 * k:]) if g else space.genes_of(space.rest()))
        gen = genome_of(x, genes)
        ends = space.coefficients(gen)[:, -1, :]
        r = (ref.end(ends, genes) - t_sup).ravel() / norm
        return np.concatenate([r, [np.sqrt(outside) / norm]])

    x_T = (target[space.slots] / space.d_max).ravel()
    best = None
    unit_starts = [space._gene_unit(space.genes_of(space.rest()))] if g else [np.zeros(0)]
    if g:
        rng = np.random.default_rng(0)
        unit_starts += [rng.uniform(0.1, 0.9, g) for _ in range(max(starts - 1, 0))]
    given = [space.check(gm) for gm in genomes]
    x_starts = [np.concatenate([x_T, u]) for u in unit_starts]
    for gm in given:
        v = space.vector(gm)
        x_starts.append(v if len(v) == 3 * k + g else np.concatenate([v[: 3 * k], unit_starts[0]]))
    for x0 in x_starts:
        lo = np.concatenate([np.full(3 * k, -np.inf), np.zeros(g)])
        hi = np.concatenate([np.full(3 * k, np.inf), np.ones(g)])
        sol = least_squares(resid, x0, bounds=(lo, hi), method="trf", x_scale="jac", max_nfev=max_nfev)
        err = float(np.linalg.norm(sol.fun))
        if best is None or err < best[0]:
            best = (err, sol.x)
    cont_err, x = best
    genes = space._genes_from_unit(x[3 * k:]) if g else None
    if genes is not None:
        snapped = space.bounds.snap(genes)
        b = space.bounds
        if b.inner[0] < b.inner[1]:  # re-fit the paths and inner with e, µ on the grid
            def fixed(y, s=snapped):
                return Genes(s.elasticity, s.elasticity_below, s.mu, float(b.inner[0] + y[-1] * (b.inner[1] - b.inner[0])))
            u_inner = (snapped.inner - b.inner[0]) / (b.inner[1] - b.inner[0])
            y0 = np.concatenate([x[: 3 * k], [u_inner]])
            sol = least_squares(lambda y: resid(y, fixed), y0, bounds=(np.r_[np.full(3 * k, -np.inf), 0.0],
                                                                        np.r_[np.full(3 * k, np.inf), 1.0]),
                                method="trf", x_scale="jac", max_nfev=max_nfev)
            x, genes = sol.x, fixed(sol.x)
        else:
            sol = least_squares(lambda y: resid(np.r_[y, x[3 * k:]], lambda _: snapped), x[: 3 * k],
                                method="trf", x_scale="jac", max_nfev=max_nfev)
            x, genes = np.r_[sol.x, x[3 * k:]], snapped
    genome = genome_of(x, genes)
    err = error_rel(space, genome, target)
    for gm in given:  # never above a genome it was given
        e = error_rel(space, gm, target)
        if e < err:
            genome, err = gm, e
    return FloorResult(err, genome, min(cont_err, err), count[0])
