"""Finished runs gathered onto grid points: per point (over its seeds) the mean and std of any metric, how
many seeds were found, and `missing` where none was. A missing run never turns into a number."""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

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


class GridResults:
    """The done runs of a grid's points, looked up by run fingerprint (the latest run of each)."""

    def __init__(self, store: RunStore, points: list[Point]):
        done = {r["run_fingerprint"]: r for r in store.records if r["status"] == "done"}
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
            if (record := self.records[p]) is not None and (value := metric_value(record, metric)) is not None
        )
        return Cell(values, len(points))

    def missing_runs(self) -> list[Point]:
        return [p for p, record in self.records.items() if record is None]

    def record(self, params: tuple, seed: int) -> dict | None:
        return next((r for p, r in self.records.items() if p.params == params and p.seed == seed), None)
