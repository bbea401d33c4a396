"""The inverse-density pair draws and the per-scene score density, against their definitions."""

import numpy as np
import pytest
import torch
from scipy.stats import gaussian_kde

from flowr2a.data.config import DensityConfig, PairDrawsConfig
from flowr2a.data.density import score_density
from flowr2a.data.pair_draws import draw_pairs, inverse_density_weights


def skewed_scores(rng, v=2000):
    """Mostly zeros and low scores, few high ones: the shape of a vocabulary's PDM scores in a scene."""
    return np.concatenate(
        [np.zeros(v // 2), rng.beta(1, 6, v // 2 - v // 10), rng.uniform(0.85, 1.0, v // 10)]
    )


def test_density_is_the_scipy_kde_at_each_score():
    scores = skewed_scores(np.random.default_rng(0))
    expected = gaussian_kde(scores, bw_method="scott")(scores)
    np.testing.assert_allclose(score_density(scores, DensityConfig()), expected, rtol=1e-6)


def test_density_of_constant_scores_is_uniform():
    density = score_density(np.zeros(64), DensityConfig())
    assert np.all(density == density[0]) and density.dtype == np.float32


def test_alpha_zero_is_uniform_over_trajectories():
    density = score_density(skewed_scores(np.random.default_rng(1)), DensityConfig())
    weights = inverse_density_weights(density, alpha=0.0, eps=1e-3)
    np.testing.assert_allclose(weights, np.full(len(density), 1 / len(density)))


def test_alpha_one_is_inverse_density_and_uniform_over_score_bins():
    rng = np.random.default_rng(2)
    # Skewed, with support on all of [0, 1].
    scores = np.concatenate([rng.beta(1, 8, 1400), rng.uniform(0, 1, 600)])
    density = score_density(scores, DensityConfig())
    eps = 1e-3
    weights = inverse_density_weights(density, alpha=1.0, eps=eps)
    inverse = 1 / (density.astype(np.float64) + eps)
    expected = inverse / inverse.sum()
    np.testing.assert_allclose(weights, expected, rtol=1e-9)
    # Mass per score bin: skewed at alpha 0 (most of it below 0.2), close to flat at alpha 1.
    bins = np.linspace(0, 1, 6)
    mass = lambda w: np.histogram(scores, bins=bins, weights=w)[0]
    uniform = mass(inverse_density_weights(density, 0.0, eps))
    balanced = mass(weights)
    assert uniform.max() / uniform.min() > 5
    assert balanced.max() / balanced.min() < 1.5
    partial = mass(inverse_density_weights(density, 0.6, eps))
    assert balanced.max() / balanced.min() < partial.max() / partial.min() < uniform.max() / uniform.min()


def test_draws_are_separate_distinct_and_follow_the_weights():
    rng = np.random.default_rng(3)
    density = np.stack(
        [score_density(skewed_scores(rng, 400), DensityConfig()) for _ in range(3)]
    )  # (3, 400)
    torch.manual_seed(0)
    decoder, selector = draw_pairs(density, PairDrawsConfig(decoder_draws=20, selector_draws=7))
    assert decoder.shape == (3, 20) and selector.shape == (3, 7)
    assert all(len(set(row)) == len(row) for row in decoder)  # without replacement
    # Frequencies over many draws match the probabilities (with replacement to keep them independent).
    cfg = PairDrawsConfig(alpha=1.0, decoder_draws=4000, selector_draws=0, replacement=True)
    counts = np.bincount(draw_pairs(density[:1], cfg)[0][0], minlength=400)
    expected = inverse_density_weights(density[0], 1.0, cfg.eps) * 4000
    low, high = expected < np.median(expected), expected >= np.median(expected)
    assert abs(counts[low].sum() - expected[low].sum()) < 4 * np.sqrt(expected[low].sum())
    assert abs(counts[high].sum() - expected[high].sum()) < 4 * np.sqrt(expected[high].sum())


def test_too_many_draws_without_replacement_is_an_error():
    with pytest.raises(ValueError, match="decoder_draws=30 exceeds the vocabulary's 16"):
        draw_pairs(np.ones((1, 16)), PairDrawsConfig(decoder_draws=30))


@pytest.mark.parametrize(
    "kwargs, message",
    [({"alpha": 1.5}, "alpha=1.5"), ({"eps": 0.0}, "eps=0.0"), ({"selector_draws": -1}, "selector_draws=-1")],
)
def test_bad_pair_draws_config(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PairDrawsConfig(**kwargs)
