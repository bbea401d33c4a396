"""How long a study's tasks will take, from the recorded seconds of finished runs of the same kind.

A training is like another of the same planner, epochs, stage-2 share, training-set size and batch size; an
evaluation like another of the same planner, proposal count, latency sampling and split size. The median
of the matching runs is the estimate; with none, runs of the same planner; with none either, a stated
guess. A multi-point evaluation process also pays its start (imports, checkpoint, data): PROCESS_SECONDS.
"""

from __future__ import annotations

import statistics

from omegaconf import DictConfig

from flowr2a.tracking.run_store import RunStore
from flowr2a.world.config import LogConfig

PROCESS_SECONDS = (
    15.0  # start of a point-evaluation process: imports, store checks, checkpoint (measured: 10-20 s)
)
GUESS_TRAINING_SECONDS = 400.0  # no finished run of this planner yet
# By proposal count: upper bounds of the buckets; more proposals than the last bound take its guess.
GUESS_EVALUATION_SECONDS = {1: 5.0, 16: 12.0, 1000: 20.0}


def _get(cfg: dict | DictConfig, path: str, default=None):
    node = cfg
    for key in path.split("."):
        if not isinstance(node, dict | DictConfig) or key not in node:
            return default
        node = node[key]
    return node


def training_key(cfg) -> tuple:
    return tuple(
        _get(cfg, k)
        for k in ("model.kind", "stages.stage1_epochs", "stages.stage2_epochs", "stages.stage2_scene_fraction",
                  "data.train.num_logs", "batch_size")
    )  # fmt: skip


def evaluation_key(cfg) -> tuple:
    split = _get(cfg, "evaluation.split", "test")
    if split == "test":  # its scenes; a record from before the test split left `data`: its logs' scenes
        frames = _get(cfg, "world.log.frames_per_log", LogConfig.frames_per_log)
        legacy = _get(cfg, "data.test.num_logs")
        size = _get(cfg, "evaluation.test_scenes", None if legacy is None else legacy * frames)
    else:
        size = _get(cfg, f"data.{split}.num_logs")
    return (_get(cfg, "model.kind"), _get(cfg, "sampling.num_proposals"), _get(cfg, "evaluation.latency_scenes"),
            split, size)  # fmt: skip


class CostModel:
    def __init__(self, store: RunStore):
        self.training: dict[tuple, list[float]] = {}
        self.evaluation: dict[tuple, list[float]] = {}
        for record in store.records:
            cfg, training = record["config"], record.get("training") or {}
            if training.get("status") in ("trained", "resumed") and training.get("done"):
                self.training.setdefault(training_key(cfg), []).append(float(training.get("seconds", 0.0)))
            if record["status"] == "done" and record.get("evaluation_seconds") is not None:
                self.evaluation.setdefault(evaluation_key(cfg), []).append(
                    float(record["evaluation_seconds"])
                )

    def estimate(self, task) -> tuple[float, str]:
        """(seconds, where the figure comes from) of a plan's task."""
        evaluations = [self.evaluation_seconds(cfg) for cfg in task.configs]
        seconds = sum(s for s, _ in evaluations)
        sources = {source for _, source in evaluations}
        if task.kind == "train":
            train, source = self.training_seconds(task.configs[0])
            return train + seconds, source
        return PROCESS_SECONDS + seconds, "/".join(sorted(sources))

    def training_seconds(self, cfg) -> tuple[float, str]:
        return _lookup(self.training, training_key(cfg), GUESS_TRAINING_SECONDS)

    def evaluation_seconds(self, cfg) -> tuple[float, str]:
        """Like runs of the same key; else like runs that differ only in the split's size, scaled by the
        scenes (an evaluation's time grows with its scenes);
        else as `_lookup` falls back."""
        key = evaluation_key(cfg)
        if key not in self.evaluation and key[-1]:
            per_scene = [s / k[-1] for k, values in self.evaluation.items() if k[:-1] == key[:-1] and k[-1]
                         for s in values]  # fmt: skip
            if per_scene:
                return statistics.median(per_scene) * key[-1], "recorded (per scene)"
        n = int(_get(cfg, "sampling.num_proposals", 1))
        buckets = sorted(GUESS_EVALUATION_SECONDS.items())
        guess = next((s for limit, s in buckets if n <= limit), buckets[-1][1])
        return _lookup(self.evaluation, key, guess)


def _lookup(table: dict[tuple, list[float]], key: tuple, guess: float) -> tuple[float, str]:
    if key in table:
        return statistics.median(table[key]), "recorded"
    same_planner = [s for k, values in table.items() if k[0] == key[0] for s in values]
    if same_planner:
        return statistics.median(same_planner), "recorded (same planner)"
    return guess, "guess"
