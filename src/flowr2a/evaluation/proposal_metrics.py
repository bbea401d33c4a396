"""Metrics of one planner output per scene, simulated by our scorer as NAVSIM's official evaluation does
(EP normalised pairwise against the reference plan, the human filter on), and their means over scenes.

Per scene the planner gives N proposals (in the order it generated them) and the selector's score of each.
- `selected@k`: the selector's pick among the first k proposals (the paper's Table 3 columns 1, 4, all);
  k = N is the planner's actual output (Tables 1 and 2).
- `proposals`: mean and std over all N proposals (how on-distribution every sample is), and `oracle`: the
  best of all N by the metric itself (an upper bound on selection).
- `selector`: how well the pick among all N ranks by PDMS: `pick_is_best` (1 if no proposal scores a higher
  PDMS than the pick) and `pick_rank` (the share of proposals whose PDMS is below the pick's, ties counted
  half: 0.5 is a random pick's expectation, 1 the best).
EC needs the previous frame's plan; the evaluation scores frames independently, so EC is undefined and EPDMS
drops its term (denominator 14), as the scorer documents.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowr2a.data.config import SPLITS
from flowr2a.sim.config import ScorerConfig
from flowr2a.sim.result import ScoreResult
from flowr2a.sim.scorer import score
from flowr2a.world.scene import Scene

# Columns of the paper's Table 1 (v1) and Table 2 (v2) for the selected trajectory.
V1_COLUMNS = ("nc_v1", "dac", "ttc_v1", "c", "ep_v1", "pdms")
V2_COLUMNS = ("nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "epdms")
QUALITY_METRICS = ("pdms", "epdms", "ep", "ttc")  # Table 3: per proposal count, and mean / std over all


@dataclass(frozen=True)
class EvaluationConfig:
    split: str = "test"
    # The test split's first scenes, whole logs of world.log.frames_per_log (`num_test_logs` checks the
    # multiple): an inference knob, so a larger test split re-evaluates a trained model, never retrains it.
    test_scenes: int = 200
    batch_size: int = 16  # scenes planned per batch
    proposal_counts: tuple[int, ...] = (1, 4)  # selection among the first k proposals, besides all of them
    latency_scenes: int = 8  # one-scene batches timed per component (Table 7); 0: no latency record

    def __post_init__(self):
        if self.split not in SPLITS or self.batch_size < 1:
            raise ValueError(
                f"evaluation.split={self.split!r} (allowed: {list(SPLITS)}), "
                f"evaluation.batch_size={self.batch_size} (>= 1)"
            )
        if self.test_scenes < 1:
            raise ValueError(f"evaluation.test_scenes={self.test_scenes} must be >= 1")
        if any(k < 1 for k in self.proposal_counts):
            raise ValueError(f"evaluation.proposal_counts={list(self.proposal_counts)}: each must be >= 1")
        if self.latency_scenes < 0:
            raise ValueError(f"evaluation.latency_scenes={self.latency_scenes} must be >= 0")

    @property
    def one_pass(self) -> tuple:
        """What points evaluated in one pass over a split share: the scenes they read (the split, and for
        the test split its size: each size is a store of its own) and the batches they read them in."""
        return self.split, self.test_scenes if self.split == "test" else None, self.batch_size


def scene_metrics(
    scene: Scene,
    proposals: np.ndarray,
    selector_scores: np.ndarray,
    cfg: EvaluationConfig,
    scorer: ScorerConfig | None = None,
) -> dict[str, float]:
    """Flat metrics of one scene: `selected@<k>/<metric>`, `proposals/<metric>_mean|_std`, `oracle/<metric>`."""
    proposals = np.asarray(proposals, dtype=np.float64)  # (N, 8 | 40, 3) ego frame
    selector_scores = np.asarray(selector_scores, dtype=np.float64)  # (N,)
    if proposals.ndim != 3 or len(proposals) != len(selector_scores) or len(proposals) == 0:
        raise ValueError(
            f"proposals {proposals.shape} and selector_scores {selector_scores.shape} must be (N, T, 3) and (N,)"
        )
    return selection_metrics(score(scene, proposals, scorer or ScorerConfig()), selector_scores, cfg)


def selection_metrics(
    result: ScoreResult, selector_scores: np.ndarray, cfg: EvaluationConfig
) -> dict[str, float]:
    """`scene_metrics` of proposals already scored (`result` holds exactly the N proposals)."""
    if len(result) != len(selector_scores):
        raise ValueError(f"{len(result)} scored proposals but {len(selector_scores)} selector scores")
    n = len(result)
    out = {}
    for k in sorted({min(k, n) for k in cfg.proposal_counts} | {n}):
        pick = int(np.argmax(selector_scores[:k]))
        label = "all" if k == n else str(k)
        out.update({f"selected@{label}/{m}": value for m, value in metrics_of_scored(result, pick).items()})
    for m in QUALITY_METRICS:
        values = getattr(result, m)
        out[f"proposals/{m}_mean"] = float(values.mean())
        out[f"proposals/{m}_std"] = float(values.std())
        out[f"oracle/{m}"] = float(values.max())
    out["proposals/count"] = float(n)  # selected@k exists for k < N only; with k >= N it is selected@all
    return out | selector_ranking(result.pdms, int(np.argmax(selector_scores)))


def selector_ranking(pdms: np.ndarray, pick: int) -> dict[str, float]:
    """`selector/pick_is_best` and `selector/pick_rank` of the pick among all N proposals (module docstring)."""
    picked = pdms[pick]
    below, ties = float(np.sum(pdms < picked)), float(np.sum(pdms == picked) - 1)
    rank = (below + 0.5 * ties) / (len(pdms) - 1) if len(pdms) > 1 else 1.0
    return {"selector/pick_is_best": float(picked >= pdms.max()), "selector/pick_rank": rank}


def metrics_of_scored(result: ScoreResult, index: int) -> dict[str, float]:
    """The Table 1 / 2 columns (and Table 3's) of trajectory `index` of a scored set."""
    return {
        m: float(getattr(result, m)[index]) for m in dict.fromkeys(V1_COLUMNS + V2_COLUMNS + QUALITY_METRICS)
    }


def trajectory_metrics(
    scene: Scene, trajectory: np.ndarray, scorer: ScorerConfig | None = None
) -> dict[str, float]:
    """The Table 1 / 2 columns of a single trajectory (e.g. the imitation head's anchor)."""
    result = score(scene, np.asarray(trajectory, dtype=np.float64)[None], scorer or ScorerConfig())
    return metrics_of_scored(result, 0)


def mean_over_scenes(records: list[dict[str, float]]) -> dict[str, float]:
    """Mean of every metric over scenes; a metric missing from some scene is an error (never averaged
    over a subset silently)."""
    if not records:
        raise ValueError("no scene records to average")
    keys = set(records[0])
    for i, record in enumerate(records):
        if set(record) != keys:
            raise ValueError(f"scene record {i} has metrics {sorted(set(record) ^ keys)} that others lack")
    return {k: float(np.mean([r[k] for r in records])) for k in sorted(keys)}
