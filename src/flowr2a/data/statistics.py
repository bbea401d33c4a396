"""Statistics of a labeled split: how the vocabulary's rewards are distributed, how often and from which
horizon step each hard constraint is violated, per scene type, and what the pair draws' alpha does to the
score distribution of the drawn pairs."""

from __future__ import annotations

import numpy as np

from flowr2a.data.label_schema import BINARY, TERNARY, bits_at, decode, unpack_ego_area
from flowr2a.data.pair_draws import inverse_density_weights
from flowr2a.data.store import SplitStore
from flowr2a.sim.result import HARD_CONSTRAINTS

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


def group_statistics(split: SplitStore, scenes: np.ndarray, good_score: float) -> dict:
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
        "good_share": float(np.mean(values["pdm_score"] > good_score)),
        "human_pdm_score": float(decode("pdm_score", split.gather("human.pdm_score", scenes)).mean()),
    }
    return stats


def split_statistics(split: SplitStore, scenes: np.ndarray, good_score: float) -> dict:
    """`group_statistics` over `scenes` of the split, all together and per scene type."""
    types = np.char.decode(split.gather("scene_type", scenes))
    out = {"all": group_statistics(split, scenes, good_score)}
    for name in sorted(set(types)):
        out[name] = group_statistics(split, scenes[types == name], good_score)
    return out


def sampled_scores(
    split: SplitStore, scenes: np.ndarray, metric: str, alpha: float, eps: float, draws: int, seed: int
) -> np.ndarray:
    """Scores of `draws` inverse-density draws per scene (with replacement) -> (len(scenes) * draws,)."""
    rng = np.random.default_rng(seed)
    picked = []
    for scene in scenes:  # one scene at a time: (V,) rows, however large the split
        probabilities = inverse_density_weights(
            split.gather("vocab.density", np.array([scene]))[0], alpha, eps
        )
        scores = vocab_metric(split, metric, np.array([scene]))[0]  # (V,)
        picks = np.searchsorted(
            probabilities.cumsum(), rng.random(draws) * probabilities.sum()
        )  # inverse CDF
        picked.append(scores[np.minimum(picks, len(scores) - 1)])
    return np.concatenate(picked)


def spread_scenes(num_scenes: int, max_scenes: int | None) -> np.ndarray:
    """All scene indices, or `max_scenes` of them evenly spread (statistics of a paper-size split)."""
    if max_scenes is None or max_scenes >= num_scenes:
        return np.arange(num_scenes)
    return np.unique(np.linspace(0, num_scenes - 1, max_scenes).astype(np.int64))
