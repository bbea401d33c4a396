"""Two-way crossed random effects of a (seeds, scenes) matrix: how much of a cell's spread is the trained
model (the seed), how much the test scene, and how much is left.

Every report value is a matrix y (n seeds, S scenes) whose columns are the same test scenes for every seed.
Its model is

    y_ij = mu + a_i + b_j + e_ij,    a_i ~ N(0, s_seed^2),  b_j ~ N(0, s_scene^2),  e_ij ~ N(0, s_residual^2),

the seed (one trained model) and the scene crossed, each drawn from its population. The design is
balanced (every seed scores every scene), so the ANOVA mean squares give the components in closed form
(the method of moments; REML gives the same values whenever none is truncated):

    E[MS_seed] = s_res^2 + S s_seed^2      (n - 1 df)
    E[MS_scene] = s_res^2 + n s_scene^2    (S - 1 df)
    E[MS_res] = s_res^2                    ((n - 1)(S - 1) df)

A component estimated below 0 is reported as 0. Every function takes a stack of matrices too
(`(..., seeds, scenes)`, as the coverage simulations pass them); what the intervals make of the components
is in `statistics`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class TwoWay:
    """The ANOVA of one (seeds, scenes) matrix (arrays over a stack of them)."""

    seeds: int  # n
    scenes: int  # S
    mean: float | np.ndarray
    ms_seed: float | np.ndarray  # nan with one seed
    ms_scene: float | np.ndarray
    ms_residual: float | np.ndarray  # nan with one seed

    @property
    def seed_variance(self) -> float | np.ndarray:
        """s_seed^2, truncated at 0; nan with one seed (not estimable)."""
        return scalar_or_array(np.maximum(0.0, (self.ms_seed - self.ms_residual) / self.scenes))

    @property
    def scene_variance(self) -> float | np.ndarray:
        """s_scene^2, truncated at 0. With one seed the scene and residual terms cannot be told apart, and
        this is their sum."""
        if self.seeds < 2:
            return self.ms_scene
        return scalar_or_array(np.maximum(0.0, (self.ms_scene - self.ms_residual) / self.seeds))

    @property
    def residual_variance(self) -> float | np.ndarray:
        return self.ms_residual

    def seed_variance_interval(self, confidence: float = 0.95) -> tuple[float, float]:
        """A CI of s_seed^2 (one matrix): E[MS_seed] = s_res^2 + S s_seed^2 from the chi-square of MS_seed's
        n - 1 degrees of freedom, less MS_res (taken as known: it has (n - 1)(S - 1)). With 3 seeds E[MS_seed]'s
        interval spans a factor of about 150."""
        df, tail = self.seeds - 1, (1 - confidence) / 2
        bounds = (df * self.ms_seed / stats.chi2.ppf(q, df) for q in (1 - tail, tail))  # of E[MS_seed]
        low, high = (max(0.0, (bound - self.ms_residual) / self.scenes) for bound in bounds)
        return low, high


def two_way(matrix: np.ndarray) -> TwoWay:
    """The mean squares of a (..., seeds, scenes) matrix."""
    y = np.asarray(matrix, dtype=np.float64)
    if y.ndim < 2 or y.shape[-2] < 1 or y.shape[-1] < 2:
        raise ValueError(f"need a (seeds, scenes) matrix with at least 2 scenes; got shape {y.shape}")
    if not np.isfinite(y).all():
        raise ValueError(
            f"a (seeds, scenes) matrix holds {np.size(y) - np.isfinite(y).sum()} non-finite values"
        )
    n, s = y.shape[-2:]
    grand = y.mean(axis=(-2, -1))  # (...)
    seed_means, scene_means = y.mean(axis=-1), y.mean(axis=-2)  # (..., n), (..., S)
    ms_scene = n * np.sum((scene_means - grand[..., None]) ** 2, axis=-1) / (s - 1)
    if n < 2:
        nan = np.full_like(grand, np.nan)
        return TwoWay(
            n,
            s,
            scalar_or_array(grand),
            scalar_or_array(nan),
            scalar_or_array(ms_scene),
            scalar_or_array(nan),
        )
    ms_seed = s * np.sum((seed_means - grand[..., None]) ** 2, axis=-1) / (n - 1)
    ms_residual = np.sum(residuals(y) ** 2, axis=(-2, -1)) / ((n - 1) * (s - 1))
    return TwoWay(
        n,
        s,
        scalar_or_array(grand),
        scalar_or_array(ms_seed),
        scalar_or_array(ms_scene),
        scalar_or_array(ms_residual),
    )


def scene_difference_variance(a: np.ndarray, b: np.ndarray) -> float | np.ndarray:
    """The scene component of a - b for two independent sets of models on the same scenes: the variance
    over scenes of the per-scene differences of the seed means, less each side's residual share
    MS_res / n (E[var_j(a.j - b.j)] = s^2_scene(a - b) + s^2_res,a / n_a + s^2_res,b / n_b); a side of one
    seed keeps its residual in (it cannot be told apart from its scene term). May come out below 0."""
    per_scene = np.asarray(a).mean(axis=-2) - np.asarray(b).mean(axis=-2)  # (..., S)
    shares = [side.ms_residual / side.seeds for side in map(two_way, (a, b)) if side.seeds > 1]
    return scalar_or_array(np.var(per_scene, axis=-1, ddof=1) - sum(shares))


def residuals(matrix: np.ndarray) -> np.ndarray:
    """The seed x scene interaction of a (..., seeds, scenes) matrix: y - seed mean - scene mean + grand."""
    y = np.asarray(matrix, dtype=np.float64)
    grand = y.mean(axis=(-2, -1), keepdims=True)
    return y - y.mean(axis=-1, keepdims=True) - y.mean(axis=-2, keepdims=True) + grand


def welch_satterthwaite(terms: list[tuple]) -> float | np.ndarray:
    """Degrees of freedom of a sum of mean-square terms (value, df): (sum v)^2 / sum(v^2 / df)."""
    total = sum(v for v, _ in terms)
    spread = sum(np.asarray(v) ** 2 / df for v, df in terms)
    with np.errstate(divide="ignore", invalid="ignore"):
        return scalar_or_array(np.where(spread > 0, total**2 / np.where(spread > 0, spread, 1.0), np.inf))


def scalar_or_array(value):
    """A 0-d array as a float (one matrix), an array as it is (a stack)."""
    value = np.asarray(value, dtype=np.float64)
    return float(value) if value.ndim == 0 else value
