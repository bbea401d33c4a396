"""Bootstrap confidence intervals from per-scene values: the report's cells (`scene_metrics.npz` of each
run) and the conditioning-fidelity curves.

A cell's value is the mean over its seeds and the test scenes, held as a (seeds, scenes) matrix whose
columns are the same scenes for every seed. Its 95 % CI is a bootstrap that resamples the seeds and the
scenes independently (`scipy.stats.bootstrap` with two samples, not paired: seed indices and scene
indices), so that it holds both sources of noise: another seed and another test split of the same size.
Fixed seed, percentile intervals.

A comparison of two cells (`paired_difference`) is taken scene by scene on the same test scenes: its CI
resamples the scenes together for both sides, and its probability of improvement is rliable's, with the
test scenes as tasks and the seeds as runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

BOOTSTRAP_SEED = 0
BOOTSTRAP_RESAMPLES = 999


def _percentile_ci(samples: tuple, statistic, paired: bool) -> tuple[float, float]:
    """The 95 % percentile CI of `statistic(*samples)` by scipy's bootstrap, with the module's fixed seed."""
    result = stats.bootstrap(
        samples, statistic, vectorized=False, paired=paired, n_resamples=BOOTSTRAP_RESAMPLES,
        confidence_level=0.95, method="percentile", random_state=np.random.default_rng(BOOTSTRAP_SEED),
    )  # fmt: skip
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def scene_ci(per_scene: np.ndarray, statistic) -> tuple[float, float]:
    """95 % CI of `statistic(rows)` over the rows (scenes) of `per_scene`, resampled with every row whole
    (the columns of one scene stay paired)."""
    scenes = np.arange(len(per_scene))
    return _percentile_ci((scenes,), lambda idx: statistic(per_scene[idx.astype(int)]), paired=True)


def seed_scene_ci(matrix: np.ndarray) -> tuple[float, float]:
    """95 % CI of matrix.mean() for a (seeds, scenes) matrix, seeds and scenes resampled independently."""
    matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.ndim != 2 or min(matrix.shape) < 1:
        raise ValueError(f"need a (seeds, scenes) matrix; got shape {matrix.shape}")
    if matrix.shape[1] < 2 or np.ptp(matrix) == 0:
        return float(matrix.mean()), float(matrix.mean())  # nothing to resample
    seeds, scenes = np.arange(matrix.shape[0]), np.arange(matrix.shape[1])
    if len(seeds) > 1:
        samples, statistic = (seeds, scenes), lambda s, c: matrix[np.ix_(s.astype(int), c.astype(int))].mean()
    else:  # one seed: only the scenes vary
        samples, statistic = (scenes,), lambda c: matrix[:, c.astype(int)].mean()
    return _percentile_ci(samples, statistic, paired=False)


@dataclass(frozen=True)
class Difference:
    """A paired comparison of two cells on the same test scenes, `a - b`."""

    mean: float
    low: float  # its 95 % CI
    high: float
    p_improvement: float  # P(a > b) on a random test scene, ties half (`probability_of_improvement`)
    seeds_paired: bool  # the same models on both sides (inference-only change): seeds resampled together


def paired_difference(a: np.ndarray, b: np.ndarray, seeds_paired: bool) -> Difference:
    """`a - b` of two (seeds, scenes) matrices whose columns are the same test scenes.

    The scenes are always resampled together (each difference is taken on one scene). With `seeds_paired`
    (seed i is the same trained model on both sides) the seeds are resampled together too, so the CI is
    that of the (seeds, scenes) matrix `a - b`; otherwise the two sides' seeds are resampled independently:
    their models differ and a seed index pairs nothing."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(
            f"need two (seeds, scenes) matrices over the same scenes; got {a.shape} and {b.shape}"
        )
    if seeds_paired and a.shape != b.shape:
        raise ValueError(f"paired seeds need the same seeds on both sides; got {a.shape} and {b.shape}")
    mean = float(a.mean() - b.mean())
    if seeds_paired:
        low, high = seed_scene_ci(a - b)
    else:
        low, high = _unpaired_seed_ci(a, b)
    return Difference(mean, low, high, probability_of_improvement(a, b, seeds_paired), seeds_paired)


def _unpaired_seed_ci(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """95 % CI of a.mean() - b.mean(): a's seeds, b's seeds and the shared scenes resampled independently
    (a side of one seed is not resampled: there is nothing to draw from)."""
    if a.shape[1] < 2 or (np.ptp(a) == 0 and np.ptp(b) == 0):
        return float(a.mean() - b.mean()), float(a.mean() - b.mean())
    resampled = [side for side in (a, b) if len(side) > 1]

    def statistic(*indices):
        columns = indices[-1].astype(int)
        seeds = iter(indices[:-1])
        rows = [next(seeds).astype(int) if len(side) > 1 else [0] for side in (a, b)]
        return a[np.ix_(rows[0], columns)].mean() - b[np.ix_(rows[1], columns)].mean()

    samples = (*(np.arange(len(side)) for side in resampled), np.arange(a.shape[1]))
    return _percentile_ci(samples, statistic, paired=False)


def probability_of_improvement(a: np.ndarray, b: np.ndarray, seeds_paired: bool = False) -> float:
    """P(a > b) + P(a = b) / 2 on a random test scene: rliable's probability of improvement with the test
    scenes as its tasks and the seeds as runs (each scene's Mann-Whitney U over its seeds, / n m); with
    `seeds_paired`, each seed is compared with its own model on the other side only."""
    if seeds_paired:
        return float(np.mean((a > b) + 0.5 * (a == b)))
    u = stats.mannwhitneyu(a, b, axis=0, method="asymptotic").statistic  # (scenes,)
    return float(np.mean(u) / (len(a) * len(b)))


def scenes_for_half_width(a: np.ndarray, b: np.ndarray, target: float) -> tuple[float, int]:
    """The power estimate of a comparison's test split: (the CI half-width of the seed-averaged per-scene
    difference `a - b` over the scenes alone, the scenes that bring it to `target`), the half-width taken
    to shrink as 1 / sqrt(scenes). It leaves the seeds out: no test split makes another seed agree."""
    per_scene = np.asarray(a, dtype=np.float64).mean(0) - np.asarray(b, dtype=np.float64).mean(0)  # (S,)
    low, high = scene_ci(per_scene[:, None], lambda rows: rows.mean())
    half = (high - low) / 2
    return half, int(np.ceil(len(per_scene) * (half / target) ** 2))
