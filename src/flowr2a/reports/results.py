"""Finished runs gathered onto grid points: per point (over its seeds) the mean and std of any metric, how
many seeds were found, and `missing` where none was. A missing run never turns into a number.

Besides a run's own metrics, the `cost/...` ones come from its record (`cost_value`): the training seconds
of the run that trained its model (itself, or the run it reused), its evaluation seconds, and the number
of trainable parameters of that model's checkpoint."""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from flowr2a.reports.grid_points import Point
from flowr2a.tracking.run_store import RunStore


@dataclass(frozen=True)
class Cell:
    values: tuple[float, ...]  # one per seed found
    expected: int  # seeds the grid asks for

    @property
    def missing(self) -> bool:
        return not self.values

    @property
    def mean(self) -> float:
        return statistics.fmean(self.values) if self.values else math.nan

    @property
    def std(self) -> float:
        return statistics.stdev(self.values) if len(self.values) > 1 else 0.0


def metric_value(record: dict, metric: str) -> float | None:
    """A run's metric; `selected@k/...` of a planner with at most k proposals is its `selected@all/...` (the
    evaluation writes selected@k only for k < N)."""
    metrics = record["metrics"]
    if metric in metrics:
        return float(metrics[metric])
    head, _, name = metric.partition("/")
    k = head.removeprefix("selected@")
    if k.isdigit() and "proposals/count" in metrics and int(k) >= metrics["proposals/count"]:
        return metrics.get(f"selected@all/{name}")
    return None


COSTS = ("cost/training_seconds", "cost/evaluation_seconds", "cost/parameters_m")


def trained_by(record: dict, runs: dict[str, dict]) -> dict | None:
    """The record of the run whose training gave `record` its model (itself unless it reused one)."""
    training = record.get("training") or {}
    return runs.get(training.get("from_run")) if training.get("status") == "reused" else record


@cache
def parameter_count(checkpoint: str, kind: str) -> int:
    """Trainable parameters of the planner saved in `checkpoint` (buffers such as a vocabulary excluded)."""
    from flowr2a.training.planners import PLANNER_CLASSES

    module = PLANNER_CLASSES[kind].load_from_checkpoint(checkpoint, map_location="cpu")
    return sum(p.numel() for p in module.parameters())


def cost_value(record: dict, metric: str, runs: dict[str, dict]) -> float | None:
    """A `cost/...` metric of a finished run (module docstring); None where its source is not stored."""
    if metric == "cost/evaluation_seconds":
        return record.get("evaluation_seconds")
    source = trained_by(record, runs)
    training = (source or {}).get("training") or {}
    if metric == "cost/training_seconds":
        return training.get("seconds")
    checkpoint = training.get("checkpoint")
    if metric != "cost/parameters_m":
        raise ValueError(f"unknown cost metric {metric!r}; allowed: {COSTS}")
    if not checkpoint or not Path(checkpoint).is_file():
        return None
    return parameter_count(checkpoint, source.get("planner") or "flowr2a") / 1e6


class GridResults:
    """The done runs of a grid's points, looked up by run fingerprint (the latest run of each)."""

    def __init__(self, store: RunStore, points: list[Point]):
        done = {r["run_fingerprint"]: r for r in store.records if r["status"] == "done"}
        self.runs = {r["run_id"]: r for r in store.records}  # where a reused model was trained
        self.points = points
        self.records = {p: done.get(p.run_fingerprint) for p in points}

    def settings(self) -> list[tuple]:
        """The distinct parameter settings (the points without their seed), in grid order."""
        return list(dict.fromkeys(p.params for p in self.points))

    def cell(self, params: tuple, metric: str, scale: float = 1.0) -> Cell:
        points = [p for p in self.points if p.params == params]
        values = tuple(
            scale * value
            for p in points
            if (record := self.records[p]) is not None and (value := self.value(record, metric)) is not None
        )
        return Cell(values, len(points))

    def value(self, record: dict, metric: str) -> float | None:
        return (
            cost_value(record, metric, self.runs)
            if metric.startswith("cost/")
            else metric_value(record, metric)
        )

    def missing_runs(self) -> list[Point]:
        return [p for p, record in self.records.items() if record is None]

    def record(self, params: tuple, seed: int) -> dict | None:
        return next((r for p, r in self.records.items() if p.params == params and p.seed == seed), None)
