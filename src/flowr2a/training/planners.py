"""The planners `train.py` can train, by `model.kind`: each kind's LightningModule built from the resolved
config, and the config keys that only FlowR2A reads (a baseline given one of them is an error)."""

from __future__ import annotations

import lightning as L
from omegaconf import DictConfig

from flowr2a.config_utils import plain
from flowr2a.training.baseline_modules import (
    DiffusionDriveModule,
    HydraMDPModule,
    IPadModule,
    TransfuserModule,
)
from flowr2a.training.flowr2a_module import FlowR2AModule


def flowr2a_module(cfg: DictConfig) -> FlowR2AModule:
    model = plain(cfg, "model")
    model.pop("kind", None)
    return FlowR2AModule(
        model=model,
        **{key: plain(cfg, key) for key in ("reward", "features", "vocab", "losses", "optim")},
        sigma=float(cfg.sigma),
        stages=plain(cfg, "stages"),
        sampling=plain(cfg, "stage2_sampling"),
    )


def baseline_arguments(cfg: DictConfig) -> dict:
    """A baseline module's constructor arguments: its model node, the shared perception-loss weights and
    optimiser, and stage 1's epochs (a baseline has no stage 2)."""
    model = plain(cfg, "model")
    model.pop("kind", None)
    return dict(
        model=model,
        features=plain(cfg, "features"),
        vocab=plain(cfg, "vocab"),
        perception_losses=plain(cfg, "losses")["perception"],
        optim=plain(cfg, "optim"),
        epochs=int(cfg.stages.stage1_epochs),
    )


def transfuser_module(cfg: DictConfig) -> TransfuserModule:
    return TransfuserModule(**baseline_arguments(cfg))


def hydra_mdp_module(cfg: DictConfig) -> HydraMDPModule:
    return HydraMDPModule(**baseline_arguments(cfg))


def diffusiondrive_module(cfg: DictConfig) -> DiffusionDriveModule:
    return DiffusionDriveModule(**baseline_arguments(cfg))


def ipad_module(cfg: DictConfig) -> IPadModule:
    return IPadModule(**baseline_arguments(cfg))


PLANNERS = {
    "flowr2a": flowr2a_module,
    "transfuser": transfuser_module,
    "hydra_mdp": hydra_mdp_module,
    "diffusiondrive": diffusiondrive_module,
    "ipad": ipad_module,
}
# What evaluate.py loads a checkpoint of each kind with (`PLANNER_CLASSES[kind].load_from_checkpoint`).
PLANNER_CLASSES: dict[str, type[L.LightningModule]] = {
    "flowr2a": FlowR2AModule,
    "transfuser": TransfuserModule,
    "hydra_mdp": HydraMDPModule,
    "diffusiondrive": DiffusionDriveModule,
    "ipad": IPadModule,
}

# Config keys (a key or the prefix of its dotted children) that only FlowR2A reads; the baselines share
# the rest (world, sim, features, vocab, data, model, the perception losses, optim, stage 1's epochs, the
# evaluation and sampling.num_proposals, Hydra-MDP's top N).
FLOWR2A_ONLY = (
    "reward",
    "reward_encoder",
    "sigma",
    "sampler",  # the inverse-density (a, r) draws of the decoder and the selector
    "stage2_sampling",
    "stages.stage2_epochs",
    "stages.stage2_vocab_draws",
    "stages.stage2_lr",
    "stages.stage2_scene_fraction",
    "sampling.num_steps",
    "sampling.cfg_scale",
    "sampling.s_min",
    "sampling.s_max",
    "sampling.t_min",
    "sampling.t_max",
    "sampling.guided_rewards",
    "losses.decoder",
    "losses.selector",
    "losses.selector_ttc_bound",
)


def planner_kind(cfg: DictConfig) -> str:
    return check_kind(cfg.model.get("kind", "flowr2a"))


def check_kind(kind: str) -> str:
    if kind not in PLANNERS:
        raise ValueError(f"model.kind={kind!r}; allowed: {sorted(PLANNERS)}")
    return kind


def override_key(override: str) -> str:
    """The config key of a Hydra command-line override: `+a.b=1`, `++a.b=1`, `~a.b`, `a/b=c` -> `a.b`."""
    key = override.split("=", 1)[0].lstrip("+~")
    key = key.split("@", 1)[1] if "@" in key else key  # group@package=option sets the package's node
    return key.replace("/", ".")


def check_overrides(kind: str, overrides: list[str]) -> None:
    """Refuse a FlowR2A-only override (FLOWR2A_ONLY) given to a baseline: it would change nothing."""
    check_kind(kind)
    if kind == "flowr2a":
        return
    for override in overrides:
        key = override_key(override)
        if any(key == prefix or key.startswith(prefix + ".") for prefix in FLOWR2A_ONLY):
            raise ValueError(f"{override} is a FlowR2A knob; model.kind={kind} does not read it")


def planner_module(cfg: DictConfig) -> L.LightningModule:
    """The LightningModule of `cfg.model.kind`, every config checked before any data is labeled."""
    return PLANNERS[planner_kind(cfg)](cfg)
