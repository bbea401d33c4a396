"""Confidence intervals with the trained model as the unit: the report's cells and the paper's claims (and,
with one seed, the conditioning-fidelity curves of one model over its test scenes).

**The unit of replication is a seed** (one trained model); the test scenes are crossed with it. A cell is
a (seeds, scenes) matrix whose columns are the same scenes for every seed, and its value the grand mean.
Under the two-way random-effects model (`variance_components`) the variance of that mean is

    Var = s_seed^2 / n + s_scene^2 / S + s_res^2 / (n S) = E[MS_seed] / (n S) + s_scene^2 / S,

estimated in two parts: the *seed part* MS_seed / (n S), with n - 1 degrees of freedom (it carries the seed
component and the residual share), and the *scene part* max(MS_scene - MS_res, 0) / (n S), with S - 1.
The 95 % CI is `mean +- t(df) * sqrt(Var)` with df = 1 / (share_seed / df_seed + share_scene / df_scene),
the parts' degrees of freedom averaged harmonically by their shares of the variance. So with 3 seeds a
seed-dominated cell is read against t with 2 df (4.30), not a normal quantile, and a scene-dominated one
against about 1.97. Why not Satterthwaite's df for the whole sum (squared shares): with 3 seeds it
undercovers (simulated 0.92 at Table 4's measured components), because a seed part estimated low by chance
also looks like fewer seeds' worth of variance and earns a smaller quantile; the share-weighted df keeps
simulated coverage within 0.94-0.97 at 3, 5 and 10 seeds, in the measured, seed-dominated and
scene-dominated settings (tests/test_statistics.py). The interval covers the configuration's population
mean over seeds and test scenes (another training, another test split of the same size); with one seed it
covers the test scenes only (that one model's mean), and says so (`seeds_vary`). Coverage is checked for 3
or more seeds a side; with 2 the seed part has 1 degree of freedom and no check vouches for it.

**A comparison** a - b of two cells on the same test scenes is computed two ways:

- *seed-paired*: the (seeds, scenes) matrix of per-seed differences a_i - b_i is itself a cell. Valid when
  the two sides were run with the same seed list: seed i fixes every random draw of both of its runs (the
  same model, for an inference-only change; the same initialisation, data order and pair draws, for two
  trainings), so the pairs are independent across seeds however strongly a_i and b_i are correlated.
- *independent*: the seed part is each side's MS_seed / (n S) (their degrees of freedom pooled by
  Welch-Satterthwaite), the scene part the component of the per-scene differences (their variance less each
  side's residual share). It assumes the sides independent, which runs of the same seeds need not be.

A claim's verdict uses the paired interval where the seed lists agree (it needs no assumption about their
correlation) and the independent one otherwise; both are printed. No interval here depends on a random
seed of the analysis: they are closed-form.

`probability_of_improvement` is P(a > b) + P(a = b) / 2 on a random test scene: for seed-paired sides, each
seed against its own pair (does the change help this model?); otherwise a random model of each side
(rliable's, the scenes as its tasks). The share of ties stands beside it: on zero-inflated scores many
cells tie, so it is not an effect size; the mean difference is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats
from statsmodels.stats.multitest import multipletests

from flowr2a.reports.variance_components import (
    residuals,
    scalar_or_array,
    scene_difference_variance,
    two_way,
    welch_satterthwaite,
)

CONFIDENCE = 0.95


@dataclass(frozen=True)
class Interval:
    """`mean` with its 95 % CI `mean +- t(df) * standard_error` (arrays over a stack of matrices)."""

    mean: float
    standard_error: float
    df: float
    # False: one seed (a side of one seed): the interval holds that model fixed, covering its test scenes
    # only (for a difference: that one model against the other side's population of models)
    seeds_vary: bool

    @property
    def half_width(self) -> float:
        return scalar_or_array(stats.t.ppf(0.5 + CONFIDENCE / 2, self.df) * self.standard_error)

    @property
    def low(self) -> float:
        return scalar_or_array(self.mean - self.half_width)

    @property
    def high(self) -> float:
        return scalar_or_array(self.mean + self.half_width)

    def p_above(self, null: float = 0.0) -> float:
        """One-sided p-value of H0: the true value <= null."""
        return scalar_or_array(stats.t.sf(self._t(null), self.df))

    def p_below(self, null: float = 0.0) -> float:
        """One-sided p-value of H0: the true value >= null."""
        return scalar_or_array(stats.t.cdf(self._t(null), self.df))

    def _t(self, null: float):
        gap = np.asarray(self.mean - null, dtype=np.float64)
        se = np.asarray(self.standard_error, dtype=np.float64)
        # A zero SE: the gap decides alone (no gap at all: a t of 0, neither side favoured).
        exact = np.where(gap > 0, np.inf, np.where(gap < 0, -np.inf, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(se > 0, gap / np.where(se > 0, se, 1.0), exact)


@dataclass(frozen=True)
class Part:
    """One part of a mean's variance with its degrees of freedom."""

    variance: float
    df: float


def interval_of(mean, seed: Part, scene: Part, seeds_vary: bool) -> Interval:
    """mean +- t(df) sqrt(seed + scene), df the share-weighted harmonic mean of the parts' (module docstring)."""
    parts = [(np.maximum(0.0, np.asarray(p.variance, dtype=np.float64)), p.df) for p in (seed, scene)]
    variance = parts[0][0] + parts[1][0]
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = sum(np.where(v > 0, v / np.where(variance > 0, variance, 1.0) / df, 0.0) for v, df in parts)
        df = np.where(inverse > 0, 1.0 / np.where(inverse > 0, inverse, 1.0), np.inf)
    return Interval(
        scalar_or_array(mean), scalar_or_array(np.sqrt(variance)), scalar_or_array(df), seeds_vary
    )


def cell_interval(matrix: np.ndarray) -> Interval:
    """The 95 % CI of a (..., seeds, scenes) matrix's grand mean (module docstring)."""
    anova = two_way(matrix)
    n, scenes = anova.seeds, anova.scenes
    if n < 2:  # one model: only its test scenes vary
        return interval_of(anova.mean, Part(0.0, 1.0), Part(anova.ms_scene / scenes, scenes - 1), False)
    seed = Part(anova.ms_seed / (n * scenes), n - 1)
    scene = Part(anova.scene_variance / scenes, scenes - 1)
    return interval_of(anova.mean, seed, scene, True)


def paired_interval(a: np.ndarray, b: np.ndarray) -> Interval:
    """a - b with the per-seed differences as the unit: seed i of a is paired with seed i of b."""
    a, b = _same_scenes(a, b)
    if a.shape != b.shape:
        raise ValueError(f"paired seeds need the same seeds on both sides; got {a.shape} and {b.shape}")
    return cell_interval(a - b)


def independent_interval(a: np.ndarray, b: np.ndarray) -> Interval:
    """a - b of two independent sets of models on the same scenes (module docstring)."""
    a, b = _same_scenes(a, b)
    scenes = a.shape[-1]
    seeded = [side for side in map(two_way, (a, b)) if side.seeds > 1]  # one seed: no seed term to estimate
    seed_terms = [(side.ms_seed / (side.seeds * scenes), side.seeds - 1) for side in seeded]
    seed = Part(sum(v for v, _ in seed_terms), welch_satterthwaite(seed_terms) if seed_terms else 1.0)
    scene = Part(scene_difference_variance(a, b) / scenes, scenes - 1)
    return interval_of(a.mean(axis=(-2, -1)) - b.mean(axis=(-2, -1)), seed, scene, len(seeded) == 2)


def _same_scenes(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim < 2 or a.ndim != b.ndim or a.shape[-1] != b.shape[-1] or a.shape[-1] < 2:
        raise ValueError(
            f"need two (seeds, scenes) matrices over the same (>= 2) scenes; got {a.shape} and {b.shape}"
        )
    return a, b


@dataclass(frozen=True)
class Difference:
    """A comparison of two cells on the same test scenes, `a - b`."""

    independent: Interval
    paired: Interval | None  # where both sides ran the same seed list
    p_improvement: float  # P(a > b) + P(a = b) / 2 (`probability_of_improvement`)
    ties: float  # the share of compared (scene, model pair) cells where a = b
    correlation: float | None  # of the two sides' seed x scene residuals, where seed-paired

    @property
    def seeds_paired(self) -> bool:
        return self.paired is not None

    @property
    def interval(self) -> Interval:
        """What a verdict uses: the paired interval where it is valid, else the independent one."""
        return self.paired or self.independent

    @property
    def mean(self) -> float:
        return self.interval.mean

    @property
    def low(self) -> float:
        return self.interval.low

    @property
    def high(self) -> float:
        return self.interval.high


def difference(a: np.ndarray, b: np.ndarray, seeds_paired: bool) -> Difference:
    """`a - b` of two (seeds, scenes) matrices over the same test scenes; `seeds_paired`: row i of both is
    the same seed (the caller checks the seed lists)."""
    a, b = _same_scenes(a, b)
    paired = paired_interval(a, b) if seeds_paired else None
    correlation = residual_correlation(a, b) if seeds_paired and len(a) > 1 else None
    wins, ties = improvement_shares(a, b, seeds_paired)
    return Difference(independent_interval(a, b), paired, wins + ties / 2, ties, correlation)


def residual_correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation of the seed x scene residuals of two seed-paired sides: how much of what seed i
    does to a scene it does on both sides (0 for independent models)."""
    ra, rb = residuals(a).ravel(), residuals(b).ravel()
    if ra.std() == 0 or rb.std() == 0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


def improvement_shares(a: np.ndarray, b: np.ndarray, seeds_paired: bool) -> tuple[float, float]:
    """(P(a > b), P(a = b)) on a random test scene: for seed-paired sides each seed against its own pair
    (does the change help this model?), otherwise every seed of a against every seed of b (rliable)."""
    if seeds_paired:
        return float(np.mean(a > b)), float(np.mean(a == b))
    a3, b3 = a[:, None, :], b[None, :, :]  # (n_a, 1, S), (1, n_b, S)
    return float(np.mean(a3 > b3)), float(np.mean(a3 == b3))


def probability_of_improvement(a: np.ndarray, b: np.ndarray, seeds_paired: bool = False) -> float:
    """P(a > b) + P(a = b) / 2 (`improvement_shares`)."""
    wins, ties = improvement_shares(np.asarray(a), np.asarray(b), seeds_paired)
    return wins + ties / 2


def holm(p_values: list[float], alpha: float = 1 - CONFIDENCE) -> list[float]:
    """Holm's step-down adjusted p-values over a family of tests (statsmodels): rejecting where the
    adjusted value is below `alpha` keeps the chance of any false rejection in the family at `alpha`."""
    if not p_values:
        return []
    return [float(p) for p in multipletests(p_values, alpha=alpha, method="holm")[1]]
