"""Finished runs gathered onto grid points: per point (over its seeds) the mean and std of any metric, how
many seeds were found, and `missing` where none was. A missing run never turns into a number.

Besides a run's own metrics, the `cost/...` ones come from its record (`cost_value`): the training seconds
of the run that trained its model (itself, or the run it reused), its evaluation seconds, and the number
of trainable parameters of that model (`model_parameters`)."""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field
from functools import cache, cached_property
from pathlib import Path

import numpy as np

from flowr2a.reports.grid_points import Point, grid_points
from flowr2a.reports.provenance import Provenance, provenance_of
from flowr2a.reports.statistics import Interval, cell_interval
from flowr2a.tracking.run_store import RunStore


@dataclass(frozen=True)
class Cell:
    values: tuple[float, ...]  # one per seed found, in seed order
    expected: int  # seeds the grid asks for
    # (seeds, scenes) per-scene values of the same seeds where every one of them stored its scene metrics
    # (`scene_metrics.npz`), else None: what the 95 % CI is computed from.
    scenes: np.ndarray | None = None
    runs: tuple[dict, ...] = field(default=(), compare=False)  # the record of each value
    trainings: tuple[dict, ...] = field(default=(), compare=False)  # the runs that trained its models

    @property
    def seeds(self) -> tuple[int, ...]:
        return tuple(int(r["seed"] if "seed" in r else r["config"]["seed"]) for r in self.runs)

    @property
    def provenance(self) -> Provenance:
        """Of the cell's runs and of the trainings their models came from."""
        return provenance_of(distinct(self.runs + self.trainings))

    @property
    def missing(self) -> bool:
        return not self.values

    @property
    def mean(self) -> float:
        return statistics.fmean(self.values) if self.values else math.nan

    @property
    def std(self) -> float:
        return statistics.stdev(self.values) if len(self.values) > 1 else 0.0

    @cached_property
    def interval(self) -> Interval | None:
        """The 95 % CI with the seed as the unit (`flowr2a.reports.statistics`); None without per-scene data."""
        return None if self.scenes is None or self.scenes.shape[1] < 2 else cell_interval(self.scenes)

    @property
    def ci(self) -> tuple[float, float] | None:
        return None if self.interval is None else (self.interval.low, self.interval.high)

    @property
    def band(self) -> tuple[float, float]:
        """What a curve shades or an error bar spans: the 95 % CI, or mean +- std without per-scene data."""
        return self.ci or (self.mean - self.std, self.mean + self.std)


def distinct(records) -> tuple[dict, ...]:
    """Records without repeats (by run id), in first-seen order."""
    return tuple({r["run_id"]: r for r in records}.values())


def metric_value(record: dict, metric: str) -> float | None:
    """A run's metric; `selected@k/...` of a planner with at most k proposals is its `selected@all/...` (the
    evaluation writes selected@k only for k < N)."""
    metrics = record["metrics"]
    key = stored_key(metric, metrics, metrics)
    return None if key is None else float(metrics[key])


def stored_key(metric: str, stored, metrics: dict) -> str | None:
    """The key under which `stored` (a run's metrics, or its per-scene file) holds `metric`: itself, or
    `selected@all/...` for `selected@k/...` of a planner with at most k proposals; None if neither."""
    if metric in stored:
        return metric
    head, _, name = metric.partition("/")
    k = head.removeprefix("selected@")
    if k.isdigit() and "proposals/count" in metrics and int(k) >= metrics["proposals/count"]:
        return f"selected@all/{name}" if f"selected@all/{name}" in stored else None
    return None


def scene_values(record: dict, metric: str) -> np.ndarray | None:
    """A run's metric per test scene (S,) in scene order, from its `scene_metrics.npz`; None where the run
    has none (runs from before it existed, cost metrics). `selected@k` as in `metric_value`."""
    name = record.get("scene_metrics")
    if not name or metric.startswith("cost/") or not (Path(record["dir"]) / name).is_file():
        return None
    scenes = scene_file(str(Path(record["dir"]) / name))
    key = stored_key(metric, scenes, record["metrics"])
    return None if key is None else scenes[key]


@cache
def scene_file(path: str) -> dict[str, np.ndarray]:
    """A run's per-scene metrics, read once per report: every column in scene order, float64."""
    with np.load(path) as data:
        order = np.argsort(data["scene_index"], kind="stable")
        return {key: data[key][order].astype(np.float64) for key in data.files}


COSTS = ("cost/training_seconds", "cost/evaluation_seconds", "cost/parameters_m")


def trained_by(record: dict, runs: dict[str, dict]) -> dict | None:
    """The record of the run whose training gave `record` its model (itself unless it reused one)."""
    training = record.get("training") or {}
    return runs.get(training.get("from_run")) if training.get("status") == "reused" else record


@cache
def parameter_count(checkpoint: str, kind: str) -> int:
    """Trainable parameters of the planner saved in `checkpoint` (buffers such as a vocabulary excluded)."""
    from flowr2a.training.planners import load_planner

    module = load_planner(kind, checkpoint)
    return sum(p.numel() for p in module.parameters())


def cost_value(record: dict, metric: str, runs: dict[str, dict]) -> float | None:
    """A `cost/...` metric of a finished run (module docstring); None where its source is not stored."""
    if metric == "cost/evaluation_seconds":
        return record.get("evaluation_seconds")
    source = trained_by(record, runs)
    training = (source or {}).get("training") or {}
    if metric == "cost/training_seconds":
        return training.get("seconds")
    if metric != "cost/parameters_m":
        raise ValueError(f"unknown cost metric {metric!r}; allowed: {COSTS}")
    count = model_parameters(source) if source else None
    return None if count is None else count / 1e6


def model_parameters(trained: dict) -> int | None:
    """Trainable parameters of the model a run trained: as its committed evidence recorded them
    (`training.parameters`, `flowr2a.reports.evidence`), else counted from its checkpoint if still there."""
    training = trained.get("training") or {}
    if "parameters" in training:
        return int(training["parameters"])
    checkpoint = training.get("checkpoint")
    if not checkpoint or not Path(checkpoint).is_file():
        return None
    return parameter_count(checkpoint, trained.get("planner") or "flowr2a")


class GridResults:
    """The done runs of a grid's points, looked up by run fingerprint (one run each, by
    `RunStore.chosen_runs`' rule: per-scene metrics first, then a clean tree, then the latest)."""

    def __init__(self, store: RunStore, points: list[Point]):
        done = store.chosen_runs()
        self.runs = {r["run_id"]: r for r in store.records}  # where a reused model was trained
        self.points = points
        self.records = {p: done.get(p.run_fingerprint) for p in points}

    def settings(self) -> list[tuple]:
        """The distinct parameter settings (the points without their seed), in grid order."""
        return list(dict.fromkeys(p.params for p in self.points))

    def cell(self, params: tuple, metric: str, scale: float = 1.0) -> Cell:
        points = sorted((p for p in self.points if p.params == params), key=lambda p: p.seed)
        found = [
            (record, value)
            for p in points
            if (record := self.records[p]) is not None and (value := self.value(record, metric)) is not None
        ]
        per_scene = [scene_values(record, metric) for record, _ in found]
        scenes = None
        if found and all(v is not None for v in per_scene) and len({len(v) for v in per_scene}) == 1:
            scenes = scale * np.stack(per_scene)  # (seeds, scenes)
        runs = tuple(record for record, _ in found)
        trainings = distinct(tuple(t for r in runs if (t := trained_by(r, self.runs)) is not None))
        return Cell(tuple(scale * value for _, value in found), len(points), scenes, runs, trainings)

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


class ResultsByGrid:
    """`results_of(grid)`: each grid's results from one store, its points composed with `overrides`, made
    once per grid (a report and a power plan read a grid many times)."""

    def __init__(self, store: RunStore, overrides: list[str] = ()):
        self.store, self.overrides, self.made = store, list(overrides), {}

    def __call__(self, grid: str) -> GridResults:
        if grid not in self.made:
            self.made[grid] = GridResults(self.store, grid_points(grid, self.overrides))
        return self.made[grid]
