"""A surrogate of the user's ratings, so that a person is shown fewer, better individuals.

Interactive evolution is limited by the person's fatigue (Takagi 2001, "Interactive
evolutionary computation"): every individual shown costs attention. The paper's
animators needed ≈36 individuals per Basic Motion. A surrogate model learns, from the
ratings the user has given so far, which genomes the user likes; each operation then
makes ``candidates`` children internally (cheap: genomes only, no motion, no picture)
and only the one the model expects to be liked best is shown. Only shown individuals
count.

**Model (a choice; the paper has none).** Gaussian-process regression of
y = logit(1 − rating) = log((1 − r)/r) on the genome vector ``space.vector(g)`` (D,)
— for the perceptual user's rating r = s_rest/(s_rest + s) this is log(s/s_rest), the
log of how far off the individual looks, a smooth bowl around the target in gene space.
Genes are standardised by the spread of the rated genomes (genes that never varied are
left out); the kernel is a squared exponential of length scale ``scale`` × the median
distance between rated genomes (a fixed rule, no hyper-parameter fit: with 10–60 noisy
ratings a fit over-reads the noise), plus a noise term ``noise`` × var(y). A candidate is
chosen by the lower confidence bound μ − ``beta``·σ (the one most likely to look better,
with some credit for the unknown). Below ``min_ratings`` ratings it is not ``ready`` and the
user sees its operators' children unscreened. All of it is deterministic: no randomness.
"""

from __future__ import annotations

import numpy as np

from .errors import EvolutionError

__all__ = ["Surrogate"]


class Surrogate:
    """GP regression of the user's ratings on genome vectors; screens candidate children.

    candidates  : children made internally per shown individual
    min_ratings : ratings needed before it screens
    beta        : weight of the predictive sd in the lower confidence bound
    scale       : length scale as a multiple of the median distance between rated genomes
    noise       : observation noise variance as a fraction of the ratings' variance
    """

    def __init__(self, candidates: int = 16, *, min_ratings: int = 6, beta: float = 1.0, scale: float = 0.7,
                 noise: float = 0.05, rating_eps: float = 1e-6):
        if int(candidates) < 1:
            raise EvolutionError(f"surrogate: candidates must be >= 1, got {candidates}")
        if not (scale > 0 and noise > 0 and beta >= 0):
            raise EvolutionError(f"surrogate: need scale > 0, noise > 0, beta >= 0 (got {scale}, {noise}, {beta})")
        self.candidates = int(candidates)
        self.min_ratings = int(min_ratings)
        self.beta, self.scale, self.noise = float(beta), float(scale), float(noise)
        self._eps = rating_eps
        self._x: list[np.ndarray] = []
        self._y: list[float] = []
        self._fit = None

    @property
    def ready(self) -> bool:
        return len(self._y) >= max(self.min_ratings, 2)

    def observe(self, vector: np.ndarray, rating: float) -> None:
        """Add one rated genome: vector (D,) float, rating in (0, 1) (higher: liked more)."""
        v = np.asarray(vector, np.float64).reshape(-1)
        if self._x and v.shape != self._x[0].shape:
            raise EvolutionError(f"surrogate: genome vectors must all have {self._x[0].shape[0]} genes, got {v.shape[0]}")
        r = float(np.clip(rating, self._eps, 1.0 - self._eps))
        self._x.append(v)
        self._y.append(float(np.log((1.0 - r) / r)))
        self._fit = None

    def _model(self):
        if self._fit is None:
            X = np.stack(self._x)
            y = np.asarray(self._y)
            mean, spread = X.mean(axis=0), X.std(axis=0)
            live = spread > 1e-12 * max(float(spread.max()), 1e-300)
            if live.any():  # a gene that barely varied must not dominate the distances
                spread = np.maximum(spread, 0.25 * float(np.median(spread[live])))
            Z = (X[:, live] - mean[live]) / spread[live]
            d2 = ((Z[:, None] - Z[None]) ** 2).sum(-1)
            off = d2[np.triu_indices(len(y), 1)]
            med = float(np.sqrt(np.median(off))) if off.size and np.median(off) > 0 else 1.0
            ell2 = (self.scale * med) ** 2
            mu0 = float(y.mean())
            var = max(float(y.var()), 1e-6)
            K = var * np.exp(-0.5 * d2 / ell2) + self.noise * var * np.eye(len(y))
            L = np.linalg.cholesky(K)
            alpha = np.linalg.solve(L.T, np.linalg.solve(L, y - mu0))
            self._fit = (mean, spread, live, Z, ell2, mu0, var, L, alpha)
        return self._fit

    def predict(self, vectors) -> tuple[np.ndarray, np.ndarray]:
        """(mean (C,), sd (C,)) of y = log((1 − r)/r) for genome vectors (C, D): lower is liked more."""
        mean, spread, live, Z, ell2, mu0, var, L, alpha = self._model()
        V = np.atleast_2d(np.asarray(vectors, np.float64))
        Zc = (V[:, live] - mean[live]) / spread[live]
        d2 = ((Zc[:, None] - Z[None]) ** 2).sum(-1)
        k = var * np.exp(-0.5 * d2 / ell2)  # (C, N)
        mu = mu0 + k @ alpha
        w = np.linalg.solve(L, k.T)
        sd = np.sqrt(np.maximum(var - (w * w).sum(axis=0), 0.0))
        return mu, sd

    def choose(self, vectors) -> int:
        """The index of the candidate (C, D) with the lowest μ − β·σ (ties: the first)."""
        mu, sd = self.predict(vectors)
        return int(np.argmin(mu - self.beta * sd))
