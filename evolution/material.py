"""The material function (§6.3, equations (4)–(8)): a genome's line samples → a Basic Motion.

Data points are the n line vertices v_i, their values the 3·S polyline samples c_i of
their paths (eq. 4). Every component is interpolated separately (eq. 5) by

    f(x) = Σ_i w_i(x) λ_i(x) c_i                                       (6)
    w_i  = σ_i / Σ_k σ_k,   σ_i = 1 / d_i(x)^µ   (surface distance)    (7)
    λ_i  = 1                              if r_i(x) ≤ a_i
           (1 − (r_i − a_i)/(R − a_i))^µ  if a_i < r_i(x) ≤ R           (8)
           0                              if r_i(x) > R   (space distance r_i)

with R = e·d_max and a_i = inner·|p_i(1)|, the length of line vertex i's end
displacement (the paper: a_i "relative to the distance between the endpoint of the
curve and the point v_i").

Choices where the paper is silent, and why:

- **a_i ≥ R.** Eq. (8) then overlaps its first and last case; we cap a_i at
  R·(1 − 10⁻⁶) (``_scales``), so the motion is always zero beyond R (the support
  promise wins over "no attenuation"). λ_i is then no fall-off but a step at r_i = R: 1
  up to 10⁻⁶·R short of R, 0 beyond — continuous only over that sliver, a jump on any
  mesh (measured on the test head: the last vertex inside R keeps λ_i = 1, its
  neighbour across R gets 0; with a_i = R/2 λ_i is at most 0.02 within an edge of R). A
  fall-off R − a_i narrower than an edge looks like a step as well. So a line vertex
  displaced by more than R/inner (2R = 0.6·d_max at e = 0.3, inner = 0.5) tears the
  surface at the support's edge; we leave it so, since the operators' motions are far
  smaller (random sizes ≤ 0.1·d_max), rather than attenuate inside a_i.
- **Shepard at a data point.** σ_i = 1/0 there; the limit gives w_i = 1 and all other
  weights 0, so f(v_i) = λ_i(v_i)·c_i = c_i (λ_i(v_i) = 1 since r_i = 0 ≤ a_i): exact.
  A vertex on the line's component at surface distance 0 from several data points
  shares the weight equally among them.
- **Other components** (teeth, eyes): surface distance ∞ → σ = 0. A vertex reached by no
  data point gets w ≡ 0 (a zero displacement, never NaN) and is left out of the support.
- **Support** = vertices with λ_i > 0 for some i (r_i < R) and a finite surface distance
  to some data point: fixed per (line, e), so it is computed once.

**Speed.** With t = 1 − (r−a)/(R−a) = (R−r)/(R−a), eq. (8) is λ_i = min(1, P·s_i)
where P = ((R−r)₊/R)^µ depends only on the mesh and s_i = (R/(R−a_i))^µ only on the
genome; the Shepard weights W do not depend on the genome at all. So per line and e we
precompute W and Q = W∘P over the support (m × n, float32), and

    W∘λ = Q·diag(s)            except where r_i(x) < a_i, where it is W

(P·s_i > 1 exactly when r_i < a_i). Columns whose a_i comes near R (s_i > 16) would
make Q·s_i large and cancel against W in float32, so those few are summed directly as
min(W, Q·s_i). A motion is then one matrix product
Q @ (s ∘ C) with the (n × 3S) coefficients C, plus a sparse correction over the few
(vertex, data point) pairs inside a_i, found as prefixes of each data point's vertices
pre-sorted by space distance — no pass over the m × n matrix and no Python loop over
vertices. A genome of translations has samples c_i(j/S) = (j/S)·c_i(1), so it needs 3
columns instead of 3·S. ``motions``/``offsets_many`` evaluate a batch (an operation's
descendants) with one product, reading Q once. float32 keeps the arrays small; the
float64 reference in the tests agrees within 1e-6·d_max.

**The same bits everywhere.** The products do not go through BLAS, whose kernels add in an
order that depends on the CPU, the thread count and the batch width: `evolution.products`
adds the exact float64 products of the float32 factors in index order and rounds once, so a
motion has the same bits in any batch and on any machine (and the powers come from
`evolution.libm`, not numpy's CPU-dependent SIMD loops). docs/evolution.md has the details.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

from runtime.mesh import Mesh
from runtime.motion import BasicMotion

from . import libm
from .distances import LineDistances
from .errors import EvolutionError
from .genome import Genome, LineGeometry
from .lines import ActiveLine
from .products import add_pairs, block_spans, matmul_into, row_spans

__all__ = ["MaterialParams", "Material", "single_threaded_blas"]

_TRIPLE = np.dtype((np.void, 12))  # one float32 xyz triple
MAX_SCALE = 16.0  # s_i = (R/(R−a_i))^µ above this (a_i > 3/4·R at µ = 2): that column is summed exactly
DENSE_FRACTION = 0.15  # above this share of saturated (vertex, data point) pairs, evaluate densely


@contextlib.contextmanager
def single_threaded_blas():
    """Limit BLAS to one thread for a batch of motions (needs threadpoolctl; else a no-op).

    The material's own products no longer use BLAS (`evolution.products`); what a session does
    around them (scores, norms of whole-mesh vectors) still may, and its products are small:
    BLAS threads cost more in hand-over than they save, and on a busy 2-core machine they spin
    against other processes (measured 4× slower). Entering costs ~0.1 ms, so wrap a batch.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        yield False
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield True


@dataclass(frozen=True)
class MaterialParams:
    """e (elasticity, R = e·d_max), µ, inner (a_i = inner·|p_i(1)|), S samples — rig.toml [material]."""

    elasticity: float = 0.3
    mu: float = 2.0
    inner: float = 0.5
    samples: int = 4

    def __post_init__(self) -> None:
        if not 0.0 < self.elasticity <= 1.0:
            raise EvolutionError(f"material: elasticity e must be in (0, 1], got {self.elasticity}")
        if not self.mu > 0.0:
            raise EvolutionError(f"material: mu must be > 0, got {self.mu}")
        if not 0.0 <= self.inner:
            raise EvolutionError(f"material: inner must be >= 0, got {self.inner}")
        if int(self.samples) < 1:
            raise EvolutionError(f"material: samples must be >= 1, got {self.samples}")

    @classmethod
    def of(cls, material: dict) -> "MaterialParams":
        return cls(float(material["elasticity"]), float(material["mu"]), float(material["inner"]), int(material["samples"]))

    def to_json(self) -> dict:
        return {"elasticity": self.elasticity, "mu": self.mu, "inner": self.inner, "samples": self.samples}


class Material:
    """The material function of one line on one mesh, precomputed for its parameters.

    support : (m,) int32 sorted vertex ids that any genome of this line can move
    """

    def __init__(self, mesh: Mesh, line: ActiveLine, distances: LineDistances, params: MaterialParams, *,
                 pieces=None):
        self.mesh, self.line, self.params = mesh, line, params
        self.pieces = pieces  # evolution.attach.Pieces: bound pieces added to every motion (None: none)
        # a union of lines (evolution.space) passes its data points instead of one line: no geometry
        self.geometry = LineGeometry.of(mesh, line) if isinstance(line, ActiveLine) else None
        self.d_max = float(mesh.d_max)
        self.R = params.elasticity * self.d_max
        mu = params.mu
        space, surface = distances.space, distances.surface
        if space.shape != (line.n, mesh.n_vertices) or surface.shape != space.shape:
            raise EvolutionError(f"line {line.name!r}: distances have shape {surface.shape}, expected {(line.n, mesh.n_vertices)}")
        reach = (space < self.R) & np.isfinite(surface)
        self.support = np.flatnonzero(reach.any(axis=0)).astype(np.int32)
        r = space[:, self.support].T.astype(np.float64)  # (m, n)
        d = surface[:, self.support].T.astype(np.float64)
        sigma = np.zeros_like(d)
        far = np.isfinite(d) & (d > 0.0)
        sigma[far] = libm.power(d[far], -mu)  # evolution.libm: not numpy's CPU-dependent SIMD pow
        zero = d <= 0.0  # data points (and vertices coinciding with one on the surface)
        at_data = zero.any(axis=1)
        sigma[at_data] = zero[at_data]
        w = sigma / sigma.sum(axis=1, keepdims=True)
        p = libm.power(np.maximum(self.R - r, 0.0) / self.R, mu)
        q = (w * p).astype(np.float32)
        # Internally the rows go in the order of their nonzero spans (support row self._rows[i] is
        # internal row i), so a block of rows shares one span of data points; W and Q are kept
        # transposed, (n, m), the layout of the product kernel (evolution.products).
        lo, hi = row_spans(q)
        self._rows = np.lexsort((hi, lo)).astype(np.int64)
        self._blocks = block_spans(lo[self._rows], hi[self._rows])
        r = r[self._rows]
        self._WT = np.ascontiguousarray(w[self._rows].T, dtype=np.float32)
        self._QT = np.ascontiguousarray(q[self._rows].T)
        # per data point i: internal rows sorted by space distance, for the r < a_i prefixes
        order = np.argsort(r, axis=0, kind="stable")  # (m, n)
        self._order = np.ascontiguousarray(order.T)  # (n, m) row ids, nearest first
        r_sorted = np.take_along_axis(r, order, axis=0).T  # (n, m)
        # rows offset by 2·d_max·i so that one searchsorted answers all n prefix queries
        self._offset = 2.0 * (self.d_max + self.R) * np.arange(line.n)
        self._r_flat = np.ascontiguousarray((r_sorted + self._offset[:, None]).reshape(-1))
        # the support of every motion: the material's, and the bound pieces it reaches (evolution.attach)
        self.motion_support = self.support if pieces is None else pieces.reach(self.support, line.vertices)

    @property
    def n_support(self) -> int:
        return int(self.support.shape[0])

    def coefficients(self, genome: Genome) -> np.ndarray:
        """(n, S, 3) float64 polyline samples of the line vertices (eq. 4's c_i)."""
        return self.geometry.line_samples(genome)

    def _scales(self, coeffs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """a_i (n,) float64 and s_i = (R/(R−a_i))^µ (n,) for line samples `coeffs` (n, S, 3)."""
        a = self.params.inner * np.linalg.norm(coeffs[:, -1, :], axis=1)
        a = np.minimum(a, self.R * (1.0 - 1e-6))
        return a, libm.power(self.R / (self.R - a), self.params.mu)

    def _saturated(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the (vertex, data point) pairs with r_i(x) < a_i, where λ_i = 1."""
        m = self.n_support
        ends = np.searchsorted(self._r_flat, a + self._offset, side="left")
        # a_i < 0 (a column excluded by the caller) searches below its own block: no pairs, not a
        # negative count (which the previous column's block would give on a mesh with d_max + 2R < 1)
        counts = np.maximum(ends - m * np.arange(len(a)), 0)
        total = int(counts.sum())
        if total == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        cols = np.repeat(np.arange(len(a)), counts)
        starts = np.cumsum(counts) - counts
        pos = np.arange(total) - np.repeat(starts, counts)
        return self._order[cols, pos], cols

    def _correct(self, out: np.ndarray, values: np.ndarray, a: np.ndarray, s: np.ndarray, pairs) -> np.ndarray:
        """Turn out = Q·diag(s)·values (m, D) into Σ_i w_i λ_i values_i: fix the pairs with r_i < a_i
        (in place, pair by pair in the order `_saturated` lists them: the same bits in any batch)."""
        rows, cols = pairs
        if rows.size:
            coef = self._WT[cols, rows] - self._QT[cols, rows] * s[cols].astype(np.float32)
            add_pairs(out, self._rows[rows], cols, coef, values)
        return out

    def _product(self, at: np.ndarray, values: np.ndarray, blocks=None) -> np.ndarray:
        """(m, D) float32 at.T @ values in support order, for at (n', m) in internal row order."""
        m, width = self.n_support, values.shape[1]
        out = np.empty((m, width), np.float32)
        matmul_into(out.reshape(-1), np.arange(width), np.full(width, width), self._rows, at, values, blocks)
        return out

    def _dense(self, values: np.ndarray, s: np.ndarray) -> np.ndarray:
        """(m, D) float32 by the full min(W, Q·s) — cheaper when most a_i are large."""
        buf = np.multiply(self._QT, s.astype(np.float32)[:, None])
        np.minimum(buf, self._WT, out=buf)
        return self._product(buf, values, self._blocks)

    def _interpolate_many(self, items: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> list[np.ndarray]:
        """Σ_i w_i λ_i values_i (m, D_g) float32 for each (values (n, D_g), a (n,), s (n,)).

        One matrix product Q @ [s_1∘values_1 | s_2∘values_2 | …] serves the whole batch:
        Q (m × n float32, a few MB) is read once instead of once per motion. Every product
        sums in a fixed order (evolution.products): the same bits in any batch, on any machine.
        """
        outs: list[np.ndarray | None] = [None] * len(items)
        batch, steep, pairs = [], {}, {}
        for g, (values, a, s) in enumerate(items):
            big = s > MAX_SCALE  # a_i near R: Q·s_i would be huge and cancel against W in float32
            if big.sum() > DENSE_FRACTION * len(s):
                outs[g] = self._dense(values, s)
                continue
            a_fast = np.where(big, -1.0, a)  # no saturated pairs to correct in the exact columns
            rows, cols = self._saturated(a_fast)
            if rows.size > DENSE_FRACTION * self._QT.size:
                outs[g] = self._dense(values, s)
                continue
            batch.append(g)
            steep[g] = np.flatnonzero(big)
            pairs[g] = (rows, cols)
        if batch:
            scaled = []
            for g in batch:
                values, _, s = items[g]
                v = values * s[:, None]
                v[steep[g]] = 0.0  # those columns are added exactly below
                scaled.append(v)
            # each genome's columns land in its own (m, D_g) block of one buffer: no copies out
            m = self.n_support
            widths = [items[g][0].shape[1] for g in batch]
            starts = np.cumsum([0] + widths[:-1])
            base = np.concatenate([m * c + np.arange(w) for c, w in zip(starts, widths)])
            stride = np.repeat(widths, widths)
            buf = np.empty(m * int(sum(widths)), np.float32)
            matmul_into(buf, base, stride, self._rows, self._QT, np.concatenate(scaled, axis=1), self._blocks)
            for g, c, width in zip(batch, starts, widths):
                values, a, s = items[g]
                out = buf[m * c : m * (c + width)].reshape(m, width)
                cols = steep[g]
                out = self._correct(out, values, a, s, pairs[g])
                if cols.size:  # W∘min(1, P·s) computed directly for the few steep columns
                    lam = np.minimum(self._QT[cols] * s[cols].astype(np.float32)[:, None], self._WT[cols])
                    out += self._product(lam, values[cols])
                outs[g] = out
        return outs

    def _prepare(self, genome: Genome | np.ndarray):
        """(values (n, D), a, s, S, linear) for one genome or one (n, S, 3) coefficient array."""
        if isinstance(genome, Genome):
            c = self.coefficients(genome)
            linear = all(p.kind == "translation" for p in genome.paths)
        else:
            c = np.asarray(genome, np.float64)
            linear = False
        n, S, _ = c.shape
        a, s = self._scales(c)
        values = c[:, -1, :] if linear else c.reshape(n, S * 3)
        return values, a, s, S, linear

    def offsets_many(self, genomes) -> list[np.ndarray]:
        """(S, m, 3) float32 samples p(j/S) of every support vertex (mesh units), per genome.

        A genome of translations only has samples c_i(j/S) = (j/S)·c_i(1), and λ does not
        depend on j, so f(j/S) = (j/S)·f(1): 3 columns in the product instead of 3·S.
        """
        prepared = [self._prepare(g) for g in genomes]
        outs = self._interpolate_many([(v, a, s) for v, a, s, _, _ in prepared])
        result = []
        for out, (_, _, _, S, linear) in zip(outs, prepared):
            if linear:
                t = (np.arange(1, S + 1, dtype=np.float32) / np.float32(S))[:, None, None]
                res = np.empty((S,) + out.shape, np.float32)
                np.multiply(t, out[None], out=res)
                result.append(res)
            else:
                # (m, S, 3) → (S, m, 3): move whole xyz triples as 12-byte items (4× faster)
                triples = np.ascontiguousarray(out).view(_TRIPLE)  # (m, S)
                result.append(np.ascontiguousarray(triples.T).view(np.float32).reshape(S, -1, 3))
        return result

    def offsets(self, genome: Genome | np.ndarray) -> np.ndarray:
        """(S, m, 3) float32 samples p(j/S) of every support vertex (mesh units)."""
        return self.offsets_many([genome])[0]

    def end_offsets(self, genome: Genome | np.ndarray) -> np.ndarray:
        """(m, 3) float32 p(1) of every support vertex: the motion at weight 1, for scoring."""
        c = self.coefficients(genome) if isinstance(genome, Genome) else np.asarray(genome, np.float64)
        a, s = self._scales(c)
        return self._interpolate_many([(c[:, -1, :], a, s)])[0]

    def motions(self, genomes, names=None, metas=None) -> list[BasicMotion]:
        """Basic Motions of several genomes at once (one matrix product for the batch)."""
        names = names or ["individual"] * len(genomes)
        metas = metas or [None] * len(genomes)
        return [self._motion(nm, off, self._meta(g, md))
                for g, off, nm, md in zip(genomes, self.offsets_many(genomes), names, metas)]

    def _motion(self, name: str, offsets: np.ndarray, meta: dict) -> BasicMotion:
        """A motion of the material's `offsets` (S, m, 3), with its bound pieces where the rig has them."""
        if self.pieces is None:
            return BasicMotion(name=name, indices=self.support, offsets=offsets, meta=meta)
        indices, offsets, moved = self.pieces.apply(self.support, offsets, self.line.vertices)
        return BasicMotion(name=name, indices=indices, offsets=offsets,
                           meta=dict(meta, pieces={"moved": moved, "attach": self.pieces.key}))

    def _meta(self, genome: Genome, meta: dict | None) -> dict:
        info = {"genome": genome.to_json(), "line": self.line.name, "material": self.params.to_json()}
        info.update(meta or {})
        return info

    def motion(self, genome: Genome, name: str = "individual", meta: dict | None = None) -> BasicMotion:
        """The Basic Motion of `genome` (sparse on `support`, S samples)."""
        return self._motion(name, self.offsets(genome), self._meta(genome, meta))

    def dense(self, genome: Genome, w: float = 1.0) -> np.ndarray:
        """(V, 3) float64 displacement of every vertex at weight w."""
        return self.motion(genome).dense(self.mesh.n_vertices, w)
