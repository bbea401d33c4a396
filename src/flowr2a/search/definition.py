"""A search definition, `sweeps/<name>.yaml`: what to search, for which objectives, how many trials, where
the study lives, and how to sample and prune. Read strictly: unknown keys and names are errors."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml

from flowr2a.config_utils import from_dict
from flowr2a.search.space import SearchSpace

SWEEPS = Path(__file__).resolve().parents[3] / "sweeps"
DIRECTIONS = ("maximize", "minimize")
SAMPLERS = ("tpe", "random", "nsga2")
PRUNERS = ("none", "median", "hyperband")


@dataclass(frozen=True)
class Objective:
    metric: str  # a key of the run's metrics (e.g. selected@all/pdms), or a cost of its config (objective.py)
    direction: str = "maximize"

    def __post_init__(self):
        if self.direction not in DIRECTIONS:
            raise ValueError(f"objective {self.metric}: direction={self.direction!r}; allowed: {DIRECTIONS}")


@dataclass(frozen=True)
class Pruning:
    kind: str = "none"  # none | median | hyperband; only single-objective searches that train prune
    monitor: str = "val_loss"  # the Lightning metric reported after each validation
    warmup_epochs: int = 2  # median pruner: epochs before a trial may be pruned

    def __post_init__(self):
        if self.kind not in PRUNERS:
            raise ValueError(f"pruning.kind={self.kind!r}; allowed: {PRUNERS}")


@dataclass(frozen=True)
class SearchDefinition:
    name: str
    description: str = ""
    space: dict = field(default_factory=dict)
    objectives: tuple[Objective, ...] = (Objective("selected@all/pdms"),)
    n_trials: int = 30  # the study's total budget, kept across restarts and shared by all workers
    storage: str | None = None  # any Optuna RDB URL; None: sqlite:///<tracking.root>/sweeps/<name>.db
    sampler: str = "tpe"
    seed: int = 0
    pruning: Pruning = field(default_factory=Pruning)
    overrides: tuple[str, ...] = ()  # Hydra overrides of every trial (e.g. evaluation.split=val)
    heartbeat_s: int = 60  # a trial whose worker stops beating for grace_s is failed and retried
    grace_s: int = 180

    def __post_init__(self):
        if self.n_trials < 1:
            raise ValueError(f"n_trials={self.n_trials} must be >= 1")
        if self.sampler not in SAMPLERS:
            raise ValueError(f"sampler={self.sampler!r}; allowed: {SAMPLERS}")
        if not self.objectives:
            raise ValueError("objectives is empty: give at least one {metric, direction}")
        if len(self.objectives) > 1 and self.pruning.kind != "none":
            raise ValueError("pruning needs a single objective (Optuna cannot prune multi-objective trials)")
        if not 0 < self.heartbeat_s < self.grace_s:
            raise ValueError(f"need 0 < heartbeat_s={self.heartbeat_s} < grace_s={self.grace_s}")
        SearchSpace(self.space)  # every range checked now, before any trial

    @property
    def multi_objective(self) -> bool:
        return len(self.objectives) > 1


def available() -> list[str]:
    return sorted(p.stem for p in SWEEPS.glob("*.yaml"))


def load_definition(name: str, directory: Path = SWEEPS) -> SearchDefinition:
    path = directory / f"{name}.yaml"
    if not path.is_file():
        names = sorted(p.stem for p in directory.glob("*.yaml"))
        raise ValueError(f"no search named {name!r} in {directory}; available: {names}")
    data = yaml.safe_load(path.read_text()) or {}
    data.setdefault("name", name)
    if "objectives" in data:
        data["objectives"] = [from_dict(Objective, o, "objectives") for o in data["objectives"] or []]
    return from_dict(SearchDefinition, data, name)
