"""Bootstrap confidence intervals from per-scene values: the report's cells (`scene_metrics.npz` of each
run) and the conditioning-fidelity curves.

A cell's value is the mean over its seeds and the test scenes, held as a (seeds, scenes) matrix whose
columns are the same scenes for every seed. Its 95 % CI is a bootstrap that resamples the seeds and the
scenes independently (`scipy.stats.bootstrap` with two samples, not paired: seed indices and scene
indices), so that it holds both sources of noise: another seed and another test split of the same size.
Fixed seed, percentile intervals.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

BOOTSTRAP_SEED = 0
BOOTSTRAP_RESAMPLES = 999


def scene_ci(per_scene: np.ndarray, statistic) -> tuple[float, float]:
    """95 % CI of `statistic(rows)` over the rows (scenes) of `per_scene`, resampled with every row whole
    (the columns of one scene stay paired)."""
    scenes = np.arange(len(per_scene))
    result = stats.bootstrap(
        (scenes,), lambda idx: statistic(per_scene[idx.astype(int)]), vectorized=False, paired=True,
        n_resamples=BOOTSTRAP_RESAMPLES, confidence_level=0.95, method="percentile",
        random_state=np.random.default_rng(BOOTSTRAP_SEED),
    )  # fmt: skip
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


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
    result = stats.bootstrap(
        samples,
        statistic,
        vectorized=False,
        paired=False,
        n_resamples=BOOTSTRAP_RESAMPLES,
        confidence_level=0.95,
        method="percentile",
        random_state=np.random.default_rng(BOOTSTRAP_SEED),
    )
    return float(result.confidence_interval.low), float(result.confidence_interval.high)
