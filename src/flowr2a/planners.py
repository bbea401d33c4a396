"""The planner registry: one entry per planner, from which every table that names planners is derived
(what `train.py` builds and `evaluate.py` loads, the display names of results and reports, which `model.*`
keys are inference knobs, which config keys only one planner reads).

Adding a baseline planner is three things: its model file (`flowr2a/models/<name>.py`, a
`flowr2a.models.planner.BaselinePlanner`: the `Planner` contract plus its losses and the data it takes), its
YAML (`conf/model/<name>.yaml` with `kind: <name>`) and one `PlannerEntry` below; the generic
`BaselineModule` trains it. Classes are named by their import paths and imported when asked for, so that this
table stays plain data that any layer may read (the evaluation's results table, the run store's knob split,
the reports) without importing torch or Lightning.
"""

from __future__ import annotations

from dataclasses import dataclass

from hydra.utils import get_object

BASELINE_MODULE = "flowr2a.training.baseline_module.BaselineModule"  # every baseline's (it takes a `kind`)


@dataclass(frozen=True)
class PlannerEntry:
    kind: str  # model.kind
    config_option: str  # conf/model/<option>.yaml: the `model` value grids and reports name it by
    display_name: str  # in results tables, reports and figures
    proposals: str  # how many proposals it chooses among, as Table 1 labels it
    model: str  # import path of its plain-torch model class
    module: str = BASELINE_MODULE  # and of its LightningModule class
    # `model.*` keys read at inference only: re-evaluated on a trained checkpoint, not part of the training
    # fingerprint (`flowr2a.tracking.knobs`), set on a loaded module by `apply_inference_knobs`.
    inference_keys: tuple[str, ...] = ()
    # Config keys (a key or the prefix of its dotted children) only this planner reads: another planner
    # given one of them on the command line refuses it (it would change nothing).
    own_knobs: tuple[str, ...] = ()

    def module_class(self):
        return get_object(self.module)

    def model_class(self):
        return get_object(self.model)


FLOWR2A_KNOBS = (
    "reward",
    "model.reward_encoder",  # FlowR2A's model node only: a baseline model node has none
    "sigma",
    "pair_draws",  # the inverse-density (a, r) draws of the decoder and the selector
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
)  # the baselines share the rest: world, sim, features, vocab, data, model, the perception losses, optim,
# stage 1's epochs, the evaluation and sampling.num_proposals (Hydra-MDP's top N)

REGISTRY = {
    entry.kind: entry
    for entry in (
        PlannerEntry("flowr2a", "default", "FlowR2A", "N=60", "flowr2a.models.flowr2a.FlowR2A",
                     "flowr2a.training.flowr2a_module.FlowR2AModule", own_knobs=FLOWR2A_KNOBS),
        PlannerEntry("transfuser", "transfuser", "Transfuser", "1", "flowr2a.models.transfuser.Transfuser"),
        PlannerEntry("hydra_mdp", "hydra_mdp", "Hydra-MDP", "V", "flowr2a.models.hydra_mdp.HydraMDP",
                     inference_keys=("inference_weights",)),  # its aggregation weights
        PlannerEntry("diffusiondrive", "diffusiondrive", "DiffusionDrive", "20",
                     "flowr2a.models.diffusiondrive.DiffusionDrive",
                     inference_keys=("inference_noise_timestep", "inference_timesteps")),  # its truncation
        PlannerEntry("ipad", "ipad", "iPad", "64", "flowr2a.models.ipad.IPad"),
    )
}  # fmt: skip


def check_kind(kind: str) -> PlannerEntry:
    if kind not in REGISTRY:
        raise ValueError(f"model.kind={kind!r}; allowed: {sorted(REGISTRY)}")
    return REGISTRY[kind]


def display_name(kind: str) -> str:
    """The planner's name in tables; an unknown kind (an old record's) as it is."""
    return REGISTRY[kind].display_name if kind in REGISTRY else kind


def by_config_option() -> dict[str, PlannerEntry]:
    """Entries keyed by their `model=` option, in registry order (the order of report tables)."""
    return {entry.config_option: entry for entry in REGISTRY.values()}


def inference_model_keys() -> tuple[str, ...]:
    """Every planner's inference-only `model.*` keys, each once, in registry order."""
    return tuple(dict.fromkeys(key for entry in REGISTRY.values() for key in entry.inference_keys))
