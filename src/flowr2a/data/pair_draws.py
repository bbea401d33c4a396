"""Inverse-density draws of (a, r) pairs (paper, "Trajectory Sampling"):

    w_i  ~  1 / (p(s_i) + eps)^alpha

with p the per-scene KDE density of the vocabulary's scores, stored by the labeling. alpha = 0 gives
uniform sampling over trajectories; alpha = 1 cancels the density, i.e. uniform over score bins. alpha is
applied here, when pairs are drawn, so that searching it needs no relabeling.
"""

from __future__ import annotations

import numpy as np
import torch

from flowr2a.data.config import PairDrawsConfig


def inverse_density_weights(density: np.ndarray, alpha: float, eps: float) -> np.ndarray:
    """(..., V) densities -> (..., V) sampling probabilities (each row sums to 1)."""
    density = np.asarray(density, dtype=np.float64)
    weights = (density + eps) ** -alpha  # (..., V)
    return weights / weights.sum(axis=-1, keepdims=True)


def draw_pairs(
    density: np.ndarray, cfg: PairDrawsConfig, generator: torch.Generator | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Vocabulary indices for the decoder (B, decoder_draws) and, separately, the selector (B, selector_draws).

    Uses torch's random stream, so DataLoader workers (seeded per worker and epoch) draw anew every epoch
    and `lightning.seed_everything` makes a run reproducible.
    """
    probabilities = torch.from_numpy(inverse_density_weights(density, cfg.alpha, cfg.eps))  # (B, V)
    num_vocab = probabilities.shape[-1]
    for name in ("decoder_draws", "selector_draws"):
        if not cfg.replacement and getattr(cfg, name) > num_vocab:
            raise ValueError(
                f"pair_draws.{name}={getattr(cfg, name)} exceeds the vocabulary's {num_vocab} entries "
                "(draws without replacement); lower it or set pair_draws.replacement=true"
            )
    return _multinomial(probabilities, cfg.decoder_draws, cfg, generator), _multinomial(
        probabilities, cfg.selector_draws, cfg, generator
    )


def _multinomial(probabilities: torch.Tensor, n: int, cfg: PairDrawsConfig, generator) -> np.ndarray:
    if n == 0:  # torch refuses zero samples; a disabled draw is an empty (B, 0) array
        return np.zeros((probabilities.shape[0], 0), dtype=np.int64)
    return torch.multinomial(probabilities, n, cfg.replacement, generator=generator).numpy()
