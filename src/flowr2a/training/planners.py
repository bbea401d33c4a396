"""Building and checking the planner of a config, by `model.kind` through the registry (`flowr2a.planners`):
its LightningModule from the resolved config, and the refusal of knobs it does not read."""

from __future__ import annotations

import lightning as L
from omegaconf import DictConfig

from flowr2a.planners import BASELINE_MODULE, REGISTRY, check_kind


def planner_kind(cfg: DictConfig) -> str:
    return check_kind(cfg.model.get("kind", "flowr2a")).kind


def planner_class(kind: str) -> type[L.LightningModule]:
    """The LightningModule class of `kind` (every baseline shares one: `load_planner` loads a checkpoint)."""
    return check_kind(kind).module_class()


def load_planner(kind: str, checkpoint) -> L.LightningModule:
    """The module of a `kind` checkpoint, on the CPU. A baseline's kind is given too: checkpoints saved
    before the baselines shared one module class do not hold it."""
    entry = check_kind(kind)
    extra = {"kind": kind} if entry.module == BASELINE_MODULE else {}
    return planner_class(kind).load_from_checkpoint(checkpoint, map_location="cpu", **extra)


def override_key(override: str) -> str:
    """The config key of a Hydra command-line override: `+a.b=1`, `++a.b=1`, `~a.b`, `a/b=c` -> `a.b`."""
    key = override.split("=", 1)[0].lstrip("+~")
    key = key.split("@", 1)[1] if "@" in key else key  # group@package=option sets the package's node
    return key.replace("/", ".")


def check_overrides(kind: str, overrides: list[str]) -> None:
    """Refuse an override of a knob that only another planner reads (`PlannerEntry.own_knobs`): it would
    change nothing."""
    check_kind(kind)
    for override in overrides:
        key = override_key(override)
        for owner in REGISTRY.values():
            if owner.kind != kind and any(key == p or key.startswith(p + ".") for p in owner.own_knobs):
                raise ValueError(
                    f"{override} is a {owner.display_name} knob; model.kind={kind} does not read it"
                )


def planner_module(cfg: DictConfig) -> L.LightningModule:
    """The LightningModule of `cfg.model.kind`, every config checked before any data is labeled."""
    return planner_class(planner_kind(cfg)).from_config(cfg)
