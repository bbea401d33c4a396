"""A trial: its parameters as Hydra overrides of the search's base config, one tracked run (train or
reuse, then evaluate) in the run store, and the run's metrics as the objective values.

A search over inference knobs only trains once: every trial's training fingerprint is the same, so all
but the first re-evaluate the first's checkpoint (train.py's reuse). A search that retrains (e.g. KDE
alpha) prunes bad trials through Lightning: the pruning callback reports the monitored validation metric
after each epoch and stops the fit when the pruner says so (the run is recorded as `pruned`).
"""

from __future__ import annotations

import os
from pathlib import Path

import optuna
import torch
from hydra import compose, initialize_config_dir

from flowr2a.app.build import build
from flowr2a.app.tracked_run import run_tracked
from flowr2a.config_renames import refuse_renamed
from flowr2a.flow.euler_solver import num_euler_steps
from flowr2a.search.definition import SearchDefinition
from flowr2a.search.space import SearchSpace
from flowr2a.search.study import DEFINITION_ERROR
from flowr2a.tracking.run_dirs import new_run_id

CONF = Path(__file__).resolve().parents[3] / "conf"


def denoising_steps(config) -> float:
    """Euler steps of the proposal that starts earliest, ceil(K (1 - t_min)): the batched decoder calls of
    one scene's plan (both CFG branches and all N proposals share each call)."""
    t_min = torch.tensor([[float(config.sampling.t_min)]])  # (1, 1)
    return float(num_euler_steps(t_min, int(config.sampling.num_steps)).item())


COSTS = {"cost/denoising_steps": denoising_steps}  # objectives computed from the trial's config


def compose_trial(overrides: list[str]):
    refuse_renamed(overrides)  # Hydra's own error would not name the new key
    with initialize_config_dir(str(CONF), version_base=None):
        return compose("config", overrides=overrides)


def trial_overrides(definition: SearchDefinition, params: dict, extra: list[str]) -> list[str]:
    drawn = [f"{key}={value}" for key, value in params.items()]
    return [*definition.overrides, *extra, *drawn, f"tracking.grid=search_{definition.name}"]


class DefinitionError(ValueError):
    """A trial's drawn config that the configuration refuses before any work: the definition is wrong."""


def checked_trial(definition: SearchDefinition, params: dict, extra: list[str]):
    """(overrides, config) of a trial, composed and built (every config checked) before any work; a key
    the config lacks or a value it refuses is a DefinitionError naming the search and the values."""
    overrides = trial_overrides(definition, params, extra)
    try:
        cfg = compose_trial(overrides)
        build(cfg, overrides)
    except Exception as error:  # Hydra's composition errors and every config check mean the same here
        drawn = ", ".join(f"{k}={v}" for k, v in params.items())
        raise DefinitionError(f"search {definition.name}: the config refuses {drawn}: {error}") from error
    return overrides, cfg


def check_space(definition: SearchDefinition, extra: list[str]) -> None:
    """Every corner of the space (`SearchSpace.corners`: both ends of each range, every choice) composes
    and passes the config checks, before the first trial: a misspelled key or a range past a knob's
    bounds stops the search here, with no trial spent."""
    for corner in SearchSpace(definition.space).corners():
        checked_trial(definition, corner, extra)


def make_objective(definition: SearchDefinition, extra: list[str], stream: int = 0):
    """objective(trial) -> the objective values, each trial one tracked run; `stream`: the sampler stream
    of this worker (kept in each trial, `search.py --sampler-stream` replays it)."""
    space = SearchSpace(definition.space)

    def objective(trial: optuna.Trial):
        try:
            overrides, cfg = checked_trial(definition, space.suggest(trial), extra)
        except (DefinitionError, ValueError) as error:  # ValueError: a range bounded by a drawn value
            trial.set_user_attr(DEFINITION_ERROR, str(error)[:2000])
            raise
        trial.set_user_attr("sampler_stream", stream)
        run_dir = Path(cfg.tracking.root).resolve() / "sweeps" / definition.name / new_run_id()
        callbacks = []
        if definition.pruning.kind != "none":
            from optuna_integration import PyTorchLightningPruningCallback

            callbacks.append(PyTorchLightningPruningCallback(trial, monitor=definition.pruning.monitor))
        record = run_tracked(cfg, run_dir, overrides, callbacks)
        trial.set_user_attr("run_id", record["run_id"])
        trial.set_user_attr("pid", os.getpid())
        trial.set_user_attr("training", (record.get("training") or {}).get("status"))
        return [objective_value(o.metric, record, cfg) for o in definition.objectives]

    return objective


def objective_value(metric: str, record: dict, cfg) -> float:
    if metric in COSTS:
        return COSTS[metric](cfg)
    metrics = record["metrics"]
    if metric not in metrics:
        raise KeyError(
            f"objective metric {metric!r} is not in the run's metrics; some: {sorted(metrics)[:12]}"
        )
    return float(metrics[metric])
