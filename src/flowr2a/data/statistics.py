"""Statistics of a labeled split: how the vocabulary's rewards are distributed, how often and from which
horizon step each hard constraint is violated, per scene type, and what the sampler's alpha does to the
score distribution of the drawn pairs."""

from __future__ import annotations

import numpy as np

from flowr2a.data.label_schema import BINARY, TERNARY, bits_at, decode, unpack_ego_area
from flowr2a.data.sampler import inverse_density_weights
from flowr2a.data.store import SplitStore

HARD_CONSTRAINTS = ("nc", "dac", "ddc", "tlc", "ttc")  # the multiplicative gates of EPDMS
DISTRIBUTION_METRICS = ("nc", "dac", "ddc", "tlc", "ttc", "lk", "hc", "ep", "ep_safe", "pdms", "pdm_score")


def vocab_metric(split: SplitStore, metric: str, scenes: np.ndarray) -> np.ndarray:
    """Decoded (len(scenes), V) labels of every vocabulary entry."""
    stored = split.gather(f"vocab.{metric}", scenes)
    if metric in BINARY:
        entries = np.arange(split.shards[0].arrays["vocab.density"].shape[1])
        return bits_at(stored[:, entries >> 3], entries[None]).astype(np.float32)  # (S, V)
    return decode(metric, stored)


def violation_onsets(split: SplitStore, scenes: np.ndarray) -> dict[str, np.ndarray]:
    """Per (scene, entry) the first violating simulation step (0.1 s; -1: none): NC from the first at-fault
    collision, TTC from the first v2 violation, DAC from the first non-drivable ego-area flag (0.5 s grid)."""
    area = unpack_ego_area(split.gather("vocab.ego_area", scenes))  # (S, V, 8, 2)
    off_road = area[..., 0]  # (S, V, 8)
    dac_step = np.where(off_road.any(-1), 5 * (off_road.argmax(-1) + 1), -1)
    return {
        "nc": split.gather("vocab.collision_step", scenes).astype(np.int64),
        "ttc": split.gather("vocab.ttc_step", scenes).astype(np.int64),
        "dac": dac_step,
    }


def metric_summary(values: np.ndarray, metric: str) -> dict:
    values = values.ravel()
    if metric in BINARY or metric in TERNARY:
        levels = (0.0, 1.0) if metric in BINARY else (0.0, 0.5, 1.0)
        return {f"share_{level:g}": float(np.mean(values == level)) for level in levels}
    quantiles = np.percentile(values, [10, 25, 50, 75, 90])
    return {
        "mean": float(values.mean()),
        **{f"p{q}": float(v) for q, v in zip((10, 25, 50, 75, 90), quantiles)},
    }


def group_statistics(split: SplitStore, scenes: np.ndarray) -> dict:
    """Distributions, violation shares and onset quartiles over the (scene, entry) pairs of `scenes`."""
    values = {m: vocab_metric(split, m, scenes) for m in DISTRIBUTION_METRICS}
    violating = {m: values[m] < 1 for m in HARD_CONSTRAINTS}
    any_hard = np.logical_or.reduce(list(violating.values()))
    onsets = violation_onsets(split, scenes)
    stats = {
        "scenes": len(scenes),
        "distributions": {m: metric_summary(values[m], m) for m in DISTRIBUTION_METRICS},
        "violation_share": {
            **{m: float(v.mean()) for m, v in violating.items()},
            "any": float(any_hard.mean()),
        },
        "onset_step_quartiles": {
            m: np.percentile(s[s >= 0], [25, 50, 75]).tolist() if (s >= 0).any() else None
            for m, s in onsets.items()
        },
        "entries_with_pdm_score_above_0.8": float(np.mean(values["pdm_score"] > 0.8)),
        "human_pdm_score": float(decode("pdm_score", split.gather("human.pdm_score", scenes)).mean()),
    }
    return stats


def split_statistics(split: SplitStore) -> dict:
    """`group_statistics` for the whole split and for each scene type."""
    types = np.char.decode(split.column("scene_type"))
    out = {"all": group_statistics(split, np.arange(len(split)))}
    for name in sorted(set(types)):
        out[name] = group_statistics(split, np.flatnonzero(types == name))
    return out


def sampled_scores(
    split: SplitStore, metric: str, alpha: float, eps: float, draws: int, seed: int
) -> np.ndarray:
    """Scores of `draws` inverse-density draws per scene (with replacement), all scenes -> (N * draws,)."""
    rng = np.random.default_rng(seed)
    scenes = np.arange(len(split))
    probabilities = inverse_density_weights(split.gather("vocab.density", scenes), alpha, eps)  # (N, V)
    scores = vocab_metric(split, metric, scenes)  # (N, V)
    cumulative = probabilities.cumsum(axis=1)
    picks = (cumulative[:, None, :] < rng.random((len(scenes), draws, 1))).sum(-1)  # (N, draws) inverse CDF
    picks = np.minimum(picks, scores.shape[1] - 1)
    return np.take_along_axis(scores, picks, axis=1).ravel()
