"""Per-scene density of the vocabulary's scores, stored at labeling time so that the rebalancing strength
alpha (a searched, training-time knob) is applied only when pairs are drawn (`pair_draws.py`)."""

from __future__ import annotations

import numpy as np
from scipy.stats import gaussian_kde

from flowr2a.data.config import DensityConfig


def score_density(scores: np.ndarray, cfg: DensityConfig) -> np.ndarray:
    """p(s_i) of a 1-D Gaussian KDE fitted on the (V,) scores, evaluated at each of them -> (V,) float32.

    A scene whose scores are all equal has no spread to fit a bandwidth on (scipy raises on the singular
    covariance); its density is the same for every entry, so any alpha gives uniform sampling, as it should.
    """
    scores = np.asarray(scores, dtype=np.float64)
    if np.ptp(scores) == 0:
        return np.ones(len(scores), dtype=np.float32)
    kde = gaussian_kde(scores, bw_method=cfg.bandwidth)
    # Evaluating each distinct score once gives the same numbers faster: most entries share a score
    # (about 2/3 of a vocabulary often scores exactly 0).
    distinct, inverse = np.unique(scores, return_inverse=True)
    return kde(distinct)[inverse].astype(np.float32)
