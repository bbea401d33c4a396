"""What a study runs: every point of the grids a report needs, which models must be trained first, and which
inference-only points are left to evaluate on each trained model, from the run store's finished runs.

A model (a training fingerprint) not trained yet gets one training task: `train.py` trains it and
evaluates one of its points. Every other pending point of that model joins its evaluation task, which runs
after the training, in one process (`flowr2a.app.point_runs`: the checkpoint loaded once, one pass over the
split for all of them). Points that a finished run already has are done; a cut-off training resumes
(train.py's `tracking.resume_unfinished`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from omegaconf import DictConfig

from flowr2a.reports.entries import report_grids
from flowr2a.reports.grid_points import Point, grid_configs
from flowr2a.study.costs import CostModel
from flowr2a.tracking.run_store import RunStore

STUDIES = {"paper": report_grids}  # a named study: the grids of a report


@dataclass
class Task:
    kind: str  # "train" (train a model, evaluate one point) | "evaluate" (inference-only points of a model)
    model: str  # the training fingerprint
    points: list[Point]
    configs: list[DictConfig]
    estimate: float = 0.0  # seconds, from finished runs of the same kind (see CostModel)
    estimated_from: str = ""

    @property
    def name(self) -> str:
        point = self.points[0]
        params = " ".join(f"{k.split('.')[-1]}={v}" for k, v in point.params)
        more = f" (+{len(self.points) - 1} points)" if len(self.points) > 1 else ""
        return f"{self.kind} {point.grid} {params} seed={point.seed}{more}"


@dataclass
class StudyPlan:
    grids: tuple[str, ...]
    points: list[Point]  # every point of the grids, one per run fingerprint
    done: list[Point] = field(default_factory=list)
    trainings: list[Task] = field(default_factory=list)
    evaluations: list[Task] = field(default_factory=list)

    @property
    def tasks(self) -> list[Task]:
        return self.trainings + self.evaluations

    @property
    def estimate(self) -> float:
        return sum(task.estimate for task in self.tasks)


def study_grids(name: str, only: list[str] | None = None) -> tuple[str, ...]:
    """The grids of study `name`, or the subset `only` of them; unknown names are refused, naming the allowed."""
    if name not in STUDIES:
        raise ValueError(f"unknown study {name!r}; allowed: {sorted(STUDIES)}")
    grids = STUDIES[name]()
    if only is None:
        return grids
    unknown = [g for g in only if g not in grids]
    if unknown or not only:
        raise ValueError(f"--only {','.join(only)}: unknown entries {unknown}; allowed: {', '.join(grids)}")
    return tuple(g for g in grids if g in only)


def plan_study(grids: tuple[str, ...], base: list[str], store: RunStore) -> StudyPlan:
    """Every point of `grids` composed with the `base` overrides, sorted into done, trainings, evaluations."""
    points, configs = {}, {}
    for grid in grids:
        for point, cfg in grid_configs(grid, base):
            if point.run_fingerprint not in points:  # a point several grids share runs once
                points[point.run_fingerprint], configs[point.run_fingerprint] = point, cfg
    plan = StudyPlan(grids, list(points.values()))
    pending: dict[str, list[Point]] = {}
    done = store.chosen_runs()
    for point in plan.points:
        if point.run_fingerprint in done:
            plan.done.append(point)
        else:
            pending.setdefault(point.training_fingerprint, []).append(point)
    costs = CostModel(store)
    for model, model_points in pending.items():
        if store.trained_checkpoint(model) is None:
            first = model_points.pop(0)
            plan.trainings.append(Task("train", model, [first], [configs[first.run_fingerprint]]))
        if model_points:
            plan.evaluations.append(
                Task("evaluate", model, model_points, [configs[p.run_fingerprint] for p in model_points])
            )
    for task in plan.tasks:
        task.estimate, task.estimated_from = costs.estimate(task)
    plan.trainings.sort(key=lambda t: -t.estimate)  # longest first: the pool drains evenly
    return plan
